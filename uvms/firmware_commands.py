"""``uvms firmware ...``: build, test and inspect the firmware images (firmware/tools).

Sub-commands: ``build`` (CMake presets; checks the tools and that generated_c/ comes from the
parameter file), ``test`` (ctest on host or under QEMU), ``report`` (sizes, worst-case stack,
instructions per period against the budgets), ``flash`` (image checks, then OpenOCD),
``info`` (an image's identity record), ``pil`` (the vehicle image under QEMU in the closed loop,
against the Python closed loop).
Imports are lazy so that ``uvms --help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uvms.defaults import DEFAULT_PARAMS as DEFAULT_PARAMS_PATH  # no numpy at --help

BOARD_NAMES = ("host", "qemu-mps2-an386", "stm32f405")
TEST_BOARDS = ("host", "qemu-mps2-an386")
# `firmware pil` choices, spelled out so that `uvms --help` imports no simulation code
# (tests/test_firmware_pil.py checks them against validation.pil).
PIL_SCENARIOS = ("valve-turn", "disturbance")
PIL_MODE_NAMES = ("cooperative", "non-cooperative", "vehicle-only")
PIL_PLANTS = ("casadi", "fmu")


def _err(msg: str) -> int:
    print(f"uvms: error: {msg}", file=sys.stderr)
    return 2


def _generated_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--generated", type=Path, default=None, metavar="DIR",
                   help="generated_c/ tree to compile (default: generated_c/ of the repository)")


def _cmd_build(args: argparse.Namespace) -> int:
    from firmware.tools import build as fb
    from modeling.params import load_params

    generated = (args.generated or fb.DEFAULT_GENERATED).resolve()
    boards = list(BOARD_NAMES) if args.board == "all" else [args.board]
    try:
        for b in boards:
            fb.board(b)
        if args.check:
            stale = []
            for b in boards:
                tree = fb.build_dir(b, generated)
                imgs = fb.images_in(tree)
                if not imgs:
                    stale.append(f"{b}: not built")
                stale += [f"{b}: {n} ({p})" for n, p in fb.stale_images(tree, generated)]
            if stale:
                print(f"firmware images older than {generated} or missing:")
                for s in stale:
                    print(f"  {s}")
                print(f"run `uvms firmware build --board {args.board}` to rebuild them")
                return 1
            print(f"firmware images of {', '.join(boards)} are up to date with {generated}")
            return 0
        params = load_params(args.params)
        fb.check_generated(generated, params.digest, str(args.params))
        for b in boards:
            res = fb.build(b, generated, jobs=args.jobs)
            names = ", ".join(sorted(res.images)) or "none"
            relinked = ", ".join(res.relinked) or "none (up to date)"
            print(f"{b}: images {names}; relinked: {relinked} ({res.tree})")
    except fb.FirmwareError as exc:
        return _err(str(exc))
    except fb.BuildError as exc:
        print(f"uvms: error: {exc}", file=sys.stderr)
        return 1
    return 0


def _cmd_test(args: argparse.Namespace) -> int:
    from firmware.tools import build as fb

    generated = (args.generated or fb.DEFAULT_GENERATED).resolve()
    boards = list(TEST_BOARDS) if args.board == "all" else [args.board]
    failed_total = 0
    try:
        for b in boards:
            res = fb.build(b, generated, jobs=args.jobs)
            results = fb.run_tests(b, res.tree, regex=args.regex)
            failed = [r for r in results if not r.passed]
            for r in failed:
                print(f"--- {b}: {r.name} FAILED\n{r.output.rstrip()}")
            print(f"{b}: {len(results)} test programs, {len(failed)} failed "
                  f"({sum(r.seconds for r in results):.1f} s)")
            failed_total += len(failed)
    except fb.FirmwareError as exc:
        return _err(str(exc))
    except fb.BuildError as exc:
        print(f"uvms: error: {exc}", file=sys.stderr)
        return 1
    return 1 if failed_total else 0


def _cmd_info(args: argparse.Namespace) -> int:
    import json

    from firmware.tools.image import ImageError, read_image_info

    try:
        info = read_image_info(args.image)
    except ImageError as exc:
        return _err(str(exc))
    if args.json:
        print(json.dumps(info.__dict__, indent=2))
        return 0
    print(f"{args.image}")
    print(f"  firmware           {info.firmware} {info.firmware_version}")
    print(f"  board              {info.board}")
    print(f"  generator version  {info.generator_version}")
    print(f"  parameter hash     {info.params_sha256}")
    print(f"  record at          0x{info.record_address:08x}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from firmware.tools import build as fb
    from firmware.tools import report as fr

    generated = (args.generated or fb.DEFAULT_GENERATED).resolve()
    boards = ["qemu-mps2-an386", "stm32f405"] if args.board == "all" else [args.board]
    out_json = {}
    try:
        qemu = fb.build("qemu-mps2-an386", generated, jobs=args.jobs)
        # The instruction counts are measured under QEMU; the same code runs on the STM32.
        benches = fr.run_benchmarks(qemu.tree)
        for b in boards:
            tree = qemu.tree if b == "qemu-mps2-an386" else fb.build(b, generated).tree
            reports = [fr.image_report(n, p, benches.get(n))
                       for n, p in sorted(fb.images_in(tree).items()) if p.suffix == ".elf"]
            print(fr.format_report(b, reports))
            out_json[b] = reports
    except fb.FirmwareError as exc:
        return _err(str(exc))
    except (fb.BuildError, RuntimeError) as exc:
        print(f"uvms: error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        import json

        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({b: json.loads(fr.to_json(b, r)) for b, r in
                                         out_json.items()}, indent=2) + "\n")
        print(f"wrote {args.json}")
    flagged = sum(len(r.flags) for rs in out_json.values() for r in rs)
    return 1 if flagged else 0


def _cmd_flash(args: argparse.Namespace) -> int:
    from firmware.tools import build as fb
    from firmware.tools import flash

    try:
        return flash.main_args(args)
    except fb.FirmwareError as exc:
        return _err(str(exc))
    except fb.BuildError as exc:
        print(f"uvms: error: {exc}", file=sys.stderr)
        return 1


def _cmd_pil(args: argparse.Namespace) -> int:
    from firmware.tools import build as fb
    from firmware.tools.image import ImageError, read_image_info
    from validation import pil_check
    from validation.pil import PIL_MODES, PilError, default_image, pil_case

    params_path = args.params
    from modeling.params import load_params

    params = load_params(params_path)
    task = params.task.duration
    duration = task if args.duration is None else args.duration
    period = 1.0 / params.controller.rate_hz
    if not (duration == duration and period <= duration <= 600.0):  # NaN fails
        return _err(f"--duration {args.duration:g} s: give one controller period "
                    f"({period:g} s) to 600 s")
    image = (args.image or default_image()).resolve()
    try:
        fb.require_tools(["qemu-system-arm"])
        if not image.is_file():
            return _err(f"{image}: no vehicle image; run `uvms firmware build --board "
                        "qemu-mps2-an386`")
        info = read_image_info(image)
        if info.firmware != "vehicle":
            return _err(f"{image}: a {info.firmware} image, the PIL run needs the vehicle's")
        if info.params_sha256 != params.digest:
            return _err(f"{image.name}: built from parameters {info.params_sha256[:16]}, "
                        f"{params_path} is {params.digest[:16]}: run `uvms generate` and "
                        "`uvms firmware build --board qemu-mps2-an386`")
        from firmware.tools.joint_sil import default_library

        if not default_library().is_file():
            return _err(f"{default_library()}: no joint-module library; run `uvms firmware "
                        "build --board host`")
    except (fb.FirmwareError, ImageError) as exc:
        return _err(str(exc))
    from codegen.outdir import OutputDirError, prepare_output_dir

    if args.scenario != "disturbance" and args.compensation != "none":
        return _err("--compensation applies to the disturbance scenario only")
    suffix = "" if args.compensation == "none" else f"-{args.compensation}"
    out = args.out or Path("out") / "pil" / f"{args.scenario}-{args.mode}{suffix}"
    try:
        prepare_output_dir(out)
    except OutputDirError as exc:
        return _err(str(exc))

    def say(msg: str) -> None:
        print(f"uvms firmware pil: {msg}", file=sys.stderr, flush=True)

    import time

    from modeling.model import build_model
    from validation.closed_loop import ClosedLoop
    from validation.pil import run_pil

    say(f"{args.scenario}, mode {args.mode} ({PIL_MODES[args.mode]}), {duration:g} s, "
        f"plant {args.plant}, image {image}")
    model = build_model(params)
    loop = ClosedLoop(model)
    fmu_path = None
    if args.plant == "fmu":
        from codegen.fmu.build import FMUBuildError
        from validation.cosim import ensure_fmus

        try:
            prepare_output_dir(args.fmu_dir)
            fmu_path = ensure_fmus(model, args.fmu_dir, ["2.0"], log=say)["2.0"]["UVMSPlant"]
        except (FMUBuildError, OutputDirError) as exc:
            return _err(str(exc))
    try:
        run = run_pil(model, loop, args.scenario, args.mode, duration, plant=args.plant,
                      image=image, fmu_path=fmu_path, progress=say,
                      compensation=args.compensation)
    except (PilError, fb.FirmwareError) as exc:  # the run itself failed, not the input: 1
        print(f"uvms: error: processor-in-the-loop run failed: {exc}", file=sys.stderr)
        return 1
    n = run.result.t.size
    print(f"PIL {args.scenario}/{run.result.case.name}: {n} periods ({duration:g} s) in "
          f"{run.wall_seconds:.1f} s wall ({1e3 * run.wall_seconds / n:.2f} ms per period, "
          f"{n / run.wall_seconds:.0f} exchanges per s); set-up and handshake "
          f"{run.setup_seconds:.1f} s ({run.handshake_periods} periods)")
    print(f"  frames exchanged {run.frames_exchanged} (sha256 {run.frames_sha256[:16]}); "
          "instructions per period: not reported over the link (see `uvms firmware report`)")
    say("Python closed loop (reference)")
    t0 = time.perf_counter()
    ref = loop.run(pil_case(model, args.scenario, args.mode, duration, args.compensation))
    print(f"Python reference: {time.perf_counter() - t0:.1f} s wall")
    cmp = pil_check.compare(model, run.result, ref, args.scenario, args.mode,
                            run.fault_time, args.compensation)
    for line in cmp.lines():
        print(line)
    from validation.pil_report import FIGURE, overlay_figure, refresh_pil_section

    for p in pil_check.write_outputs(out, model, run, ref, cmp):
        print(f"wrote {p}")
    fig = overlay_figure(model, run.result, ref, f"PIL {args.scenario}/{run.result.case.name}",
                         out / FIGURE)
    print(f"wrote {fig}")
    if out.resolve().parent.name == "pil":  # <root>/pil/<run>: the report of <root>
        html_path = refresh_pil_section(out.resolve().parent.parent)
        if html_path is not None:
            print(f"updated {html_path} (section 6, processor-in-the-loop)")
    if not cmp.passed:
        print("uvms firmware pil: FAILED: differences beyond the tolerances", file=sys.stderr)
        return 1
    return 0


def add_firmware_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``firmware`` and its sub-commands on the ``uvms`` parser."""
    fw = sub.add_parser("firmware", help="build, test, inspect and flash the firmware",
                        description="The joint-module and vehicle firmware (firmware/).")
    fsub = fw.add_subparsers(dest="firmware_command", required=True, metavar="COMMAND")

    p = fsub.add_parser("build", help="build the firmware images of a board (CMake, Ninja)")
    p.add_argument("--board", default="all", choices=(*BOARD_NAMES, "all"),
                   help="board to build for (default: all)")
    p.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH, metavar="FILE",
                   help="parameter file generated_c/ must come from (default: params/default.toml)")
    _generated_arg(p)
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="parallel build jobs")
    p.add_argument("--check", action="store_true",
                   help="build nothing; exit 1 if an image is missing or older than generated_c/")
    p.set_defaults(func=_cmd_build)

    p = fsub.add_parser("test", help="build and run the firmware unit tests (host, QEMU)")
    p.add_argument("--board", default="all", choices=(*TEST_BOARDS, "all"),
                   help="where to run them (default: both)")
    _generated_arg(p)
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="parallel build jobs")
    p.add_argument("-R", "--regex", default=None, metavar="RE", help="only tests matching RE")
    p.set_defaults(func=_cmd_test)

    p = fsub.add_parser("report", help="flash, RAM, worst-case stack and instructions per "
                        "period of every Cortex-M4F image, against the budgets")
    p.add_argument("--board", default="all", choices=("qemu-mps2-an386", "stm32f405", "all"),
                   help="images of which board (default: both; instructions are always "
                        "measured under QEMU)")
    _generated_arg(p)
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="parallel build jobs")
    p.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="also write the report as JSON")
    p.set_defaults(func=_cmd_report)

    p = fsub.add_parser("flash", help="check an image and write it to a board through OpenOCD")
    from firmware.tools.flash import add_arguments as add_flash_arguments

    add_flash_arguments(p)
    p.set_defaults(func=_cmd_flash)

    p = fsub.add_parser("info", help="print the identity record of an image (.elf/.bin/.hex)")
    p.add_argument("image", type=Path, metavar="IMAGE")
    p.add_argument("--json", action="store_true", help="print it as JSON")
    p.set_defaults(func=_cmd_info)

    p = fsub.add_parser("pil", help="processor-in-the-loop: the vehicle image under QEMU in the "
                        "closed loop, compared with the Python closed loop")
    p.add_argument("--scenario", required=True, choices=PIL_SCENARIOS)
    p.add_argument("--mode", default="cooperative", choices=PIL_MODE_NAMES,
                   help="controller mode (default: cooperative; vehicle-only is the "
                        "vehicle-compensation mode)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds of the task (default: the parameter file's task duration)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output directory (default: out/pil/<scenario>-<mode>)")
    p.add_argument("--compensation", default="none", choices=("none", "measured", "observer"),
                   help="disturbance scenario: the firmware's compensation source (none: the "
                        "default; measured: DisturbanceWrench frames of the known disturbance; "
                        "observer: the firmware's disturbance observer), compared with the "
                        "Python case compensating the same way")
    p.add_argument("--plant", default="fmu", choices=PIL_PLANTS,
                   help="fmu: the plant FMU built from generated_c/ (default; 1.6x faster per "
                        "period, scripts/bench_pil.py); casadi: the Python closed loop's "
                        "CasADi plant step")
    p.add_argument("--fmu-dir", type=Path, default=Path("out") / "fmu", metavar="DIR",
                   help="where the plant FMU is built or reused (--plant fmu; default out/fmu)")
    p.add_argument("--image", type=Path, default=None, metavar="ELF",
                   help="vehicle image (default: build/firmware/qemu-mps2-an386/vehicle/"
                        "vehicle.elf)")
    p.add_argument("--params", type=Path, default=DEFAULT_PARAMS_PATH, metavar="FILE",
                   help="parameter file the image must come from (default: "
                        "params/default.toml)")
    p.set_defaults(func=_cmd_pil)
