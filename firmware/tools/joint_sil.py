"""Python side of the joint firmware's software-in-the-loop library
(firmware/joint/include/joint/joint_sil.h): the host build's libjoint_sil.so through ctypes.

    sil = JointModuleSIL(module=0)            # W1; build/firmware/host/joint/libjoint_sil.so
    sil.enable()
    for k in range(n):                        # one call per outer period (500 Hz)
        sil.torque(tau_cmd[k])                # a JointTorqueCmd frame, as the vehicle sends it
        r = sil.period(q[k], qd[k])           # the UVMS plant's joint angle and rate
        r.torque_nm                           # torque delivered to the link over the period

The plant matrices are computed here from the sympy model
(``modeling.joint_module.discrete_imposed_motion_plant``) and handed to the library, which
runs the firmware's core and bus node on them. ``JointCore`` is the bare core, one torque-loop
period per call, for tests that simulate their own plant.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .build import build_dir

NX, NU = 7, 2
MAX_FRAMES = 16
JOINTS = ("W1", "W2", "W3", "C1", "C2", "C3")
STATE_INIT, STATE_DISABLED, STATE_ENABLED, STATE_FAULT = 0, 1, 2, 3
RX_RESULTS = ("accepted", "bad_argument", "unknown_id", "not_addressed", "bad_length",
              "bad_crc", "bad_content", "repeated", "out_of_sequence")


class Plant(ctypes.Structure):
    _fields_ = [("a", ctypes.c_double * (NX * NX)), ("b", ctypes.c_double * (NX * NU)),
                ("c_sensed", ctypes.c_double * NX), ("d_sensed", ctypes.c_double * NU),
                ("c_load", ctypes.c_double * NX), ("d_load", ctypes.c_double * NU),
                ("dt", ctypes.c_double)]


class _Result(ctypes.Structure):
    _fields_ = [("torque_nm", ctypes.c_double), ("sensed_torque_nm", ctypes.c_double),
                ("seal_torque_nm", ctypes.c_double), ("duty", ctypes.c_int32),
                ("state", ctypes.c_int32), ("errors", ctypes.c_uint32),
                ("n_frames", ctypes.c_uint32), ("feedback_angle_rad", ctypes.c_float),
                ("feedback_rate_rad_s", ctypes.c_float), ("feedback_torque_nm", ctypes.c_float),
                ("feedback_flags", ctypes.c_uint32)]


@dataclass(frozen=True)
class PeriodResult:
    torque_nm: float          # mean torque delivered to the link (load torque - true seal)
    sensed_torque_nm: float
    seal_torque_nm: float
    duty: int
    state: int
    errors: int
    frames: tuple[tuple[int, bytes], ...]  # (id, payload) the module sent in the period
    feedback_angle_rad: float
    feedback_rate_rad_s: float
    feedback_torque_nm: float
    feedback_flags: int       # bit 0 enabled, 1 fault, 2 saturated, 3 limited


def default_library() -> Path:
    return build_dir("host") / "joint" / "libjoint_sil.so"


def _load(library: Path | None) -> ctypes.CDLL:
    path = Path(library) if library is not None else default_library()
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: build the host firmware "
                                "(uvms firmware build --board host)")
    lib = ctypes.CDLL(str(path))
    vp, u8p, u32p = ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint8), ctypes.POINTER(ctypes.c_uint32)
    sig = {
        "joint_sil_size": ([], ctypes.c_size_t),
        "joint_sil_init": ([vp, ctypes.c_int, ctypes.POINTER(Plant), ctypes.c_int,
                            ctypes.c_double, ctypes.c_int, ctypes.c_uint64, ctypes.c_double,
                            ctypes.c_double], ctypes.c_int),
        "joint_sil_default_back_emf_feedforward": ([], ctypes.c_double),
        "joint_sil_receive": ([vp, ctypes.c_uint32, ctypes.c_uint8, u8p], ctypes.c_int),
        "joint_sil_send_enable": ([vp, ctypes.c_int], ctypes.c_int),
        "joint_sil_send_torque": ([vp, ctypes.c_float], ctypes.c_int),
        "joint_sil_send_clear": ([vp, ctypes.c_uint16], ctypes.c_int),
        "joint_sil_send_hash_word": ([vp, ctypes.c_uint8, u8p], ctypes.c_int),
        "joint_sil_period": ([vp, ctypes.c_double, ctypes.c_double, ctypes.POINTER(_Result)],
                             ctypes.c_int),
        "joint_sil_frame": ([vp, ctypes.c_uint32, u32p, u8p, u8p], ctypes.c_int),
        "joint_sil_rx_counters": ([vp, u32p, ctypes.c_uint32], ctypes.c_uint32),
        "joint_sil_core_size": ([], ctypes.c_size_t),
        "joint_sil_core_init": ([vp, ctypes.c_int, ctypes.c_int, ctypes.c_double], ctypes.c_int),
        "joint_sil_core_step": ([vp, ctypes.c_int32, ctypes.c_uint32, ctypes.c_uint32],
                                ctypes.c_int32),
        "joint_sil_core_command": ([vp, ctypes.c_float], ctypes.c_int),
        "joint_sil_core_enable": ([vp, ctypes.c_int], ctypes.c_int),
        "joint_sil_core_clear": ([vp, ctypes.c_uint32], None),
        "joint_sil_core_state": ([vp], ctypes.c_int32),
        "joint_sil_core_errors": ([vp], ctypes.c_uint32),
        "joint_sil_core_seal_estimate": ([vp], ctypes.c_float),
        "joint_sil_core_velocity": ([vp], ctypes.c_float),
        "joint_sil_core_sensed_torque": ([vp], ctypes.c_float),
    }
    for name, (args, res) in sig.items():
        fn = getattr(lib, name)
        fn.argtypes = args
        fn.restype = res
    return lib


def plant_struct(joint_module) -> Plant:
    """The library's plant from the sympy model's imposed-motion variant."""
    from modeling import joint_module as jmod

    d = jmod.discrete_imposed_motion_plant(joint_module)
    p = Plant()
    p.a[:] = d.A.ravel().tolist()
    p.b[:] = d.B.ravel().tolist()
    p.c_sensed[:] = d.C[d.outputs.index("sensed_torque")].tolist()
    p.d_sensed[:] = d.D[d.outputs.index("sensed_torque")].tolist()
    p.c_load[:] = d.C[d.outputs.index("load_torque")].tolist()
    p.d_load[:] = d.D[d.outputs.index("load_torque")].tolist()
    p.dt = d.T
    return p


def _bytes4(b: bytes) -> ctypes.Array:
    if len(b) != 4:
        raise ValueError("a hash word is 4 bytes")
    return (ctypes.c_uint8 * 4)(*b)


class JointModuleSIL:
    """One joint module (firmware core + bus node) on the imposed-motion plant."""

    def __init__(self, module: int | str = 0, params=None, friction_compensation: bool = True,
                 back_emf_feedforward: float | None = None, noise: bool = True, seed: int = 0,
                 angle_rad: float = 0.0, velocity_rad_s: float = 0.0,
                 library: Path | None = None) -> None:
        from modeling.params import load_params

        self.lib = _load(library)
        self.module = JOINTS.index(module) if isinstance(module, str) else int(module)
        params = params if params is not None else load_params()
        self._plant = plant_struct(params.joint_module)
        beta = (self.lib.joint_sil_default_back_emf_feedforward() if back_emf_feedforward is None
                else float(back_emf_feedforward))
        self._buf = ctypes.create_string_buffer(self.lib.joint_sil_size())
        rc = self.lib.joint_sil_init(self._buf, self.module, ctypes.byref(self._plant),
                                     int(friction_compensation), beta, int(noise), int(seed),
                                     float(angle_rad), float(velocity_rad_s))
        if rc != 0:
            raise ValueError(f"joint_sil_init refused module {module!r} (code {rc})")

    def _ok(self, rc: int, what: str) -> None:
        if rc != 0:
            raise ValueError(f"joint_sil: {what} refused (code {rc})")

    def enable(self, on: bool = True) -> None:
        self._ok(self.lib.joint_sil_send_enable(self._buf, int(on)), "enable")

    def torque(self, torque_nm: float) -> None:
        self._ok(self.lib.joint_sil_send_torque(self._buf, float(torque_nm)), "torque command")

    def clear(self, mask: int = 0xFFFF) -> None:
        self._ok(self.lib.joint_sil_send_clear(self._buf, int(mask)), "error clear")

    def hash_word(self, index: int, word: bytes) -> None:
        self._ok(self.lib.joint_sil_send_hash_word(self._buf, int(index), _bytes4(word)),
                 "hash query")

    def receive(self, frame_id: int, data: bytes) -> None:
        """A frame of the module's arm bus from elsewhere (e.g. the vehicle firmware)."""
        buf = (ctypes.c_uint8 * 8)(*data.ljust(8, b"\0")[:8])
        self._ok(self.lib.joint_sil_receive(self._buf, int(frame_id), len(data), buf), "frame")

    def period(self, angle_rad: float, velocity_rad_s: float) -> PeriodResult:
        r = _Result()
        self._ok(self.lib.joint_sil_period(self._buf, float(angle_rad), float(velocity_rad_s),
                                           ctypes.byref(r)), "period")
        frames = []
        ident, dlc, data = ctypes.c_uint32(), ctypes.c_uint8(), (ctypes.c_uint8 * 8)()
        for i in range(r.n_frames):
            self.lib.joint_sil_frame(self._buf, i, ctypes.byref(ident), ctypes.byref(dlc), data)
            frames.append((ident.value, bytes(data[:dlc.value])))
        return PeriodResult(r.torque_nm, r.sensed_torque_nm, r.seal_torque_nm, r.duty, r.state,
                            r.errors, tuple(frames), r.feedback_angle_rad, r.feedback_rate_rad_s,
                            r.feedback_torque_nm, r.feedback_flags)

    def rx_counters(self) -> dict[str, int]:
        dropped = (ctypes.c_uint32 * len(RX_RESULTS))()
        accepted = self.lib.joint_sil_rx_counters(self._buf, dropped, len(RX_RESULTS))
        out = {name: int(v) for name, v in zip(RX_RESULTS, dropped, strict=True)}
        out["accepted"] = int(accepted)
        return out


class JointCore:
    """The bare firmware core: one torque-loop period per ``step`` with a raw sample."""

    def __init__(self, module: int = 0, friction_compensation: bool = True,
                 back_emf_feedforward: float | None = None, library: Path | None = None) -> None:
        self.lib = _load(library)
        beta = (self.lib.joint_sil_default_back_emf_feedforward() if back_emf_feedforward is None
                else float(back_emf_feedforward))
        self._buf = ctypes.create_string_buffer(self.lib.joint_sil_core_size())
        if self.lib.joint_sil_core_init(self._buf, int(module), int(friction_compensation),
                                        beta) != 0:
            raise ValueError(f"joint_sil_core_init refused module {module!r}")
        self.step = lambda adc, count, faults=0: self.lib.joint_sil_core_step(
            self._buf, int(adc), int(count) & 0xFFFFFFFF, int(faults))

    def command(self, torque_nm: float) -> int:
        return self.lib.joint_sil_core_command(self._buf, float(torque_nm))

    def enable(self, on: bool = True) -> bool:
        return bool(self.lib.joint_sil_core_enable(self._buf, int(on)))

    def clear(self, mask: int = 0xFFFF) -> None:
        self.lib.joint_sil_core_clear(self._buf, int(mask))

    @property
    def state(self) -> int:
        return self.lib.joint_sil_core_state(self._buf)

    @property
    def errors(self) -> int:
        return self.lib.joint_sil_core_errors(self._buf)

    @property
    def seal_estimate(self) -> float:
        return self.lib.joint_sil_core_seal_estimate(self._buf)

    @property
    def velocity(self) -> float:
        return self.lib.joint_sil_core_velocity(self._buf)


# --------------------------------------------------------------------------- rig closed loop


@dataclass(frozen=True)
class RigRun:
    """A run of the firmware core on the discretised joint plant (one sample per period)."""

    t: np.ndarray
    command: np.ndarray
    output_torque: np.ndarray  # delivered to the load: sensed + sensor damping - true seal
    sensed_torque: np.ndarray
    duty: np.ndarray           # hardware sign
    angle: np.ndarray
    errors: int


def rig_run(command: np.ndarray, params=None, module: int = 0, locked: bool = False,
            seal: bool = True, friction_compensation: bool = True,
            back_emf_feedforward: float | None = None, library: Path | None = None) -> RigRun:
    """The C core (``JointCore``) closed around the joint plant of the sympy model
    (``modeling.joint_module.discrete_plant``, rig or locked output) in Python: the true seal
    (``true_seal``, exact Dahl update from the output angle's change each period + viscous),
    the sensors quantised with the module's calibration (ADC rounded, encoder floored; no
    noise, so a run is deterministic). Period k: outputs, sensors, core step, plant step with
    the duty (it acts in period k + 1: the plant's register state)."""
    from modeling import joint_module as jmod
    from modeling.params import load_params

    params = params if params is not None else load_params()
    jm = params.joint_module
    cal = jm.joints[module]
    plant = jmod.discrete_plant(jm, "locked" if locked else "rig")
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    sigma0, tc, b = jmod.true_seal(params, cal.joint)
    core = JointCore(module, friction_compensation, back_emf_feedforward, library)
    outs = list(plant.outputs)
    i_s, i_o = outs.index("sensed_torque"), outs.index("output_torque")
    i_q = outs.index("output_angle") if not locked else None
    n = len(command)
    res = {k: np.zeros(n) for k in ("out", "sensed", "duty", "angle")}
    x = np.zeros(A.shape[0])
    u = np.zeros(B.shape[1])
    dahl, q_prev = 0.0, 0.0
    zero, direction = cal.encoder_zero_counts, cal.encoder_direction
    counts_per_rad = cal.encoder_counts_per_rev / (2 * np.pi)
    step = core.step

    offset, gain = cal.torque_offset_counts, cal.torque_gain
    iq_o = plant.states.index("q_o") if not locked else None
    iw_o = plant.states.index("w_o") if not locked else None

    def sample(y: np.ndarray) -> tuple[int, int]:
        adc = min(max(math.floor(offset + float(y[i_s]) / gain + 0.5), 0), 4095)
        q = float(y[i_q]) if i_q is not None else 0.0
        return adc, (zero + math.floor(direction * q * counts_per_rad)) & 0xFFFFFFFF

    y = C @ x
    adc, count = sample(y)
    step(adc, count)
    core.enable(True)
    command_fn = core.lib.joint_sil_core_command
    buf = core._buf
    for k in range(n):
        if iq_o is not None:
            q = float(x[iq_o])
            if seal:
                dahl = jmod.dahl_update(dahl, q - q_prev, sigma0, tc)
                u[1] = dahl + b * float(x[iw_o])
            q_prev = q
        y = C @ x + D @ u
        adc, count = sample(y)
        command_fn(buf, float(command[k]))
        duty = step(adc, count)
        res["out"][k], res["sensed"][k] = y[i_o], y[i_s]
        res["duty"][k] = duty
        if i_q is not None:
            res["angle"][k] = y[i_q]
        u[0] = cal.motor_direction * duty
        x = A @ x + B @ u
    return RigRun(np.arange(n) * plant.T, np.asarray(command, float), res["out"], res["sensed"],
                  res["duty"], res["angle"], core.errors)


def predicted_output_torque(command: np.ndarray, params=None, module: int = 0,
                            locked: bool = False, back_emf_feedforward: float | None = None,
                            library: Path | None = None) -> np.ndarray:
    """python-control's prediction of the designed closed loop for the same command: the
    joint plant without a seal (ideal compensation) and the firmware's linear law, built as
    python-control blocks and interconnected: PI kp + ki T z / (z - 1) on the sensed torque's
    error, minus the torque-rate term k_dt (1 - a_r)(z - 1) / (T (z - a_r)) on the sensed torque,
    plus beta k_e N / V_count times the rate estimate (1 - a)(z - 1) / (T (z - a)) of the
    output angle. Limits, slew and quantisation are not in it."""
    import control as ct

    from modeling import joint_module as jmod
    from modeling.params import load_params

    params = params if params is not None else load_params()
    jm = params.joint_module
    cal = jm.joints[module]
    plant = jmod.discrete_plant(jm, "locked" if locked else "rig")
    T = plant.T
    if back_emf_feedforward is None:
        back_emf_feedforward = _load(library).joint_sil_default_back_emf_feedforward()
    outs = list(plant.outputs)
    P = ct.ss(plant.A, plant.B[:, :1], plant.C, plant.D[:, :1], dt=T, inputs=["u"],
              outputs=outs, name="plant")
    kp, kiT = cal.pi_kp, cal.pi_ki * T
    pi = ct.tf2io(ct.tf([kp + kiT, -kp], [1.0, -1.0], T), inputs=["e"], outputs=["u_pi"],
                  name="pi")
    err = ct.summing_junction(inputs=["r", "-sensed_torque"], output="e", dt=T, name="err")
    a = float(np.exp(-2 * np.pi * jm.torque_loop.velocity_filter_hz * T))
    k_emf = (back_emf_feedforward * jm.gear.ratio * jm.motor.torque_constant
             * jm.driver.duty_full_scale / jm.driver.bus_voltage)
    a_r = float(np.exp(-2 * np.pi * jm.torque_loop.torque_rate_filter_hz * T))
    k_r = cal.torque_rate_gain * (1 - a_r) / T
    d_term = ct.tf2io(ct.tf([k_r, -k_r], [1.0, -a_r], T), inputs=["sensed_torque"],
                      outputs=["u_d"], name="torque_rate")
    blocks = [P, pi, err, d_term]
    if locked:
        total = ct.summing_junction(inputs=["u_pi", "-u_d"], output="u", dt=T, name="sum")
    else:
        rate = ct.tf2io(ct.tf([(1 - a) / T * k_emf, -(1 - a) / T * k_emf], [1.0, -a], T),
                        inputs=["output_angle"], outputs=["u_ff"], name="emf")
        total = ct.summing_junction(inputs=["u_pi", "u_ff", "-u_d"], output="u", dt=T,
                                    name="sum")
        blocks.append(rate)
    blocks.append(total)
    loop = ct.interconnect(blocks, inplist=["r"], outlist=["output_torque"], dt=T)
    t = np.arange(len(command)) * T
    return np.asarray(ct.forced_response(loop, T=t, U=np.asarray(command, float)).outputs)
