"""Processor-in-the-loop run: the vehicle firmware image under QEMU (firmware/tools/vehicle_pil.py)
in lock-step with a host process that holds the plant (validation/pil_plant.py), the six joint
modules (the joint firmware's host build on its joint model, firmware/tools/joint_sil.py) and
navigation and the operator. Every control period the host and the image exchange the frames of
the real buses (uvms_bus.dbc, E2E-protected, firmware/tools/vehicle_sil.py BusCodec):

period k (t_k = k T, T = 1 / controller rate), from the START period on:

1. to the image: the JointFeedback (and heartbeat, hash reply) frames the six modules sent in
   their period k - 1, the four Nav frames of the plant's state at t_k (eta and the body
   velocity nu = rows 0..5 of F q_u_dot), the operator's command when one is due, PeriodSync;
2. from the image: JointTorqueCmd (and enable, clear, hash query) frames on the arm buses, the
   telemetry on the host bus, VehicleThrusterEsc and VehicleThrusterServo, which end the period;
3. each module takes its frames and runs its torque loop over [t_k, t_k+1) with the plant's
   joint angle and rate at t_k (the imposed motion of joint_sil.h); the torque it delivered to
   the link over the period is the plant's joint torque;
4. the body wrench: what the thrusters make of the period's ESC and servo pulses (the inverse
   of the ESC curve and the servo map, then B(tilt) f: validation/thruster_allocation.py
   Allocator.wrench_of_pulses), held over the period; the thrusters' own dynamics (spin-up,
   servo lag) are not modelled. ``wrench_source="telemetry"`` instead takes the commanded body
   wrench of the VehicleForce / VehicleMoment telemetry (every 10th period, 0.01 N), held
   between its frames (a diagnosis of the allocation's share of the difference);
5. the plant steps over [t_k, t_k+1) with [wrench, joint torques] and the scenario's
   disturbance.

Before START, the handshake (SET_MODE, the image's parameter-hash check of every module, ARM)
runs with the plant held at its start configuration: those periods are not part of the
experiment. The Python closed loop it is compared with (validation/pil_check.py) measures the
true state at t_k and applies its torques exactly; the PIL loop adds the float controller, the
bus quantisation, the one period the joint feedback is old, the torque loops' dynamics and
sensor noise, and the thrusters' pulse quantisation.

The disturbance scenario, ``compensation``: "none" (the image's default source: the
disturbance acts on the plant only; the reference is the Python case without compensation),
"measured" (the handshake selects source measured with OperatorCommand set_source and every
period carries the scenario's disturbance in a DisturbanceWrench frame, X Y N at 0.01 N: the
known disturbance thruster; reference: the Python case compensating the known f_d) or
"observer" (source observer: the firmware's disturbance observer, sliced over 7 periods;
reference: the Python case with its observer run every period, "observer-compensation").
"""

from __future__ import annotations

import contextlib
import hashlib
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from firmware.tools import build as fb
from firmware.tools.frame_link import Frame
from firmware.tools.joint_sil import JointModuleSIL
from firmware.tools.vehicle_pil import VehicleQemu
from firmware.tools.vehicle_sil import (
    ARM,
    CLAMPING_ARM,
    FAULTED,
    HOST,
    SET_MODE,
    SET_SOURCE,
    SIM,
    SOURCE_MEASURED,
    SOURCE_NONE,
    SOURCE_OBSERVER,
    START,
    WORKING_ARM,
    BusCodec,
)
from modeling.controller import MODES
from modeling.model import UVMSModel
from modeling.thrusters import build_thrusters

from .closed_loop import ClosedLoop, ClosedLoopCase, ClosedLoopResult
from .pil_plant import PLANTS, CasadiPlant, FmuPlant
from .scenarios import SCENARIO_NAMES
from .thruster_allocation import Allocator

# --mode names of the command line -> controller mode (modeling.controller.MODES)
PIL_MODES = {"cooperative": "cooperative", "non-cooperative": "non-cooperative",
             "vehicle-only": "vehicle-compensation"}
WRENCH_SOURCES = ("pulses", "telemetry")
# --compensation of the disturbance scenario -> OperatorCommand.source
COMPENSATIONS = {"none": SOURCE_NONE, "measured": SOURCE_MEASURED, "observer": SOURCE_OBSERVER}
DEFAULT_WRENCH_SOURCE = "pulses"
MAX_HANDSHAKE_PERIODS = 200  # the hash check needs 8 words per module, one per period
IDLE_AFTER_ARM = 2  # periods between ARM and START: the modules take the enable


class PilError(RuntimeError):
    """The run could not be made (image, link, handshake); one line."""


def default_image() -> Path:
    return fb.build_dir("qemu-mps2-an386") / "vehicle" / "vehicle.elf"


def pil_case(model: UVMSModel, scenario: str, mode: str, duration: float,
             compensation: str = "none") -> ClosedLoopCase:
    """The Python closed-loop case the PIL run reproduces (module docstring)."""
    if scenario not in SCENARIO_NAMES:
        raise ValueError(f"unknown scenario {scenario!r} (known: {', '.join(SCENARIO_NAMES)})")
    if mode not in PIL_MODES:
        raise ValueError(f"unknown mode {mode!r} (known: {', '.join(PIL_MODES)})")
    if compensation not in COMPENSATIONS:
        raise ValueError(f"unknown compensation {compensation!r} (known: "
                         f"{', '.join(COMPENSATIONS)})")
    ctrl_mode = PIL_MODES[mode]
    if scenario == "valve-turn":
        if compensation != "none":
            raise ValueError("the valve-turn scenario has no disturbance to compensate")
        return ClosedLoopCase(ctrl_mode, mode=ctrl_mode, duration=duration)
    f = model.params.disturbance.wrench
    prefix = "" if mode == "cooperative" else f"{ctrl_mode}-"
    if compensation == "none":
        return ClosedLoopCase(f"{prefix}no-compensation", mode=ctrl_mode, disturbance=f,
                              compensate=False, duration=duration)
    if compensation == "measured":
        return ClosedLoopCase(f"{prefix}measured-compensation", mode=ctrl_mode, disturbance=f,
                              compensate=True, duration=duration)
    # The firmware runs its observer at [observer] firmware_bandwidth (its joint rates are the
    # modules' encoder rates): the reference runs the Python observer at the same bandwidth.
    return ClosedLoopCase(f"{prefix}observer-compensation", mode=ctrl_mode, disturbance=f,
                          compensate=True, observer=True, duration=duration,
                          observer_bandwidth=model.params.observer.firmware_bandwidth)


@dataclass
class FirmwareLog:
    """What the image put on the buses, per task period."""

    torque_cmd: np.ndarray  # (N, 6) JointTorqueCmd, N m
    esc_pulse_us: np.ndarray  # (N, 4)
    servo_pulse_us: np.ndarray  # (N, 4)
    wrench_telemetry: np.ndarray  # (N, 6) last VehicleForce / VehicleMoment, N and N m
    valve_telemetry: np.ndarray  # (N,) last VehicleValve.valve_angle (rad)
    state: np.ndarray  # (N,) last VehicleStatus.state
    joint_state: np.ndarray  # (N, 6) the modules' states (joint_sil.h)
    f_d_hat: np.ndarray  # (N, 2) last VehicleDisturbance estimate X, Y (N)
    unexplained: np.ndarray  # (N,) its max |r_unexplained| (N m)
    # The modules' side of the joint torques over [t_k, t_k+1) (validation/pil_observer_inputs.py):
    sensed_torque: np.ndarray  # (N, 6) mean torque-sensor reading, N m
    seal_torque: np.ndarray  # (N, 6) mean true seal torque (between sensor and link), N m
    feedback_rate: np.ndarray  # (N, 6) the modules' JointFeedback rate of the period, rad/s
    feedback_torque: np.ndarray  # (N, 6) their JointFeedback torque (sensed - seal estimate)


@dataclass
class PilRun:
    result: ClosedLoopResult  # the plant's side, in validation.closed_loop's layout
    firmware: FirmwareLog
    scenario: str
    mode: str
    plant: str
    wrench_source: str
    handshake_periods: int
    frames_sha256: str  # every frame both ways, in order (determinism)
    frames_exchanged: int
    fault_time: float | None = None  # first VehicleStatus FAULTED of the task (s)
    wall_seconds: float = 0.0  # the task periods (not the handshake, not the set-up)
    setup_seconds: float = 0.0
    extra: dict[str, object] = field(default_factory=dict)
    compensation: str = "none"  # disturbance scenario: COMPENSATIONS


def _module_of(frame: Frame) -> int:
    """Module 0..5 of an arm-bus frame: ids of the joint messages end in the node 1..3."""
    return (0 if frame.bus == WORKING_ARM else 3) + (frame.id & 0xF) - 1


class _Host:
    """The peers of the image for one run: joint modules, navigation, operator."""

    def __init__(self, model: UVMSModel, codec: BusCodec, q0: np.ndarray) -> None:
        self.model = model
        self.codec = codec
        self.F = model["F"]
        params = model.params
        self.modules = [JointModuleSIL(m, params=params, seed=m, angle_rad=float(q0[6 + m]))
                        for m in range(6)]
        self.pending: list[Frame] = []  # the modules' frames for the next period
        self.digest = hashlib.sha256()
        self.frames = 0
        self.torque_cmd = np.zeros(6)
        self.esc = np.full(4, 1500.0)
        self.servo = np.full(4, 1500.0)
        self.wrench_telemetry = np.zeros(6)
        self.valve_telemetry = float("nan")
        self.state = -1  # VehicleStatus (every 50 periods): last state and mode
        self.mode = -1
        self.hash_queries = 0
        self.enables: list[int] = []
        self.measured: tuple[float, float, float] | None = None  # DisturbanceWrench X Y N
        self.f_d_hat = np.zeros(2)  # last VehicleDisturbance estimate X, Y
        self.unexplained = 0.0  # its max |r_unexplained|
        self.source = -1
        self.sensed = np.zeros(6)  # last joint_period: mean sensed torque per module
        self.seal = np.zeros(6)  # and its mean true seal torque
        self.rate = np.zeros(6)  # and its JointFeedback rate
        self.reported = np.zeros(6)  # and its JointFeedback torque

    def _log(self, direction: bytes, frames: list[Frame]) -> None:
        for f in frames:
            self.digest.update(direction + bytes((f.bus,)) + f.id.to_bytes(4, "little")
                               + bytes((len(f.data),)) + f.data)
        self.frames += len(frames)

    def velocities(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """zeta = F q_u_dot: body velocity nu (0..5) and joint rates (6..11)."""
        return np.asarray(self.F(q) @ qd).ravel()

    def nav_frames(self, q: np.ndarray, zeta: np.ndarray) -> list[Frame]:
        c = self.codec
        eta, nu = q[0:6], zeta[0:6]
        return [c.encode("NavPosition", HOST, x=eta[0], y=eta[1], z=eta[2]),
                c.encode("NavAttitude", HOST, phi=eta[3], theta=eta[4], psi=eta[5]),
                c.encode("NavLinearVelocity", HOST, u=nu[0], v=nu[1], w=nu[2]),
                c.encode("NavAngularVelocity", HOST, p=nu[3], q=nu[4], r=nu[5])]

    def exchange(self, vehicle: VehicleQemu, q: np.ndarray, zeta: np.ndarray,
                 command: tuple[int, int] | tuple[int, int, int] | None) -> list[Frame]:
        """One period: frames to the image, its answer decoded and routed to the modules.
        ``command``: (command, mode) or (command, mode, source)."""
        sent = [*self.pending, *self.nav_frames(q, zeta)]
        if self.measured is not None:
            fx, fy, mz = self.measured
            sent.append(self.codec.encode("DisturbanceWrench", HOST, fx=fx, fy=fy, mz=mz))
        if command is not None:
            source = command[2] if len(command) > 2 else 0
            sent.append(self.codec.encode("OperatorCommand", HOST, command=command[0],
                                          mode=command[1], source=source))
        self.pending = []
        got = vehicle.period(sent)
        self._log(b">", sent)
        self._log(b"<", got)
        self.hash_queries = 0
        self.enables = []
        decode = self.codec.decode
        for f in got:
            if f.bus in (WORKING_ARM, CLAMPING_ARM):
                m = _module_of(f)
                self.modules[m].receive(f.id, f.data)
                kind = f.id & 0xF0
                if kind == 0x20:  # JointTorqueCmd
                    self.torque_cmd[m] = decode(f)[1]["torque"]
                elif kind == 0x50:  # JointHashQuery
                    self.hash_queries += 1
                elif kind == 0x10:  # JointEnable
                    self.enables.append(m if decode(f)[1]["enable"] else -1 - m)
            elif f.bus == SIM:
                name, v = decode(f)
                if name == "VehicleThrusterEsc":
                    self.esc[:] = [v[f"esc{i}"] for i in range(4)]
                else:
                    self.servo[:] = [v[f"servo{i}"] for i in range(4)]
            elif f.bus == HOST:
                name, v = decode(f)
                if name == "VehicleForce":
                    self.wrench_telemetry[0:3] = [v["fx"], v["fy"], v["fz"]]
                elif name == "VehicleMoment":
                    self.wrench_telemetry[3:6] = [v["mx"], v["my"], v["mz"]]
                elif name == "VehicleStatus":
                    self.state, self.mode = int(v["state"]), int(v["mode"])
                elif name == "VehicleValve":
                    self.valve_telemetry = float(v["valve_angle"])
                elif name == "VehicleDisturbance":
                    self.f_d_hat[:] = [v["fx_hat"], v["fy_hat"]]
                    self.unexplained = float(v["unexplained"])
                    self.source = int(v["source"])
        return got

    def joint_period(self, q: np.ndarray, zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The six torque loops over the coming period; delivered torques and module states
        (the sensed and seal torques of the period in ``sensed`` and ``seal``)."""
        rates = zeta[6:12]
        torque, states = np.zeros(6), np.zeros(6, int)
        for m, mod in enumerate(self.modules):
            r = mod.period(float(q[6 + m]), float(rates[m]))
            torque[m], states[m] = r.torque_nm, r.state
            self.sensed[m], self.seal[m] = r.sensed_torque_nm, r.seal_torque_nm
            self.rate[m] = r.feedback_rate_rad_s
            self.reported[m] = r.feedback_torque_nm
            bus = WORKING_ARM if m < 3 else CLAMPING_ARM
            self.pending += [Frame(bus, ident, data) for ident, data in r.frames]
        return torque, states


def run_pil(model: UVMSModel, loop: ClosedLoop, scenario: str, mode: str, duration: float,
            plant: str = "casadi", image: Path | None = None, fmu_path: Path | None = None,
            wrench_source: str = DEFAULT_WRENCH_SOURCE,
            progress: Callable[[str], None] | None = None,
            tamper: Callable[[np.ndarray], np.ndarray] | None = None,
            compensation: str = "none") -> PilRun:
    """One PIL run (module docstring). ``tamper`` changes the efforts [wrench, joint torques]
    before they reach the plant: a broken host wiring for the tests that the comparison
    catches it."""
    case = pil_case(model, scenario, mode, duration, compensation)
    if plant not in PLANTS:
        raise ValueError(f"unknown plant {plant!r} (known: {', '.join(PLANTS)})")
    if wrench_source not in WRENCH_SOURCES:
        raise ValueError(f"unknown wrench source {wrench_source!r}")
    image = Path(image) if image is not None else default_image()
    if not image.is_file():
        raise PilError(f"{image}: no vehicle image (run `uvms firmware build --board "
                       "qemu-mps2-an386`)")
    p = model.params
    lay = model.layout
    dt = 1.0 / p.controller.rate_hz
    n = round(duration * p.controller.rate_hz) + 1
    t_setup = time.perf_counter()
    if plant == "fmu":
        if fmu_path is None:
            raise ValueError("the FMU plant needs fmu_path")
        pl: CasadiPlant | FmuPlant = FmuPlant(model, fmu_path, case.disturbance)
    else:
        pl = CasadiPlant(loop, case.disturbance)
    thrusters = Allocator(build_thrusters(p))  # its pulse decoding: what the thrusters do
    codec = BusCodec()
    host = _Host(model, codec, pl.q)
    traj, profile = loop.ctrl["trajectory_step"], loop.ctrl["valve_profile"]
    mode_value = MODES[case.mode]

    out_q = np.empty((n, lay.n_all))
    out_qd = np.empty((n, lay.n_w))
    out_qdes = np.empty((n, lay.n_all))
    out_qvd = np.empty(n)
    out_tau = np.empty((n, lay.n_r))
    out_res = np.zeros(n)
    fw = FirmwareLog(np.empty((n, 6)), np.empty((n, 4)), np.empty((n, 4)), np.empty((n, 6)),
                     np.empty(n), np.empty(n, int), np.empty((n, 6), int), np.zeros((n, 2)),
                     np.zeros(n), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6)),
                     np.zeros((n, 6)))
    try:
        vehicle = VehicleQemu(image, codec)
    except fb.FirmwareError as exc:
        pl.close()
        raise PilError(str(exc)) from None
    with contextlib.ExitStack() as stack:
        stack.callback(pl.close)
        stack.enter_context(vehicle)
        # Handshake, the plant held at rest.
        q0, zeta0 = pl.q.copy(), host.velocities(pl.q, pl.qd)
        periods = 0

        def idle(command: tuple[int, int] | None) -> None:
            nonlocal periods
            host.exchange(vehicle, q0, zeta0, command)
            host.joint_period(q0, zeta0)
            periods += 1

        idle((SET_MODE, mode_value))
        if compensation != "none":
            if compensation == "measured":
                f = np.asarray(case.disturbance, float)
                host.measured = (float(f[0]), float(f[1]), float(f[5]))
            idle((SET_SOURCE, 0, COMPENSATIONS[compensation]))
        while True:
            idle(None)
            if host.hash_queries == 0:
                break
            if periods >= MAX_HANDSHAKE_PERIODS:
                raise PilError(f"the image still queries the modules' parameter hash after "
                               f"{periods} periods")
        idle((ARM, 0))
        if sorted(host.enables) != list(range(6)):
            raise PilError(f"ARM did not enable the six modules (enables {host.enables}); "
                           "the image refused to arm")
        for _ in range(IDLE_AFTER_ARM):
            idle(None)
        handshake = periods
        setup = time.perf_counter() - t_setup

        t0 = time.perf_counter()
        fault_time: float | None = None
        q_d = pl.q.copy()
        report_every = max(1, (n - 1) // 10)
        for k in range(n):
            t = k * dt
            q, qd = pl.q.copy(), pl.qd.copy()
            zeta = host.velocities(q, qd)
            host.exchange(vehicle, q, zeta, (START, 0) if k == 0 else None)
            joint_torque, fw.joint_state[k] = host.joint_period(q, zeta)
            fw.sensed_torque[k], fw.seal_torque[k] = host.sensed, host.seal
            fw.feedback_rate[k] = host.rate
            fw.feedback_torque[k] = host.reported
            wrench = (thrusters.wrench_of_pulses(host.esc, host.servo)
                      if wrench_source == "pulses"
                      else host.wrench_telemetry.copy())
            tau = np.concatenate([wrench, joint_torque])
            if tamper is not None:
                tau = tamper(tau)
            q_d_next, _ = traj(q_d, t, dt)
            out_q[k], out_qd[k], out_qdes[k], out_tau[k] = q, qd, q_d, tau
            out_qvd[k] = float(profile(t)[0])
            fw.torque_cmd[k], fw.esc_pulse_us[k], fw.servo_pulse_us[k] = \
                host.torque_cmd, host.esc, host.servo
            fw.wrench_telemetry[k], fw.valve_telemetry[k] = host.wrench_telemetry, \
                host.valve_telemetry
            fw.state[k] = host.state
            fw.f_d_hat[k] = host.f_d_hat
            fw.unexplained[k] = host.unexplained
            if host.mode not in (-1, mode_value):
                raise PilError(f"the image runs controller mode {host.mode}, the run asked for "
                               f"{mode_value} ({case.mode})")
            if host.state == FAULTED and fault_time is None:
                fault_time = t  # the run goes on: the safe stop is the firmware's answer
                if progress is not None:
                    progress(f"the vehicle reports FAULTED at t = {t:.3f} s")
            if k == n - 1:
                break
            out_res[k + 1] = pl.step(tau)
            q_d = np.asarray(q_d_next).ravel()
            if progress is not None and k > 0 and k % report_every == 0:
                wall = time.perf_counter() - t0
                progress(f"t = {t:6.2f} s of {duration:g} s, {k} periods, {wall:6.1f} s wall "
                         f"({1e3 * wall / k:.2f} ms per period)")
        wall = time.perf_counter() - t0
        if compensation != "none" and host.source != COMPENSATIONS[compensation]:
            raise PilError(f"the image reports compensation source {host.source}, the run "
                           f"asked for {COMPENSATIONS[compensation]} ({compensation})")
        rc = vehicle.close()
    if rc != 0:
        raise PilError(f"the vehicle image exited with status {rc}")
    extra: dict[str, np.ndarray] = {}
    if case.observer:
        # The firmware's estimate as its VehicleDisturbance telemetry reports it (50 Hz, held):
        # X, Y of f_d_hat, and max |r_unexplained| in the first column of r_unexplained.
        f_hat = np.zeros((n, 6))
        f_hat[:, :2] = fw.f_d_hat
        unex = np.zeros((n, lay.n_w))
        unex[:, 0] = fw.unexplained
        extra = {"f_d_hat": f_hat, "r_unexplained": unex,
                 "f_d": np.tile(np.asarray(case.disturbance, float), (n, 1))}
    result = ClosedLoopResult(case=case, t=np.arange(n) * dt, q_all=out_q, q_u_dot=out_qd,
                              q_all_d=out_qdes, q_v_d=out_qvd, tau_r=out_tau, residual=out_res,
                              **extra)
    return PilRun(result=result, firmware=fw, scenario=scenario, mode=mode, plant=plant,
                  wrench_source=wrench_source, handshake_periods=handshake,
                  frames_sha256=host.digest.hexdigest(), frames_exchanged=host.frames,
                  fault_time=fault_time, wall_seconds=wall, setup_seconds=setup,
                  compensation=compensation)


def stderr_progress(label: str) -> Callable[[str], None]:
    def show(msg: str) -> None:
        print(f"  {label}: {msg}", file=sys.stderr, flush=True)
    return show
