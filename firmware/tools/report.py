"""`uvms firmware report`: what each Cortex-M4F image costs: flash and RAM by section and by
function, worst-case stack (firmware/tools/stack.py) and instructions per period measured
under QEMU, each against a stated budget.

Instruction figures come from the benchmark programs of the QEMU build (`bench_*.elf`, run
here under QEMU with -icount shift=0): each prints lines

    fw_bench <image> <metric> <value>

e.g. `fw_bench joint torque_loop_instructions_max 2150`. QEMU models no cycles: instructions are
the measured figure; the share of a period at 168 MHz assumes one instruction per cycle, which a
Cortex-M4F does not reach (loads, branches, divisions and square roots take more), so it is
a lower bound on the real load.
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import asdict, dataclass, field
from pathlib import Path

from . import stack as stk
from .build import REPO, images_in

CPU_HZ = 168_000_000  # STM32F405 core clock
# Budgets (issue 10): per image and per function.
STACK_BUDGET = 4096  # bytes of worst-case stack per image
FUNCTION_FRAME_BUDGET = 1024  # bytes of one function's own frame
FUNCTION_TEXT_BUDGET = 32 * 1024  # bytes of one function's code
PERIOD_BUDGETS = {  # measured metric -> instructions allowed
    "control_period_instructions_max": 40_000,
    # the same period with the disturbance observer as compensation source (bench_vehicle_period)
    "observer_period_instructions_max": 40_000,
    "torque_loop_instructions_max": 4_000,
}


@dataclass
class Symbol:
    name: str
    section: str
    size: int


@dataclass
class ImageReport:
    image: str
    path: str
    sections: dict[str, int]
    flash_bytes: int
    ram_bytes: int
    flash_capacity: int
    ram_capacity: int
    functions: list[Symbol]  # largest first
    objects: list[Symbol]  # .data/.bss/.rodata objects, largest first
    stack_worst: float
    stack_main_path: list[str]
    stack_interrupt_path: list[str]
    stack_fault_path: list[str]
    indirect_callers: list[str]
    measurements: dict[str, float] = field(default_factory=dict)
    flags: list[str] = field(default_factory=list)


def symbols(image: Path) -> tuple[list[Symbol], list[Symbol]]:
    from elftools.elf.elffile import ELFFile

    funcs, objs = [], []
    with Path(image).open("rb") as fh:
        elf = ELFFile(fh)
        names = {i: s.name for i, s in enumerate(elf.iter_sections())}
        for sym in elf.get_section_by_name(".symtab").iter_symbols():
            kind, size = sym["st_info"]["type"], sym["st_size"]
            shndx = sym["st_shndx"]
            if size == 0 or not isinstance(shndx, int):
                continue
            sec = names.get(shndx, "?")
            if kind == "STT_FUNC":
                funcs.append(Symbol(sym.name, sec, size))
            elif kind == "STT_OBJECT":
                objs.append(Symbol(sym.name, sec, size))
    key = lambda s: (-s.size, s.name)  # noqa: E731
    return sorted(funcs, key=key), sorted(objs, key=key)


def run_benchmarks(tree: Path, timeout: float = 600) -> dict[str, dict[str, float]]:
    """Run every bench_*.elf of a QEMU build tree; {image: {metric: value}}."""
    out: dict[str, dict[str, float]] = {}
    runner = REPO / "firmware/boards/qemu-mps2-an386/run-qemu.sh"
    for elf in sorted(tree.rglob("bench_*.elf")):
        proc = subprocess.run([str(runner), str(elf)], capture_output=True, text=True,
                              timeout=timeout)
        if proc.returncode != 0:
            raise RuntimeError(f"{elf.name} failed (exit {proc.returncode}): "
                               f"{proc.stdout[-400:]}")
        for line in proc.stdout.splitlines():
            parts = line.split()
            if len(parts) == 4 and parts[0] == "fw_bench":
                out.setdefault(parts[1], {})[parts[2]] = float(parts[3])
    return out


def image_report(name: str, elf: Path, measurements: dict[str, float] | None = None
                 ) -> ImageReport:
    size = json.loads(Path(f"{elf}.size.json").read_text())
    funcs, objs = symbols(elf)
    st = stk.analyse(elf)
    frames = stk.disassemble(elf)
    rep = ImageReport(
        image=name, path=str(elf), sections=size["sections"], flash_bytes=size["flash_bytes"],
        ram_bytes=size["ram_bytes"], flash_capacity=size["flash_capacity"],
        ram_capacity=size["ram_capacity"], functions=funcs, objects=objs,
        stack_worst=st.worst, stack_main_path=st.main.path,
        stack_interrupt_path=st.interrupt.path, stack_fault_path=st.fault.path,
        indirect_callers=st.indirect_callers, measurements=dict(measurements or {}))
    if st.worst > STACK_BUDGET:
        rep.flags.append(f"worst-case stack {st.worst:g} B > budget {STACK_BUDGET} B")
    if st.worst > size["sections"].get(".stack", 0):
        rep.flags.append(f"worst-case stack {st.worst:g} B > the image's stack "
                         f"{size['sections'].get('.stack', 0)} B")
    for f in frames.values():
        if f.frame > FUNCTION_FRAME_BUDGET:
            rep.flags.append(f"{f.name}: frame {f.frame} B > {FUNCTION_FRAME_BUDGET} B")
    for s in funcs:
        if s.size > FUNCTION_TEXT_BUDGET:
            rep.flags.append(f"{s.name}: code {s.size} B > {FUNCTION_TEXT_BUDGET} B")
    for metric, budget in PERIOD_BUDGETS.items():
        v = rep.measurements.get(metric)
        if v is not None and v > budget:
            rep.flags.append(f"{metric} {v:g} > budget {budget}")
    return rep


def board_report(tree: Path, run_benches: bool = True) -> list[ImageReport]:
    benches = run_benchmarks(tree) if run_benches else {}
    return [image_report(n, p, benches.get(n)) for n, p in sorted(images_in(tree).items())
            if p.suffix == ".elf"]


def format_report(board: str, reports: list[ImageReport], top: int = 8) -> str:
    lines = [f"firmware report: {board} (budgets: stack {STACK_BUDGET} B per image, frame "
             f"{FUNCTION_FRAME_BUDGET} B and code {FUNCTION_TEXT_BUDGET // 1024} KiB per "
             f"function, " + ", ".join(f"{k} {v}" for k, v in PERIOD_BUDGETS.items()) + ")"]
    for r in reports:
        lines.append(f"\n{r.image}  ({r.path})")
        lines.append(f"  flash {r.flash_bytes} B of {r.flash_capacity} "
                     f"({100 * r.flash_bytes / r.flash_capacity:.1f} %), RAM {r.ram_bytes} B of "
                     f"{r.ram_capacity} ({100 * r.ram_bytes / r.ram_capacity:.1f} %)")
        lines.append("  sections  " + ", ".join(f"{k} {v}" for k, v in r.sections.items()))
        lines.append(f"  worst-case stack {r.stack_worst:g} B: "
                     f"{' > '.join(r.stack_main_path)}")
        if r.stack_interrupt_path:
            lines.append(f"    + interrupt {' > '.join(r.stack_interrupt_path)}")
        if r.stack_fault_path:
            lines.append(f"    + fault {' > '.join(r.stack_fault_path)}")
        if r.indirect_callers:
            lines.append(f"    indirect calls in: {', '.join(r.indirect_callers)}")
        lines.append("  largest functions: " + ", ".join(
            f"{s.name} {s.size}" for s in r.functions[:top]))
        data = [s for s in r.objects if s.section in (".data", ".bss")]
        if data:
            lines.append("  largest .data/.bss: " + ", ".join(
                f"{s.name} {s.size} ({s.section})" for s in data[:top]))
        for k, v in sorted(r.measurements.items()):
            lines.append(f"  measured {k} = {v:g}")
        lines += [f"  FLAG {f}" for f in r.flags] or ["  within every budget"]
    return "\n".join(lines)


def to_json(board: str, reports: list[ImageReport]) -> str:
    return json.dumps({"board": board, "cpu_hz": CPU_HZ, "stack_budget": STACK_BUDGET,
                       "period_budgets": PERIOD_BUDGETS,
                       "images": [asdict(r) for r in reports]}, indent=2) + "\n"
