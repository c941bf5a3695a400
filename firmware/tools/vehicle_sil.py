"""Python side of the vehicle firmware's software-in-the-loop library
(firmware/vehicle/include/vehicle/vehicle_sil.h): the host build's libvehicle_sil.so through
ctypes. The input and output names come from the library itself, so this file holds no copy of
the layout.

    sil = VehicleSIL()                       # build/firmware/host/vehicle/libvehicle_sil.so
    out = sil.step({"nav.received": 1, "nav.x": 0.1, ..., "op.command": ARM})
    out["state"], out["W1.torque"], out["wrench.X"]

A period in which nothing arrived is ``sil.step()``. ``step_array`` is the fast path (numpy
arrays indexed by ``sil.input_index`` / ``sil.output_index``).

Frame level: ``VehicleBusSIL`` runs the image's own loop (bus adapter, core, board calls) on the
host board's in-memory queues; ``BusCodec`` makes and reads the uvms_bus.dbc frames (cantools,
E2E CRC and sequence counters) of the peers around it (joint modules, navigation, operator):

    bus, codec = VehicleBusSIL(), BusCodec()
    bus.push(codec.encode("NavPosition", HOST, x=..., y=..., z=...)); ...
    bus.period()
    for f in bus.pop_all(): name, values = codec.decode(f)
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from . import frame_link
from .build import build_dir

VERSION = 1
JOINTS = ("W1", "W2", "W3", "C1", "C2", "C3")
# fw_bus (fw/can_frame.h)
WORKING_ARM, CLAMPING_ARM, HOST, SIM = 0, 1, 2, 3
# vehicle_command and vehicle_state (vehicle_app.h)
ARM, DISARM, START, STOP, CLEAR_FAULTS, SET_MODE, SET_SOURCE = 1, 2, 3, 4, 5, 6, 7
# OperatorCommand.source (uvms_bus.dbc) = vehicle_disturbance_source
SOURCE_NONE, SOURCE_MEASURED, SOURCE_OBSERVER = 0, 1, 2
IDLE, ARMED, RUNNING, DONE, FAULTED = 0, 1, 2, 3, 4


def default_library() -> Path:
    return build_dir("host") / "vehicle" / "libvehicle_sil.so"


def _load(library: Path | None) -> ctypes.CDLL:
    path = Path(library) if library is not None else default_library()
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: build the host firmware "
                                "(uvms firmware build --board host)")
    return ctypes.CDLL(str(path))


class VehicleSIL:
    """One vehicle core (its own state) in this process."""

    def __init__(self, library: Path | None = None) -> None:
        lib = _load(library)
        lib.vehicle_sil_version.restype = ctypes.c_int
        lib.vehicle_sil_size.restype = ctypes.c_size_t
        lib.vehicle_sil_init.argtypes = [ctypes.c_void_p, ctypes.c_size_t]
        lib.vehicle_sil_init.restype = ctypes.c_int
        lib.vehicle_sil_configure.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_double]
        lib.vehicle_sil_configure.restype = ctypes.c_int
        lib.vehicle_sil_n_inputs.restype = ctypes.c_size_t
        lib.vehicle_sil_n_outputs.restype = ctypes.c_size_t
        lib.vehicle_sil_input_name.argtypes = [ctypes.c_size_t]
        lib.vehicle_sil_input_name.restype = ctypes.c_char_p
        lib.vehicle_sil_output_name.argtypes = [ctypes.c_size_t]
        lib.vehicle_sil_output_name.restype = ctypes.c_char_p
        f32p = ctypes.POINTER(ctypes.c_float)
        lib.vehicle_sil_step.argtypes = [ctypes.c_void_p, f32p, ctypes.c_size_t, f32p,
                                         ctypes.c_size_t]
        lib.vehicle_sil_step.restype = ctypes.c_int
        if lib.vehicle_sil_version() != VERSION:
            raise RuntimeError(f"{lib._name}: interface version {lib.vehicle_sil_version()}, "
                               f"this wrapper speaks {VERSION}")
        self._lib = lib
        self.inputs = [lib.vehicle_sil_input_name(i).decode()
                       for i in range(lib.vehicle_sil_n_inputs())]
        self.outputs = [lib.vehicle_sil_output_name(i).decode()
                        for i in range(lib.vehicle_sil_n_outputs())]
        self.input_index = {n: i for i, n in enumerate(self.inputs)}
        self.output_index = {n: i for i, n in enumerate(self.outputs)}
        self._state = ctypes.create_string_buffer(lib.vehicle_sil_size())
        self._in = np.zeros(len(self.inputs), np.float32)
        self._out = np.zeros(len(self.outputs), np.float32)
        self.reset()

    def reset(self) -> None:
        """Start-up again (IDLE, default configuration)."""
        if self._lib.vehicle_sil_init(self._state, len(self._state)) != 0:
            raise RuntimeError("vehicle_sil_init failed")

    def configure(self, name: str, value: float) -> None:
        """Set a vehicle_config field and restart in IDLE."""
        rc = self._lib.vehicle_sil_configure(self._state, name.encode(), float(value))
        if rc == -1:
            raise KeyError(f"unknown configuration field {name!r}")
        if rc != 0:
            raise ValueError(f"invalid value {value!r} for {name}")

    def step_array(self, inputs: np.ndarray) -> np.ndarray:
        """One period from a float32 array of len(inputs); returns a copy of the outputs."""
        inp = np.ascontiguousarray(inputs, dtype=np.float32)
        f32p = ctypes.POINTER(ctypes.c_float)
        rc = self._lib.vehicle_sil_step(self._state, inp.ctypes.data_as(f32p), inp.size,
                                        self._out.ctypes.data_as(f32p), self._out.size)
        if rc != 0:
            raise ValueError(f"inputs must have {len(self.inputs)} values, got {inp.size}")
        return self._out.copy()

    def step(self, values: Mapping[str, float] | None = None) -> dict[str, float]:
        """One period; inputs not named are 0 (nothing arrived)."""
        self._in[:] = 0.0
        for name, v in (values or {}).items():
            self._in[self.input_index[name]] = v
        out = self.step_array(self._in)
        return dict(zip(self.outputs, out.tolist(), strict=True))


def measurement_inputs(q_all: np.ndarray, joint_rates: np.ndarray | None = None,
                       nu: np.ndarray | None = None) -> dict[str, float]:
    """Inputs of a period in which all six joints and navigation report configuration
    ``q_all`` (13: eta, q_w, q_c, valve; the valve is not measured), joint rates (6, or 3 for
    W1..W3 with the clamping arm at rest) and body velocity ``nu``; hash equal, no error."""
    rates = np.zeros(6) if joint_rates is None else np.resize(np.asarray(joint_rates, float), 6)
    if joint_rates is not None and len(joint_rates) == 3:
        rates[3:] = 0.0
    v: dict[str, float] = {"nav.received": 1.0}
    for k, name in enumerate(("x", "y", "z", "phi", "theta", "psi")):
        v[f"nav.{name}"] = float(q_all[k])
    for k, name in enumerate(("u", "v", "w", "p", "q", "r")):
        v[f"nav.{name}"] = 0.0 if nu is None else float(nu[k])
    for k, j in enumerate(JOINTS):
        v[f"{j}.received"] = 1.0
        v[f"{j}.angle"] = float(q_all[6 + k])
        v[f"{j}.rate"] = float(rates[k])
        v[f"{j}.hash_ok"] = 1.0
    return v


class VehicleBusSIL:
    """The vehicle at the frame level: the library's one loop on the host board's queues (one
    per process: every instance drives the same vehicle, and ``__init__`` restarts it)."""

    def __init__(self, library: Path | None = None) -> None:
        lib = _load(library)
        u8p = ctypes.POINTER(ctypes.c_ubyte)
        uintp = ctypes.POINTER(ctypes.c_uint)
        lib.vehicle_sil_bus_push.argtypes = [ctypes.c_int, ctypes.c_uint, ctypes.c_uint, u8p]
        lib.vehicle_sil_bus_push.restype = ctypes.c_int
        lib.vehicle_sil_bus_pop.argtypes = [ctypes.c_int, uintp, uintp, u8p]
        lib.vehicle_sil_bus_pop.restype = ctypes.c_int
        lib.vehicle_sil_bus_thrusters.argtypes = [ctypes.POINTER(ctypes.c_ushort)] * 2
        lib.vehicle_sil_bus_outputs.argtypes = [ctypes.POINTER(ctypes.c_float), ctypes.c_size_t]
        lib.vehicle_sil_output_name.argtypes = [ctypes.c_size_t]
        lib.vehicle_sil_output_name.restype = ctypes.c_char_p
        lib.vehicle_sil_n_outputs.restype = ctypes.c_size_t
        self._lib = lib
        self.outputs_names = [lib.vehicle_sil_output_name(i).decode()
                              for i in range(lib.vehicle_sil_n_outputs())]
        lib.vehicle_sil_bus_init()

    def push(self, frame: frame_link.Frame) -> None:
        buf = (ctypes.c_ubyte * 8)(*frame.data)
        if self._lib.vehicle_sil_bus_push(frame.bus, frame.id, len(frame.data), buf) != 0:
            raise ValueError(f"vehicle refused {frame} (queue full or invalid)")

    def period(self) -> None:
        self._lib.vehicle_sil_bus_period()

    def pop_all(self) -> list[frame_link.Frame]:
        """Every frame the vehicle sent since the last call, bus by bus in sending order."""
        out = []
        ident, dlc, data = ctypes.c_uint(), ctypes.c_uint(), (ctypes.c_ubyte * 8)()
        for bus in (WORKING_ARM, CLAMPING_ARM, HOST, SIM):
            while self._lib.vehicle_sil_bus_pop(bus, ctypes.byref(ident), ctypes.byref(dlc),
                                                data):
                out.append(frame_link.Frame(bus, ident.value, bytes(data[:dlc.value])))
        return out

    def thrusters(self) -> tuple[list[int], list[int]]:
        esc, servo = (ctypes.c_ushort * 4)(), (ctypes.c_ushort * 4)()
        self._lib.vehicle_sil_bus_thrusters(esc, servo)
        return list(esc), list(servo)

    def outputs(self) -> dict[str, float]:
        """The core's outputs of the last period (names as VehicleSIL.outputs)."""
        arr = (ctypes.c_float * len(self.outputs_names))()
        self._lib.vehicle_sil_bus_outputs(arr, len(arr))
        return dict(zip(self.outputs_names, list(arr), strict=True))


class BusCodec:
    """uvms_bus.dbc frames with the protocol's end-to-end protection: byte 0 CRC-8/AUTOSAR over
    the id and bytes 1.., bits 0..3 of byte 1 a sequence counter per (bus, id) of this sender
    (docs/protocol.md)."""

    def __init__(self) -> None:
        import cantools

        from .bus_log import DBC, e2e_crc

        self._db = cantools.database.load_file(str(DBC))
        self._crc = e2e_crc
        self._counters: dict[tuple[int, int], int] = {}

    def encode(self, name: str, bus: int, **signals: float) -> frame_link.Frame:
        msg = self._db.get_message_by_name(name)
        key = (bus, msg.frame_id)
        counter = self._counters.get(key, 0)
        self._counters[key] = (counter + 1) % 16
        values = {s.name: 0 for s in msg.signals}
        values.update(signals, crc=0, counter=counter)
        data = bytearray(msg.encode(values, strict=True))
        data[0] = self._crc(msg.frame_id, bytes(data))
        return frame_link.Frame(bus, msg.frame_id, bytes(data))

    def decode(self, frame: frame_link.Frame) -> tuple[str, dict[str, float]]:
        """Name and signals of a frame whose CRC holds (ValueError otherwise)."""
        msg = self._db.get_message_by_frame_id(frame.id)
        if frame.data[0] != self._crc(frame.id, frame.data):
            raise ValueError(f"bad E2E CRC in {frame}")
        return msg.name, msg.decode(frame.data, decode_choices=False)

    def frame_id(self, name: str) -> int:
        return self._db.get_message_by_name(name).frame_id
