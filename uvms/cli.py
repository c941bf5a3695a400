"""``uvms`` command: a thin layer over modeling/, codegen/ and validation/ (docs/cli.md).

Every command lives in a module of this package; only the module of the command being run is
imported (its own heavy imports happen when its handler runs), so that ``uvms --help`` and
``uvms COMMAND --help`` answer at once. Imports run one way: uvms -> validation -> codegen ->
modeling.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# name: (one-line help, "module:function" that registers the command's parser). The help is
# repeated here so that ``uvms --help`` needs none of the modules; tests/test_cli.py checks
# that it equals the help each module registers.
COMMANDS: dict[str, tuple[str, str]] = {
    "model": ("build the symbolic model and print its summary",
              "uvms.model_commands:add_model_parser"),
    "params": ("compare parameter files", "uvms.model_commands:add_params_parser"),
    "simulate": ("run a closed-loop scenario, write CSV and JSON",
                 "uvms.model_commands:add_simulate_parser"),
    "report": ("run both scenarios (or load them) and write figures and report.html",
               "uvms.model_commands:add_report_parser"),
    "generate": ("generate the C code (generated_c/) from the model",
                 "uvms.generate_command:add_generate_parser"),
    "fmu": ("build the UVMSPlant and UVMSController FMUs from a generated tree",
            "uvms.fmu_commands:add_fmu_parser"),
    "cosim": ("co-simulate the FMUs and compare with the Python closed loop",
              "uvms.fmu_commands:add_cosim_parser"),
    "firmware": ("build, test, inspect and flash the firmware",
                 "uvms.firmware_commands:add_firmware_parser"),
    "joint": ("joint-module model: torque-loop design, seal friction fit",
              "uvms.joint_commands:add_joint_parser"),
    "sweep": ("run a parameter study (Monte-Carlo and one-at-a-time) on Dask",
              "uvms.sweep_command:add_sweep_parser"),
}


def version() -> str:
    """The toolchain's one version: package, code generator and FMU layer (codegen.VERSION)."""
    from codegen import VERSION

    return VERSION


def _register(sub: argparse._SubParsersAction, name: str) -> None:
    module, function = COMMANDS[name][1].split(":")
    getattr(importlib.import_module(module), function)(sub)


def build_parser(commands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``uvms`` parser with the full parsers of ``commands`` (default: all of them); every
    other command is present with its help line only."""
    wanted = set(COMMANDS if commands is None else commands)
    parser = argparse.ArgumentParser(
        prog="uvms", description="The UVMS toolchain: model, simulations and report, code "
        "generator, FMUs, firmware.",
        epilog="Defaults: the parameter file and generated_c/ are the repository's; results "
               "go to out/ in the current directory (docs/cli.md).")
    parser.add_argument("--version", action="version",
                        version=f"uvms {version()} (package, code generator and FMUs)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, (help_line, _) in COMMANDS.items():
        if name in wanted:
            _register(sub, name)
        else:
            sub.add_parser(name, help=help_line, add_help=False)
    return parser


def _command_in(argv: Sequence[str]) -> str | None:
    """The command named in ``argv`` (the first argument that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = _command_in(argv)
    args = build_parser([command] if command in COMMANDS else []).parse_args(argv)
    from modeling.params import ParameterError

    try:
        return int(args.func(args))
    except KeyboardInterrupt:  # Ctrl-C: one line, the shell's status for SIGINT
        print("uvms: interrupted", file=sys.stderr)
        return 130
    except ParameterError as exc:
        for problem in exc.problems:
            print(f"uvms: error: {exc.source}: {problem}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file system problem the command did not foresee: one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"uvms: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
