"""The bus protocol (docs/protocol.md): the DBC's rules, the CRC, the generated pack/unpack code
(deterministic, banner, no double, compiles for host and Cortex-M4F), the bus load, and the C
encoder against cantools' decoding of the same frames (firmware/tools/bus_log.py).

The firmware-side unit tests (firmware/protocol/tests/*.c) run in ctest on the host and under
QEMU (tests/test_firmware_platform.py runs every ctest program of both boards)."""

from __future__ import annotations

import itertools
import math
import re
import subprocess
import tomllib
from pathlib import Path

import pytest

from codegen import generate as gen
from codegen import harness as har
from codegen import protocol as proto
from firmware.tools import bus_load, bus_log

REPO = Path(__file__).resolve().parent.parent
COMMITTED = REPO / "generated_c" / "protocol"
FW = REPO / "firmware"
DOC = REPO / "docs" / "protocol.md"


@pytest.fixture(scope="module")
def db():
    return proto.load_database()


@pytest.fixture(scope="module")
def msgs(db):
    return proto.messages(db)


# --------------------------------------------------------------------------- the DBC


def test_dbc_rules(db, msgs):
    """11-bit ids in the range of their bus, one sender, the E2E header first, signals inside
    the frame, a comment on every message and signal, node copies named <kind><node>."""
    ranges = {"arm": range(0x000, 0x100), "host": range(0x100, 0x200), "sim": range(0x200, 0x300)}
    assert len(msgs) == len(db.messages) == 48
    for m in db.messages:
        info = next(x for x in msgs if x.frame_id == m.frame_id)
        assert not m.is_extended_frame and m.frame_id <= 0x7FF, m.name
        assert m.frame_id in ranges[info.bus], m.name
        assert 2 <= m.length <= 8 and m.comment, m.name
        crc, counter = m.get_signal_by_name("crc"), m.get_signal_by_name("counter")
        assert (crc.start, crc.length, counter.start, counter.length) == (0, 8, 8, 4), m.name
        for s in m.signals:
            assert s.byte_order == "little_endian" and s.comment, (m.name, s.name)
            assert s.start + s.length <= 8 * m.length, (m.name, s.name)
        if info.node is not None:
            assert m.name == f"{info.kind}{info.node}"
            base = 0x210 if info.kind == "JointSimSample" else 0x220 if info.bus == "sim" else None
            assert m.frame_id == (base + info.node if base else (m.frame_id & ~0xF) + info.node)
    nodes = {x.node for x in msgs if x.bus == "arm"}
    assert nodes == {1, 2, 3}


def test_node_copies_have_one_layout(db, msgs):
    """The C layer uses the first node's generated code for every node: the copies must agree
    in every signal property (and in comment, period and length)."""
    def layout(m):
        return (m.length, m.cycle_time, m.send_type, m.comment, tuple(
            (s.name, s.start, s.length, s.is_signed, s.scale, s.offset, s.minimum, s.maximum,
             s.unit, s.comment, tuple(sorted((k, str(v)) for k, v in (s.choices or {}).items())))
            for s in m.signals))
    kinds: dict[str, set] = {}
    for info in msgs:
        if info.node is not None:
            m = db.get_message_by_frame_id(info.frame_id)
            kinds.setdefault(info.kind, set()).add(layout(m))
    assert len(kinds) == 9  # 7 arm-bus kinds, 2 per-module simulation kinds
    for kind, layouts in kinds.items():
        assert len(layouts) == 1, kind


def test_cycle_times_and_rates(msgs, db):
    """Torque commands and feedback every control period of the parameter file (2 ms at 500 Hz),
    heartbeats at 10 Hz; event messages have no cycle time."""
    from modeling.params import load_params

    period_ms = 1000.0 / load_params().controller.rate_hz
    for m in msgs:
        if m.kind in ("JointTorqueCmd", "JointFeedback", "NavPosition", "PeriodSync",
                      "VehicleThrusterEsc"):
            assert m.periodic and m.cycle_ms == period_ms, m.name
        if m.kind == "JointHeartbeat":
            assert m.periodic and m.cycle_ms == 100
        if not m.periodic:
            assert m.cycle_ms == 0, m.name
    assert db.dbc.attributes["Baudrate"].value == 1_000_000


def test_modes_match_the_controller(db):
    from modeling.controller import MODES

    for name in ("OperatorCommand", "VehicleStatus"):
        choices = db.get_message_by_name(name).get_signal_by_name("mode").choices
        assert {str(v).replace("_", "-"): k for k, v in choices.items()} == MODES


def test_quantisation_costs_what_the_comments_say(db):
    """The feedback angle and rate LSBs at kp = 300 N m/rad, kd = 20 N m s/rad give the torque
    quanta written in the DBC comments (3.75 and 4 mN m), below the encoder's own 14.4 mN m."""
    from modeling.params import load_params

    p = load_params()
    fb = db.get_message_by_name("JointFeedback1")
    angle, rate = fb.get_signal_by_name("angle"), fb.get_signal_by_name("rate")
    kp, kd = p.controller.kp[0], p.controller.kd[0]
    assert (kp, kd) == (300.0, 20.0)
    assert kp * angle.scale == pytest.approx(3.75e-3)
    assert kd * rate.scale == pytest.approx(4e-3)
    assert "3.75 mN m" in angle.comment and "4 mN m" in rate.comment
    encoder_lsb = 2 * math.pi / 2**17
    assert angle.scale < encoder_lsb / 3.8 and "14.4 mN m" in angle.comment
    assert kp * encoder_lsb == pytest.approx(14.4e-3, abs=5e-5)
    assert angle.minimum <= -math.pi + 1e-4 and angle.maximum >= math.pi - 1e-4


def test_bit_macros_match_the_dbc_comments(db):
    """The UVMS_JOINT_ERR_* and UVMS_VEHICLE_FAULT_* bits of bus_messages.h are the bits the
    DBC comments name."""
    header = (FW / "protocol" / "include" / "protocol" / "bus_messages.h").read_text()
    for prefix, msg, sig in (("UVMS_JOINT_ERR_", "JointHeartbeat1", "errors"),
                             ("UVMS_VEHICLE_FAULT_", "VehicleStatus", "faults")):
        comment = db.get_message_by_name(msg).get_signal_by_name(sig).comment
        named = dict(re.findall(r"bit (\d+) (\w+)", comment))
        macros = dict(re.findall(rf"#define {prefix}(\w+) \(1u << (\d+)\)", header))
        assert macros and {v: k.lower() for k, v in macros.items()} == named


# --------------------------------------------------------------------------- CRC


def test_crc8_autosar_check_value_and_hamming_distance():
    """Check value 0xDF (catalogue), equal to crccheck's CRC-8/AUTOSAR on random data; every
    1- to 3-bit error of the 80-bit protected word (72 data + 8 CRC bits) is detected by 0x2F,
    while SAE J1850's 0x1D misses a 3-bit error there (why 0x2F was chosen)."""
    import random

    from crccheck.crc import Crc8Autosar

    assert bus_log.crc8_autosar(b"123456789") == 0xDF == Crc8Autosar.calc(b"123456789")
    rng = random.Random(5)
    for _ in range(200):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 10)))
        assert bus_log.crc8_autosar(data) == Crc8Autosar.calc(data)

    def undetected_3bit(poly: int, n_bits: int) -> bool:
        powers = [1]
        for _ in range(n_bits - 1):
            v = powers[-1] << 1
            powers.append(v ^ (0x100 | poly) if v & 0x100 else v)
        pairs = {}
        for i, j in itertools.combinations(range(n_bits), 2):
            pairs.setdefault(powers[i] ^ powers[j], []).append((i, j))
        return any(any(k not in ij for ij in pairs.get(powers[k], ())) for k in range(n_bits))

    assert not undetected_3bit(0x2F, 80)
    assert undetected_3bit(0x1D, 80)


# --------------------------------------------------------------------------- generated code


def test_committed_protocol_code_is_current_and_deterministic():
    """generated_c/protocol is what the generator makes (twice the same), with the banner first
    and the DBC hash, and its manifest record names the DBC."""
    import json

    from modeling.params import load_params

    banner = gen.banner(load_params())
    a, b = proto.render_protocol(banner), proto.render_protocol(banner)
    assert a == b and set(a) == {f"protocol/{n}" for n in ("uvms_bus.h", "uvms_bus.c",
                                                           "uvms_bus_meta.h")}
    for rel, text in a.items():
        assert (REPO / "generated_c" / rel).read_text() == text, rel
        assert text.splitlines()[0] == f"/* {banner} */"
        assert proto.dbc_digest() in text and "do not edit" in text.splitlines()[0]
        assert not re.search(r"\b(Mon|Tue|Wed|Thu|Fri|Sat|Sun) \w{3} +\d+ ", text)  # no date
    manifest = json.loads((REPO / "generated_c" / "manifest.json").read_text())
    assert manifest["protocol"] == proto.manifest_entry()
    assert manifest["protocol"]["cantools_version"] == proto.CANTOOLS_VERSION


def test_dbc_change_makes_the_tree_stale(tmp_path):
    """A changed scale in the DBC changes the generated code (so `uvms generate --check` and
    test_committed_tree_is_current fail until it is regenerated)."""
    text = proto.DBC_PATH.read_text()
    changed = tmp_path / "uvms_bus.dbc"
    changed.write_text(text.replace("(0.001,0) [-20|20]", "(0.002,0) [-20|20]", 1))
    assert changed.read_text() != text
    old, new = proto.render_protocol("x"), proto.render_protocol("x", changed)
    differing = {k for k in old if old[k] != new[k]}
    assert differing == set(old)


def test_cantools_version_is_pinned(monkeypatch):
    pins = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    assert f"cantools=={proto.CANTOOLS_VERSION}" in pins
    import cantools

    monkeypatch.setattr(cantools, "__version__", "0.0.1")
    with pytest.raises(proto.ProtocolError, match=r"cantools 0\.0\.1 is installed"):
        proto.render_protocol("x")


def test_generated_code_has_no_double_and_no_state():
    """No floating point at all in the generated files (cantools --no-floating-point-numbers,
    its leftover phys_range helpers removed), only the C library headers cantools needs."""
    for f in COMMITTED.iterdir():
        text = f.read_text()
        assert not re.search(r"\bdouble\b", text), f
        assert set(re.findall(r"#include <([^>]+)>", text)) <= {"stdint.h", "stdbool.h",
                                                                "stddef.h", "string.h"}, f
    assert not re.search(r"\bfloat\b", (COMMITTED / "uvms_bus.c").read_text())


@pytest.mark.parametrize("compiler", ["gcc", "clang", "arm-none-eabi-gcc"])
def test_generated_code_compiles_with_the_generator_flags(compiler, tmp_path):
    """-std=c99 -Wall -Wextra -Wpedantic -Werror -Wdouble-promotion, -O2; the Cortex-M4F object
    references no double helper and has no .data/.bss (no mutable state)."""
    flags = [*har.WARNINGS, *har.FLOAT_WARNINGS, "-O2"]
    if compiler.startswith("arm"):
        flags = [*har.CORTEX_M4F, *flags]
    obj = tmp_path / "uvms_bus.o"
    subprocess.run([har.tool(compiler), *flags, "-c", str(COMMITTED / "uvms_bus.c"), "-o",
                    str(obj)], check=True, capture_output=True, text=True)
    size = har.tool("arm-none-eabi-size" if compiler.startswith("arm") else "size")
    text, data, bss = (int(x) for x in subprocess.run(
        [size, str(obj)], capture_output=True, text=True, check=True).stdout.splitlines()[1]
        .split()[:3])
    assert text > 0 and data == 0 and bss == 0
    if compiler.startswith("arm"):
        undefined = subprocess.run([har.tool("arm-none-eabi-nm"), "-u", str(obj)],
                                   capture_output=True, text=True, check=True).stdout
        assert "__aeabi_d" not in undefined and "__aeabi_f2d" not in undefined, undefined


# --------------------------------------------------------------------------- bus load


def test_frame_bits_worst_case():
    """135 bits for an 8-byte standard frame with worst-case stuffing and interframe space
    (Davis et al. 2007); 111 without stuffing."""
    assert bus_load.frame_bits(8) == 135 and bus_load.frame_bits(8, False) == 111
    assert bus_load.frame_bits(0) == 55 and bus_load.frame_bits(4) == 95
    with pytest.raises(ValueError):
        bus_load.frame_bits(9)


def test_arm_bus_load_is_at_most_half_and_documented():
    rep = bus_load.arm_bus_load()
    kinds = {r.kind for r in rep.rows}
    assert kinds == {"JointTorqueCmd", "JointFeedback", "JointHeartbeat"}
    assert all(len(r.frame_ids) == 3 for r in rep.rows)  # three modules per bus
    hand = 3 * 500 * (95 + 135) + 3 * 10 * 135
    assert rep.bits_per_second == pytest.approx(hand)
    assert rep.utilisation <= bus_load.LOAD_LIMIT
    assert f"{100 * rep.utilisation:.1f} %" in DOC.read_text()


# --------------------------------------------------------------------------- C encoder vs cantools


@pytest.fixture(scope="module")
def dumped_log(tmp_path_factory):
    out = tmp_path_factory.mktemp("dump")
    exe = out / "dump"
    src = [FW / "protocol" / "tests" / "protocol_log_dump.c",
           *sorted((FW / "protocol" / "src").glob("*.c")), COMMITTED / "uvms_bus.c"]
    subprocess.run([har.tool("gcc"), *har.WARNINGS, *har.FLOAT_WARNINGS, "-O2",
                    *har.SANITIZE, "-I", str(FW / "common" / "include"), "-I",
                    str(FW / "protocol" / "include"), "-I", str(REPO / "generated_c"),
                    *map(str, src), "-o", str(exe), "-lm"], check=True, capture_output=True)
    log = out / "frames.csv"
    r = subprocess.run([str(exe)], capture_output=True, text=True, check=True)
    assert r.stderr == ""
    log.write_text(r.stdout)
    return log


def test_c_encoder_agrees_with_cantools(dumped_log):
    """Frames written by the C layer, decoded by cantools with the DBC: the values are the ones
    the C program encoded, within half an LSB; CRCs valid; counters advance per id."""
    dec = bus_log.decode_log(bus_log.read_log(dumped_log))
    assert not dec.dropped and dec.decoded == 10
    tc = dec.tables["JointTorqueCmd2"]
    assert tc["bus"] == ["clamping_arm"] * 3 and tc["counter"] == [0, 1, 2]
    for k, v in enumerate(tc["torque"]):
        assert abs(v - (-3.21 + 1.5 * k)) <= 0.5e-3 + 1e-6
    fb = dec.tables["JointFeedback3"]
    for k in range(3):
        assert abs(fb["angle"][k] - (0.785398 - 0.1 * k)) <= 0.5 * 1.25e-5 + 1e-6
        assert abs(fb["rate"][k] + 0.0654) <= 1e-4 + 1e-7
        assert abs(fb["torque"][k] - 7.77) <= 1.25e-3 + 1e-6
        assert fb["enabled"][k] == 1 and fb["limited"][k] == (k == 2)
    att = dec.tables["NavAttitude"]
    assert [round(att[s][0], 5) for s in ("phi", "theta", "psi")] == [0.01, -0.02, 3.0]
    g = dec.tables["OperatorGains"]
    assert (g["joint"], g["kp"], g["kd"]) == ([1], [300.0], [20.0])
    hb = dec.tables["JointHeartbeat1"]
    assert (hb["state"], hb["errors"], hb["uptime"]) == ([3], [0x81], [123456])
    sv = dec.tables["VehicleThrusterServo"]
    assert [sv[f"servo{i}"][0] for i in range(4)] == [1100, 1234, 1500, 1900]


def test_bus_log_counts_bad_frames_and_rejects_bad_logs(dumped_log, tmp_path, capsys):
    frames = bus_log.read_log(dumped_log)
    f = frames[0]
    bad = [bus_log.LogFrame(f.t, f.bus, f.id, bytes([f.data[0] ^ 1]) + f.data[1:]),
           bus_log.LogFrame(f.t, f.bus, f.id, f.data[:-1]),
           bus_log.LogFrame(f.t, "host", f.id, f.data),
           bus_log.LogFrame(f.t, f.bus, 0x7FF, f.data)]
    path = tmp_path / "log.csv"
    bus_log.write_log(path, [*frames, *bad])
    assert bus_log.read_log(path) == [*frames, *bad]
    dec = bus_log.decode_log(bus_log.read_log(path))
    assert dec.decoded == 10
    assert dec.dropped == {"bad_crc": 1, "bad_length": 1, "unknown_id": 2}
    assert bus_log.main([str(path), "--out", str(tmp_path / "tables")]) == 0
    assert "JointFeedback3" in capsys.readouterr().out
    header = (tmp_path / "tables" / "JointFeedback3.csv").read_text().splitlines()[0]
    assert header.startswith("t,bus,counter,") and "angle" in header
    broken = tmp_path / "broken.csv"
    broken.write_text("t,bus,id,data\n0.0,can9,0x021,00\n")
    assert bus_log.main([str(broken)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"bus_log: error: {broken}:2: unknown bus 'can9' (one of working_arm, clamping_arm, "
        "host, sim)")


def test_doc_message_table_matches_the_dbc(msgs):
    """Every message kind of the DBC is in docs/protocol.md's table with its id(s) and dlc."""
    doc = DOC.read_text()
    for k in proto.kinds(msgs):
        row = next((line for line in doc.splitlines() if line.startswith(f"| {k.kind} ")), None)
        assert row is not None, k.kind
        assert f"0x{k.frame_id:03X}" in row and f"| {k.length} |" in row, row
