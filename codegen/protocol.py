"""The bus protocol's generated C (generated_c/protocol/) from firmware/protocol/uvms_bus.dbc.

``render_protocol(banner)`` returns {relative path: text} for ``codegen.generate.render``:

- ``protocol/uvms_bus.h``, ``protocol/uvms_bus.c``: cantools' pack/unpack code of every message,
  generated with ``--no-floating-point-numbers`` (raw integers only: the Cortex-M4F images must
  hold no double; the hand-written layer in firmware/protocol scales in float);
- ``protocol/uvms_bus_meta.h``: what the hand-written layer needs beyond that, from the same DBC:
  message kinds, the message table (id, length, bus, node, sender, receivers, period) and, per
  kind, each signal's scale, its inverse and raw range.

cantools output is made deterministic here: its date stamp is replaced by the DBC's name and
hash, and the ``*_is_in_phys_range(double)`` helpers that cantools 45 still emits under
``--no-floating-point-numbers`` are removed (they are the only double code in the output).
The cantools version is pinned (pyproject.toml) because its output depends on it; another
version is refused.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import jinja2

REPO_ROOT = Path(__file__).resolve().parent.parent
DBC_PATH = REPO_ROOT / "firmware" / "protocol" / "uvms_bus.dbc"
DBC_LABEL = "firmware/protocol/uvms_bus.dbc"
DATABASE_NAME = "uvms_bus"
OUT_DIR = "protocol"
CANTOOLS_VERSION = "45.1.0"  # = the pin in pyproject.toml (tests/test_protocol.py checks both)
E2E_SIGNALS = ("crc", "counter")
BUS_CLASSES = ("arm", "host", "sim")
NODES = ("VEHICLE", "JOINT", "HOST", "SIM")
TEMPLATES = Path(__file__).resolve().parent / "templates" / "protocol"


class ProtocolError(RuntimeError):
    """The DBC cannot be turned into the protocol code (wrong cantools, malformed DBC)."""


@dataclass(frozen=True)
class SignalInfo:
    name: str
    start: int
    length: int
    signed: bool
    scale: float
    raw_min: int
    raw_max: int
    choices: tuple[tuple[int, str], ...]

    @property
    def is_float(self) -> bool:
        return self.scale != 1


@dataclass(frozen=True)
class MessageInfo:
    frame_id: int
    name: str  # DBC name, e.g. JointTorqueCmd2
    kind: str  # the name without the node suffix, e.g. JointTorqueCmd
    length: int
    bus: str  # arm | host | sim
    node: int | None  # arm: node id 1..3; per-module sim messages: module 0..5; else None
    sender: str
    receivers: tuple[str, ...]
    cycle_ms: int  # 0: no fixed period in ms (event, or every torque-loop period)
    periodic: bool  # GenMsgSendType Cyclic
    signals: tuple[SignalInfo, ...]


def _cantools():
    try:
        import cantools
    except ModuleNotFoundError:
        raise ProtocolError("cantools is not installed: scripts/setup.sh installs it") from None
    if cantools.__version__ != CANTOOLS_VERSION:
        raise ProtocolError(f"cantools {cantools.__version__} is installed, the protocol code is "
                            f"generated with cantools {CANTOOLS_VERSION} (pyproject.toml): "
                            "run scripts/setup.sh")
    return cantools


def load_database(path: Path = DBC_PATH):
    """The DBC as a cantools Database (strict: overlapping signals are an error)."""
    cantools = _cantools()
    try:
        return cantools.database.load_file(str(path), strict=True)
    except Exception as exc:  # cantools raises several parser error types
        raise ProtocolError(f"{path}: {exc}") from None


def _attribute(message, name: str, db):
    attrs = message.dbc.attributes if message.dbc else {}
    if name in attrs:
        return attrs[name].value
    return db.dbc.attribute_definitions[name].default_value


def _snake(name: str) -> str:
    from cantools.database.can.c_source import camel_to_snake_case

    return camel_to_snake_case(name)


def messages(db) -> list[MessageInfo]:
    """The DBC's messages with the attributes the protocol uses, sorted by id."""
    out = []
    for m in sorted(db.messages, key=lambda m: m.frame_id):
        bus = _attribute(m, "UvmsBus", db)
        bus = BUS_CLASSES[bus] if isinstance(bus, int) else str(bus)
        node_attr = m.dbc.attributes.get("UvmsNode") if m.dbc else None
        node = int(node_attr.value) if node_attr is not None else None
        kind = m.name
        if node is not None:
            if not m.name.endswith(str(node)):
                raise ProtocolError(f"{m.name}: a per-node message is named <kind><node>")
            kind = m.name[:-len(str(node))]
        sigs = []
        for s in m.signals:
            lo, hi = _raw_range(s)
            sigs.append(SignalInfo(s.name, s.start, s.length, s.is_signed, float(s.scale), lo, hi,
                                   tuple(sorted((int(k), str(v))
                                                for k, v in (s.choices or {}).items()))))
        if len(m.senders) != 1:
            raise ProtocolError(f"{m.name}: exactly one sender expected")
        receivers = sorted({r for s in m.signals for r in s.receivers})
        out.append(MessageInfo(m.frame_id, m.name, kind, m.length, bus, node, m.senders[0],
                               tuple(receivers), int(m.cycle_time or 0),
                               m.send_type == "Cyclic", tuple(sigs)))
    return out


def _raw_range(s) -> tuple[int, int]:
    """Raw (integer) range of a signal: its DBC [min|max] scaled back, within its bits."""
    lo_bits = -(1 << (s.length - 1)) if s.is_signed else 0
    hi_bits = (1 << (s.length - 1)) - 1 if s.is_signed else (1 << s.length) - 1
    lo = lo_bits if s.minimum is None else round((s.minimum - s.offset) / s.scale)
    hi = hi_bits if s.maximum is None else round((s.maximum - s.offset) / s.scale)
    return max(lo, lo_bits), min(hi, hi_bits)


def kinds(msgs: list[MessageInfo]) -> list[MessageInfo]:
    """One message per kind (the first node's), in id order."""
    seen: dict[str, MessageInfo] = {}
    for m in msgs:
        seen.setdefault(m.kind, m)
    return list(seen.values())


def first_rows(msgs: list[MessageInfo]) -> list[int]:
    """Row of each kind's first message (kinds() order). Raises ProtocolError unless every
    kind's rows are consecutive with consecutive ascending nodes: the firmware's O(1)
    (kind, node) lookup adds node - first node to the first row."""
    out: list[int] = []
    for k in kinds(msgs):
        rows = [i for i, m in enumerate(msgs) if m.kind == k.kind]
        if rows != list(range(rows[0], rows[0] + len(rows))):
            raise ProtocolError(f"{k.kind}: its messages do not have consecutive ids")
        nodes = [msgs[i].node for i in rows]
        if k.node is not None and nodes != list(range(k.node, k.node + len(rows))):
            raise ProtocolError(f"{k.kind}: nodes {nodes} are not consecutive in id order")
        if k.node is None and len(rows) != 1:
            raise ProtocolError(f"{k.kind}: {len(rows)} messages of a kind without a node")
        out.append(rows[0])
    return out


def _c_float(x: float) -> str:
    if x == round(x) and abs(x) < 1e15:
        return f"{round(x)}.0f"
    return f"{x!r}f"


def _inverse(scale: float) -> float:
    inv = 1.0 / scale
    return float(round(inv)) if abs(inv - round(inv)) <= 1e-9 * abs(inv) else inv


_DATE = re.compile(r"(generated by cantools version )(\S+) [^\n]*?\.\n")
_PHYS_DECL = re.compile(
    r"/\*\*\n(?:(?! \*/\n).*\n)*? \*/\nbool \w+_is_in_phys_range\(double value\);\n\n")
_PHYS_DEF = re.compile(r"bool \w+_is_in_phys_range\(double value\)\n\{\n[^}]*\}\n\n?")


def _clean(text: str, banner: str, dbc_digest: str, n_signals: int) -> str:
    text, n = _DATE.subn(rf"\g<1>\g<2> from {DBC_LABEL}.\n", text)
    if n != 1:
        raise ProtocolError("unexpected cantools output: no version/date line")
    text, n_decl = _PHYS_DECL.subn("", text)
    text, n_def = _PHYS_DEF.subn("", text)
    if (n_decl, n_def) not in ((n_signals, 0), (0, n_signals)):
        raise ProtocolError(f"unexpected cantools output: removed {n_decl} declarations and "
                            f"{n_def} definitions of *_is_in_phys_range, {n_signals} signals")
    text = text.rstrip("\n") + "\n"
    head = (f"/* {banner} */\n"
            f"/* from {DBC_LABEL} (sha256 {dbc_digest}) by cantools {CANTOOLS_VERSION} "
            "generate_c_source --no-floating-point-numbers; */\n"
            "/* its *_is_in_phys_range helpers (floating point) are removed: integers only. */\n")
    return head + text


def dbc_digest(path: Path = DBC_PATH) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def render_protocol(banner: str, path: Path = DBC_PATH) -> dict[str, str]:
    """generated_c/protocol/ as {relative posix path: text}."""
    cantools = _cantools()
    from cantools.database.can import c_source

    db = load_database(path)
    digest = dbc_digest(path)
    header, source, _, _ = c_source.generate(
        db, DATABASE_NAME, f"{DATABASE_NAME}.h", f"{DATABASE_NAME}.c",
        f"{DATABASE_NAME}_fuzzer.c", floating_point_numbers=False)
    n_signals = sum(len(m.signals) for m in db.messages)
    msgs = messages(db)
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False)
    env.filters["node_macro"] = lambda node: f"UVMS_BUS_NODE_{node}"
    meta = env.get_template("uvms_bus_meta.h.j2").render(
        banner=banner, dbc=DBC_LABEL, dbc_digest=digest, cantools=cantools.__version__,
        bitrate=int(db.dbc.attributes["Baudrate"].value), msgs=msgs, kinds=kinds(msgs),
        first_rows=first_rows(msgs),
        bus_classes=BUS_CLASSES, nodes=NODES, e2e=E2E_SIGNALS, snake=_snake,
        c_float=_c_float, inverse=_inverse)
    return {
        f"{OUT_DIR}/{DATABASE_NAME}.h": _clean(header, banner, digest, n_signals),
        f"{OUT_DIR}/{DATABASE_NAME}.c": _clean(source, banner, digest, n_signals),
        f"{OUT_DIR}/{DATABASE_NAME}_meta.h": meta,
    }


def manifest_entry(path: Path = DBC_PATH) -> dict[str, object]:
    """The manifest's "protocol" record."""
    db = load_database(path)
    return {"dbc": DBC_LABEL, "dbc_sha256": dbc_digest(path), "cantools_version": CANTOOLS_VERSION,
            "n_messages": len(db.messages), "directory": OUT_DIR}
