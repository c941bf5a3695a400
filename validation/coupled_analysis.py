"""The outer PD loop coupled with the six joint modules' torque loops (docs/joint.md, "Coupling
with the outer loop").

The Python reference loop (``validation.closed_loop``) and the linear analysis
(``validation.linear_analysis``) apply the controller's tau_r as ideal torques. Here every joint
torque goes through its joint module (``modeling.joint_module``: voltage-driven BLDC motor,
100:1 harmonic drive, torque sensor, seal) and the firmware's PI torque loop at the torque-loop
rate, with the module's output axis being the arm joint. Vehicle thrusters stay ideal (the
thruster allocation and its dynamics are the vehicle firmware's, not modelled here).

What is linearised, at each point of the valve task (``linear_analysis.task_points``):

* Arm: q_u_ddot = A_q dq_u + A_qd q_u_dot + M_hat^-1 F^T tau_r (CasADi Jacobians of the
  constrained dynamics on the manifold, ``ClosedLoopLinearisation``), valve friction "stick"
  (slope at rest) or "slide" (viscous part only).
* Joint j: states [i, q_m, w_m, q_f, w_f] of the sympy model; its output angle and rate are row
  j of F times dq_u and q_u_dot (the joint rows of F and Lambda coincide), its output torque
  K_s (q_f - q_o) + c_s (w_f - w_o) - T_seal is the joint's component of tau_r. The module's
  output-axis inertia rotates with the link, whose mass data include the module: not added
  again. The seal: Dahl sticking is its slope sigma0 (a spring to ground on the joint angle),
  sliding is saturated (slope 0); the viscous b acts in both. The plant's seal is the
  calibration times ``test_rig.true_seal_scale`` (as in the SIL plant), the firmware's estimate
  is the calibration.
* Firmware, every torque-loop period T: encoder rate by backward difference, first-order filter
  at ``velocity_filter_hz``; e = T_cmd + T_seal_hat - T_sensed; I += ki T e; duty = kp e + I +
  beta (N k_t D_fs / V_bus) v - k_dt r (the back-EMF feed-forward, beta = 0 is off, and the
  torque-rate term, r the filtered backward difference of T_sensed, k_dt = 0 is off); the duty
  acts from the next period. T_seal_hat = sigma0_hat (angle) [stick only] + b_hat v. Limits and
  slew are not in the linear model (``validation.coupled_simulation`` has them).
* Outer loop: u = -(K_P dq_u + K_D q_u_dot) sampled every outer period (no computation
  delay, true state, as in the reference loop), tau_r = (F^T)^#_W u held for the torque-loop
  periods of one outer period.

The closed loop is linear and periodic; sampled at the outer rate it is exactly the LTI system
X+ = A_f^N X + sum_i A_f^i B_f tau_r (N torque-loop periods per outer period, "lifting"), so
its eigenvalues decide stability exactly and its frequency response on the unit circle gives
the margins of the loop broken at u.

Margins are taken per mode of M_hat: u = V u_m with M_hat = V diag(m) V^T, the loop of mode i
broken with the other modes' loops closed (loop at a time). With ideal torques and uniform gains
the modes decouple almost exactly (hydrodynamic and valve damping couple them slightly). Per
mode: the phase margin (smallest angular distance of the Nyquist curve from -1 at a gain
crossover), the gain margin (smallest |gain change| in dB at a phase crossover) and the
balanced disk margin alpha = 1 / max |S - 1/2| (a simultaneous gain and phase variation:
gain within [(2 - alpha) / (2 + alpha), (2 + alpha) / (2 - alpha)], phase within
2 atan(alpha / 2)); all three presume a stable nominal closed loop, which the eigenvalues check.
The multivariable disk margin 1 / max sigma_max(S - I/2) (all modes perturbed at once by one
unstructured block) is a conservative bound.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from modeling import joint_module as jmod
from modeling.model import UVMSModel
from modeling.params import JointModule, UVMSParams

from .joint_design import HOT_RESISTANCE, SOFT_GEAR
from .linear_analysis import ClosedLoopLinearisation, friction_vector, task_points
from .scenarios import actuator_names

VALVE_CASES = ("stick", "slide")
SEAL_CASES = jmod.SEAL_CASES  # ("stick", "slide")
MODES = ("cooperative", "non-cooperative")
N_FREQ = 2500
F_LO_HZ = 0.01
MIN_PHASE_MARGIN_DEG = 45.0
MIN_GAIN_MARGIN_DB = 6.0


# --------------------------------------------------------------------------- the ingredients


@dataclass(frozen=True)
class JointFirmware:
    """What the joint firmware does every torque-loop period (the design knobs)."""

    pi_kp: float  # duty counts per N m
    pi_ki: float  # duty counts per N m s
    seal_feedforward: bool = True  # Dahl (sticking slope) + viscous estimate added to T_ref
    back_emf_feedforward: float = 0.0  # beta: fraction of N k_t w_o added to the duty
    velocity_filter_hz: float = 20.0  # first-order filter of the encoder rate
    torque_derivative: float = 0.0  # duty counts per N m/s of the sensed torque's rate (D term)
    torque_derivative_filter_hz: float = 1000.0  # first-order filter of that rate

    @staticmethod
    def from_params(params: UVMSParams, **changes: object) -> JointFirmware:
        """The firmware as the parameter file configures it (every module has the same loop
        gains; the loader does not require that, so it is checked here). The back-EMF
        feed-forward is the images' default, beta = 0 (JOINT_BACK_EMF_FEEDFORWARD_DEFAULT in
        firmware/joint/include/joint/joint_core.h; a test checks that the two agree)."""
        jm = params.joint_module
        gains = {(c.pi_kp, c.pi_ki, c.torque_rate_gain) for c in jm.joints}
        if len(gains) != 1:
            raise ValueError(f"joint modules have different loop gains {sorted(gains)}: "
                             "the coupled analysis assumes one design")
        kp, ki, kdt = gains.pop()
        fw = JointFirmware(kp, ki, velocity_filter_hz=jm.torque_loop.velocity_filter_hz,
                           torque_derivative=kdt,
                           torque_derivative_filter_hz=jm.torque_loop.torque_rate_filter_hz)
        return dataclasses.replace(fw, **changes)  # type: ignore[arg-type]


@dataclass(frozen=True)
class HardwareVariant:
    name: str
    joint_module: JointModule


def hardware_variants(jm: JointModule, nominal_only: bool = False) -> list[HardwareVariant]:
    """The nominal module and the hardware variants of validation/joint_design.py: gear
    SOFT_GEAR x K1, K1, K3, winding cold and HOT_RESISTANCE x (K1 cold is the nominal)."""
    out = [HardwareVariant("nominal", jm)]
    if nominal_only:
        return out
    k1, k3 = jm.gear.stiffness, jm.gear.stiffness_high
    for label, k in ((f"{SOFT_GEAR:g} x K1", SOFT_GEAR * k1), ("K1", k1), ("K3", k3)):
        for rl, r in (("cold", 1.0), ("hot", HOT_RESISTANCE)):
            if label == "K1" and rl == "cold":
                continue
            gear = dataclasses.replace(jm.gear, stiffness=k)
            motor = dataclasses.replace(jm.motor,
                                        terminal_resistance=jm.motor.terminal_resistance * r)
            out.append(HardwareVariant(f"gear {label}, winding {rl}",
                                       dataclasses.replace(jm, gear=gear, motor=motor)))
    return out


@dataclass(frozen=True)
class SealModel:
    """Linearised seal of each joint: the plant's (spring, damper) and the firmware's estimate
    (spring, damper) of the feed-forward."""

    case: str  # "stick" or "slide"
    true: tuple[tuple[float, float], ...]
    estimate: tuple[tuple[float, float], ...]


def seal_model(params: UVMSParams, joints: Sequence[str], case: str) -> SealModel:
    if case not in SEAL_CASES:
        raise ValueError(f"unknown seal case {case!r} (known: {', '.join(SEAL_CASES)})")
    stick = case == "stick"
    true, est = [], []
    for name in joints:
        s0, _, b = jmod.true_seal(params, name)
        cal = params.joint_module.calibration(name)
        true.append((s0 if stick else 0.0, b))
        est.append((cal.dahl_sigma0 if stick else 0.0, cal.viscous_b))
    return SealModel(case, tuple(true), tuple(est))


@dataclass(frozen=True)
class ArmPoint:
    """The linearised constrained arm at one operating point.

    q_u_ddot = A_q dq_u + A_qd q_u_dot + B_tau tau_r; joint angles (rates) = joint_rows dq_u
    (q_u_dot); the controller's distribution tau_r = distribution u. ``joint_columns`` are
    the tau_r entries that joint modules produce (the others are ideal actuators).
    """

    A_q: np.ndarray  # (n, n)
    A_qd: np.ndarray  # (n, n)
    B_tau: np.ndarray  # (n, n_r)
    joint_rows: np.ndarray  # (n_j, n)
    joint_columns: tuple[int, ...]  # index in tau_r of each joint module
    joint_names: tuple[str, ...]
    distribution: np.ndarray  # (n_r, n)
    m_hat: np.ndarray  # (n, n)
    q_v_deg: float = math.nan
    valve: str = ""
    mode: str = ""

    @property
    def n(self) -> int:
        return self.A_q.shape[0]


def arm_points(model: UVMSModel, points: int = 7, valve_cases: Iterable[str] = VALVE_CASES,
               modes: Iterable[str] = ("cooperative",),
               lin: ClosedLoopLinearisation | None = None,
               weights: np.ndarray | None = None) -> list[ArmPoint]:
    """ArmPoints along the nominal valve task for each valve friction case and controller
    mode (the controller's Jacobian is checked against -distribution [K_P K_D])."""
    lin = lin or ClosedLoopLinearisation(model)
    p, lay = model.params, model.layout
    w = p.weights if weights is None else np.asarray(weights, float)
    names = actuator_names(model)
    jcols = tuple(range(6, lay.n_r))
    kp, kd = p.controller.kp, p.controller.kd
    out = []
    for q in task_points(model, points):
        F = np.array(model.eval("F", q))
        M = np.array(model.eval("M_hat", q))
        for valve in valve_cases:
            for mode in modes:
                plant, ctrl, _ = lin.systems(q, kp, kd, friction_vector(model, valve), w, mode)
                n = lay.n_w
                A = np.asarray(plant.A)
                B_tau = np.asarray(plant.B)[n:, :lay.n_r]
                mask = np.ones(lay.n_r)
                if mode == "non-cooperative":  # the controller's mask: no vehicle thrust
                    mask[:6] = 0.0
                P = np.array(lin.ctrl["weighted_pseudoinverse"](q, w, mask))
                K = np.asarray(ctrl.D)
                expect = -P @ np.hstack([np.diag(kp), np.diag(kd)])
                if not np.allclose(K, expect, rtol=0, atol=1e-9 * max(1.0, np.abs(K).max())):
                    raise RuntimeError("controller Jacobian differs from -(F^T)^#_W [K_P K_D]")
                out.append(ArmPoint(A[n:, :n], A[n:, n:], B_tau, F[6:lay.n_r], jcols,
                                    tuple(names[c] for c in jcols), P, M,
                                    float(np.rad2deg(q[lay.i_v])), valve, mode))
    return out


# --------------------------------------------------------------------------- the sampled system


@dataclass(frozen=True)
class FastSystem:
    """The coupled system at the torque-loop rate: X+ = A X + B tau_r_cmd (tau_r_cmd held).

    State: [dq_u, q_u_dot, per joint (i, q_m, w_m, q_f, w_f), per joint (duty register,
    integrator, filtered rate, previous angle, previous sensed torque, filtered torque rate)];
    without joint modules only [dq_u, q_u_dot].
    ``C_torque`` gives every joint's output torque (rows) from the state (plus
    ``D_torque`` tau_r_cmd for ideal joints)."""

    A: np.ndarray
    B: np.ndarray
    T: float
    n_arm: int  # 2 n: the arm state comes first
    C_torque: np.ndarray
    D_torque: np.ndarray


def ideal_fast_system(arm: ArmPoint, T: float) -> FastSystem:
    """The arm with ideal actuators (every tau_r entry applied as commanded)."""
    n = arm.n
    A = np.block([[np.zeros((n, n)), np.eye(n)], [arm.A_q, arm.A_qd]])
    B = np.vstack([np.zeros((n, arm.B_tau.shape[1])), arm.B_tau])
    Ad, Bd = jmod.zoh(A, B, T)
    nj = len(arm.joint_columns)
    D = np.zeros((nj, arm.B_tau.shape[1]))
    for j, c in enumerate(arm.joint_columns):
        D[j, c] = 1.0
    return FastSystem(Ad, Bd, T, 2 * n, np.zeros((nj, 2 * n)), D)


def fast_system(arm: ArmPoint, jm: JointModule, seals: SealModel, fw: JointFirmware
                ) -> FastSystem:
    """Arm + joint modules + firmware at the torque-loop period (exact ZOH of the continuous
    part, the firmware's recursions exactly)."""
    n, nj = arm.n, len(arm.joint_columns)
    T = jm.torque_loop.period
    c = jmod.continuous_plant(jm, "load", 0.0, (0.0, 0.0))
    iq_o, iw_o = c.states.index("q_o"), c.states.index("w_o")
    inner = [k for k in range(len(c.states)) if k not in (iq_o, iw_o)]  # i q_m w_m q_f w_f
    ni = len(inner)
    Cs = c.C[c.outputs.index("sensed_torque")]
    Co = c.C[c.outputs.index("output_torque")]
    Do_seal = c.D[c.outputs.index("output_torque"), c.inputs.index("seal_torque")]
    b_duty = c.B[:, c.inputs.index("duty")]
    n_r = arm.B_tau.shape[1]
    others = [k for k in range(n_r) if k not in arm.joint_columns]
    nc = 2 * n + ni * nj
    A = np.zeros((nc, nc))
    B = np.zeros((nc, len(others) + nj))  # inputs: ideal actuators, then duties
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n] = arm.A_q
    A[n:2 * n, n:2 * n] = arm.A_qd
    B[n:2 * n, :len(others)] = arm.B_tau[:, others]
    C_torque = np.zeros((nj, nc))
    for j in range(nj):
        o = 2 * n + ni * j
        S = arm.joint_rows[j]
        blk = slice(o, o + ni)
        A[blk, blk] = c.A[np.ix_(inner, inner)]
        A[blk, :n] += np.outer(c.A[inner, iq_o], S)
        A[blk, n:2 * n] += np.outer(c.A[inner, iw_o], S)
        B[blk, len(others) + j] = b_duty[inner]
        k_seal, b_seal = seals.true[j]
        # Output torque on the link: Co x + Do_seal T_seal, T_seal = k q_o + b w_o.
        row = np.zeros(nc)
        row[blk] = Co[inner]
        row[:n] = (Co[iq_o] + Do_seal * k_seal) * S
        row[n:2 * n] = (Co[iw_o] + Do_seal * b_seal) * S
        C_torque[j] = row
        A[n:2 * n] += np.outer(arm.B_tau[:, arm.joint_columns[j]], row)
    Ad, Bd = jmod.zoh(A, B, T)
    nfw = 6
    N = nc + nfw * nj
    Af = np.zeros((N, N))
    Bf = np.zeros((N, n_r))
    Af[:nc, :nc] = Ad
    for k, col in enumerate(others):
        Bf[:nc, col] = Bd[:, k]
    a = math.exp(-2.0 * math.pi * fw.velocity_filter_hz * T)
    ad = math.exp(-2.0 * math.pi * fw.torque_derivative_filter_hz * T)
    duty_per_rate = (jm.gear.ratio * jm.motor.torque_constant * jm.driver.duty_full_scale
                     / jm.driver.bus_voltage)
    g = fw.pi_kp + fw.pi_ki * T
    for j in range(nj):
        o = 2 * n + ni * j
        S = arm.joint_rows[j]
        reg, integ, vel, prev, t_prev, t_rate = (nc + nfw * j + k for k in range(nfw))
        cmd = arm.joint_columns[j]
        Af[:nc, reg] = Bd[:, len(others) + j]  # the register drives the plant
        angle = np.zeros(N)
        angle[:n] = S
        rate = angle.copy() / T
        rate[prev] -= 1.0 / T
        v_new = (1.0 - a) * rate
        v_new[vel] += a
        sensed = np.zeros(N)
        sensed[o:o + ni] = Cs[inner]
        sensed[:n] += Cs[iq_o] * S
        sensed[n:2 * n] += Cs[iw_o] * S
        err = -sensed
        if fw.seal_feedforward:
            k_hat, b_hat = seals.estimate[j]
            err = err + k_hat * angle + b_hat * v_new
        Af[prev] = angle
        Af[vel] = v_new
        Af[integ] = fw.pi_ki * T * err
        Af[integ, integ] += 1.0
        Bf[integ, cmd] = fw.pi_ki * T
        # Rate of the sensed torque: backward difference, first-order filter.
        t_new = (1.0 - ad) * sensed / T
        t_new[t_prev] -= (1.0 - ad) / T
        t_new[t_rate] += ad
        Af[t_prev] = sensed
        Af[t_rate] = t_new
        Af[reg] = (g * err + fw.back_emf_feedforward * duty_per_rate * v_new
                   - fw.torque_derivative * t_new)
        Af[reg, integ] += 1.0
        Bf[reg, cmd] = g
    C_t = np.zeros((nj, N))
    C_t[:, :nc] = C_torque
    return FastSystem(Af, Bf, T, 2 * n, C_t, np.zeros((nj, n_r)))


def lift(fs: FastSystem, steps: int, delay: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(A_f^N, sum_{i<N} A_f^i B_f): the system sampled every ``steps`` periods with the
    command held over them. With ``delay`` > 0 the new command takes effect ``delay``
    torque-loop periods after the sample (transport and computation), the previous one acting
    until then: the state is extended by the previous command, [X; tau_prev]."""
    if not 0 <= delay < steps:
        raise ValueError(f"delay must be in [0, {steps}), got {delay}")

    def held(k: int) -> tuple[np.ndarray, np.ndarray]:
        A = np.eye(fs.A.shape[0])
        B = np.zeros_like(fs.B)
        for _ in range(k):
            B = fs.A @ B + fs.B
            A = fs.A @ A
        return A, B

    if delay == 0:
        return held(steps)
    A_late, B_late = held(steps - delay)  # the new command, from period `delay` on
    A_early, B_early = held(delay)  # the previous command, first `delay` periods
    n, m = fs.B.shape
    As = np.zeros((n + m, n + m))
    As[:n, :n] = A_late @ A_early
    As[:n, n:] = A_late @ B_early
    Bs = np.zeros((n + m, m))
    Bs[:n] = B_late
    Bs[n:] = np.eye(m)
    return As, Bs


# --------------------------------------------------------------------------- margins


@dataclass(frozen=True)
class LoopMargins:
    phase_margin_deg: float  # smallest angular distance from -1 at a gain crossover (inf: none)
    crossover_hz: float
    gain_margin_db: float  # smallest |20 log10 |L|| at a phase crossover (inf: none)
    phase_crossover_hz: float
    disk_margin: float  # balanced (skew 0) alpha

    @property
    def disk_phase_margin_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.disk_margin / 2.0))

    @property
    def disk_gain_margin_db(self) -> float:
        a = self.disk_margin
        return math.inf if a >= 2.0 else 20.0 * math.log10((2.0 + a) / (2.0 - a))


def siso_margins(L: np.ndarray, w: np.ndarray) -> LoopMargins:
    """Margins of a sampled SISO loop response (linear interpolation between samples)."""
    f = w / (2.0 * np.pi)
    mag = np.abs(L)
    pm, fc = math.inf, math.nan
    lm = np.log(mag)
    for k in np.nonzero((mag[:-1] >= 1.0) != (mag[1:] >= 1.0))[0]:
        t = lm[k] / (lm[k] - lm[k + 1])
        v = L[k] + t * (L[k + 1] - L[k])
        d = 180.0 - abs(math.degrees(math.atan2(v.imag, v.real)))
        if d < pm:
            pm, fc = d, float(f[k] + t * (f[k + 1] - f[k]))
    gm, fg = math.inf, math.nan
    im = L.imag
    for k in np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]:
        t = im[k] / (im[k] - im[k + 1])
        re = L.real[k] + t * (L.real[k + 1] - L.real[k])
        if re < 0:
            g = abs(20.0 * math.log10(-re))
            if g < gm:
                gm, fg = g, float(f[k] + t * (f[k + 1] - f[k]))
    last = L[-1]
    if last.real < 0 and abs(last.imag) <= 1e-9 * abs(last):  # a crossing at z = -1
        g = abs(20.0 * math.log10(-last.real))
        if g < gm:
            gm, fg = g, float(f[-1])
    S = 1.0 / (1.0 + L)
    alpha = 1.0 / float(np.max(np.abs(S - 0.5)))
    return LoopMargins(pm, fc, gm, fg, alpha)


def frequencies(T: float, n: int = N_FREQ, f_lo: float = F_LO_HZ) -> np.ndarray:
    """Log-spaced angular frequencies from f_lo to the Nyquist frequency of T (included: a
    sampled loop often has its phase crossover there, z = -1)."""
    return 2.0 * np.pi * np.logspace(math.log10(f_lo), math.log10(0.5 / T), n)


EIG_CHECK_POINTS = 9  # frequencies where the eigen-decomposition is checked by a direct solve
EIG_CHECK_TOLERANCE = 1e-6  # relative; beyond it loop_response falls back to the Schur form


def loop_response(As: np.ndarray, Bs: np.ndarray, n_arm: int, gain: np.ndarray,
                  distribution: np.ndarray, T: float, w: np.ndarray,
                  method: str = "auto") -> np.ndarray:
    """L(z) = gain C_x (zI - As)^-1 Bs distribution at z = exp(j w T), (len(w), m, m): the
    loop broken at u (negative feedback u = -gain x).

    "eig": by eigen-decomposition (fast). "schur": through the complex Schur form with
    back-substitution vectorised over the frequencies (backward stable: a sampled double
    integrator is defective and its eigenvectors are no basis). "auto": eig, checked against a
    direct solve at EIG_CHECK_POINTS frequencies, Schur if it is off by more than
    EIG_CHECK_TOLERANCE (the firmware's dead-beat states make the coupled matrices
    numerically defective at z = 0, which is harmless on the unit circle)."""
    z = np.exp(1j * w * T)
    right = Bs @ distribution
    if method not in ("auto", "eig", "schur"):
        raise ValueError(f"unknown method {method!r}")
    if method != "schur":
        lam, V = np.linalg.eig(As)
        left = gain @ V[:n_arm, :]
        r = np.linalg.solve(V, right)
        L = (left[None, :, :] * (1.0 / (z[:, None] - lam[None, :]))[:, None, :]) @ r
        if method == "eig":
            return L
        idx = np.unique(np.linspace(0, len(w) - 1, EIG_CHECK_POINTS).round().astype(int))
        eye = np.eye(As.shape[0])
        x = np.linalg.solve(z[idx, None, None] * eye[None] - As[None], right[None])
        direct = gain @ x[:, :n_arm, :]
        if np.max(np.abs(direct - L[idx])) <= EIG_CHECK_TOLERANCE * np.max(np.abs(direct)):
            return L
    from scipy.linalg import schur

    Tri, Z = schur(As.astype(complex), output="complex")
    left = gain @ Z[:n_arm, :]
    right = Z.conj().T @ right
    n = Tri.shape[0]
    acc = np.broadcast_to(right[:, None, :], (n, len(w), right.shape[1])).copy()
    X = np.empty_like(acc)
    for i in range(n - 1, -1, -1):
        X[i] = acc[i] / (z - Tri[i, i])[:, None]
        if i:
            acc[:i] += Tri[:i, i][:, None, None] * X[i][None]
    return np.einsum("in,nwj->wij", left, X)


def loop_at_a_time(L: np.ndarray) -> np.ndarray:
    """(m, len(w)): channel i broken, the others closed: L_ii - L_io (I + L_oo)^-1 L_oi."""
    m = L.shape[1]
    out = np.empty((m, L.shape[0]), complex)
    for i in range(m):
        o = [k for k in range(m) if k != i]
        if not o:
            out[i] = L[:, i, i]
            continue
        X = np.linalg.solve(np.eye(len(o))[None] + L[:, o][:, :, o], L[:, o, i][:, :, None])
        out[i] = L[:, i, i] - (L[:, i, o][:, None, :] @ X)[:, 0, 0]
    return out


def mimo_disk_margin(L: np.ndarray) -> float:
    """1 / max_w sigma_max((I + L)^-1 - I/2): unstructured (conservative) balanced disk
    margin of all channels at once."""
    m = L.shape[1]
    S = np.linalg.inv(np.eye(m)[None] + L)
    return 1.0 / float(np.max(np.linalg.norm(S - 0.5 * np.eye(m)[None], 2, axis=(1, 2))))


@dataclass
class PointResult:
    """One operating point with one joint hardware/firmware/seal case."""

    q_v_deg: float
    valve: str
    seal: str
    variant: str
    mode: str
    m_hat_eigenvalues: np.ndarray
    spectral_radius: float
    least_damping_ratio: float  # over closed-loop poles above MIN_POLE_HZ
    least_damped_hz: float
    modes: list[LoopMargins]  # per M_hat mode, lightest first
    ideal_modes: list[LoopMargins]  # the same with ideal torques
    disk_margin: float  # multivariable (unstructured)

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    @property
    def name(self) -> str:
        return (f"valve {self.q_v_deg:5.1f} deg, valve {self.valve}, seal {self.seal}, "
                f"{self.variant}, {self.mode}")


MIN_POLE_HZ = 0.05  # damping ratios are reported for poles above this (the creep pole is real)


def _pole_damping(poles_z: np.ndarray, T: float) -> tuple[float, float]:
    z = poles_z[np.abs(poles_z) > 1e-12].astype(complex)  # z = 0: dead-beat states
    s = np.log(z) / T
    keep = np.abs(s) > 2.0 * np.pi * MIN_POLE_HZ
    if not np.any(keep):
        return math.inf, math.nan
    s = s[keep]
    zeta = -s.real / np.abs(s)
    k = int(np.argmin(zeta))
    return float(zeta[k]), float(abs(s[k].imag) / (2.0 * np.pi))


def _modal_margins(L: np.ndarray, V: np.ndarray, w: np.ndarray) -> list[LoopMargins]:
    Lm = np.einsum("ai,wab,bj->wij", V, L, V)
    return [siso_margins(li, w) for li in loop_at_a_time(Lm)]


@dataclass(frozen=True)
class LiftedCase:
    """A sampled open loop (gains applied later) with its labels."""

    arm: ArmPoint
    seal: str
    variant: str
    As: np.ndarray
    Bs: np.ndarray
    n_arm: int
    ideal_As: np.ndarray
    ideal_Bs: np.ndarray


def lifted_cases(params: UVMSParams, arms: Sequence[ArmPoint], fw: JointFirmware,
                 variants: Sequence[HardwareVariant] | None = None,
                 seal_cases: Iterable[str] = SEAL_CASES, delay: int = 0) -> list[LiftedCase]:
    """Every (arm point, hardware variant, seal case) sampled at the outer rate; ``delay``
    torque-loop periods from the outer sample to the command's effect (``lift``)."""
    jm = params.joint_module
    variants = hardware_variants(jm) if variants is None else variants
    T_out = 1.0 / params.controller.rate_hz
    steps = round(jm.torque_loop.rate_hz / params.controller.rate_hz)
    if abs(steps * jm.torque_loop.period - T_out) > 1e-12:
        raise ValueError("the torque-loop rate must be an integer multiple of the outer rate")
    seal_cases = tuple(seal_cases)
    out = []
    for arm in arms:
        ideal = ideal_fast_system(arm, jm.torque_loop.period)
        iA, iB = lift(ideal, steps, delay)
        for sc in seal_cases:
            seals = seal_model(params, arm.joint_names, sc)
            for v in variants:
                fs = fast_system(arm, v.joint_module, seals, fw)
                As, Bs = lift(fs, steps, delay)
                out.append(LiftedCase(arm, sc, v.name, As, Bs, fs.n_arm, iA, iB))
    return out


def evaluate_case(case: LiftedCase, kp: np.ndarray, kd: np.ndarray, T: float,
                  w: np.ndarray) -> PointResult:
    arm = case.arm
    gain = np.hstack([np.diag(kp), np.diag(kd)])
    m_eig, V = np.linalg.eigh(arm.m_hat)
    Cx = np.zeros((case.n_arm, case.As.shape[0]))
    Cx[:, :case.n_arm] = np.eye(case.n_arm)
    poles = np.linalg.eigvals(case.As - case.Bs @ arm.distribution @ gain @ Cx)
    zeta, fz = _pole_damping(poles, T)
    L = loop_response(case.As, case.Bs, case.n_arm, gain, arm.distribution, T, w)
    Li = loop_response(case.ideal_As, case.ideal_Bs, case.n_arm, gain, arm.distribution, T, w)
    return PointResult(arm.q_v_deg, arm.valve, case.seal, case.variant, arm.mode, m_eig,
                       float(np.max(np.abs(poles))), zeta, fz, _modal_margins(L, V, w),
                       _modal_margins(Li, V, w), mimo_disk_margin(L))


# --------------------------------------------------------------------------- the analysis


@dataclass
class CoupledAnalysis:
    kp: np.ndarray
    kd: np.ndarray
    firmware: JointFirmware
    results: list[PointResult] = field(default_factory=list)

    @property
    def stable(self) -> bool:
        return all(r.stable for r in self.results)

    @property
    def worst_spectral_radius(self) -> float:
        return max(r.spectral_radius for r in self.results)

    @property
    def unstable_count(self) -> int:
        return sum(not r.stable for r in self.results)

    def worst(self, attr: str, mode_index: int | None = None, ideal: bool = False
              ) -> tuple[float, PointResult, int]:
        """Smallest margin ``attr`` of LoopMargins over every case (and mode, or one mode)
        whose closed loop is stable (margins presume it; the ideal-torque loop is stable in
        every case); nan if none is."""
        best: tuple[float, PointResult, int] | None = None
        for r in self.results:
            if not (r.stable or ideal):
                continue
            ms = r.ideal_modes if ideal else r.modes
            for i, m in enumerate(ms):
                if mode_index is not None and i != mode_index:
                    continue
                v = getattr(m, attr)
                if best is None or v < best[0]:
                    best = (v, r, i)
        if best is None:
            return math.nan, self.results[0], 0
        return best

    @property
    def least_damping(self) -> tuple[float, PointResult]:
        r = min(self.results, key=lambda r: r.least_damping_ratio)
        return r.least_damping_ratio, r

    def requirement_failures(self, pm_deg: float = MIN_PHASE_MARGIN_DEG,
                             gm_db: float = MIN_GAIN_MARGIN_DB) -> list[str]:
        """The design rule: every case stable; in every mode a phase margin of at least
        pm_deg, or of at least what the ideal-torque loop itself has in that mode if that is
        less (the joints must not take margin the outer gains do not have), and a gain margin
        of at least gm_db."""
        out = []
        for r in self.results:
            if not r.stable:
                out.append(f"{r.name}: unstable (spectral radius {r.spectral_radius:.6f})")
                continue
            for i, (m, mi) in enumerate(zip(r.modes, r.ideal_modes, strict=True)):
                need = min(pm_deg, mi.phase_margin_deg)
                if m.phase_margin_deg < need:
                    out.append(f"{r.name}: mode {i} phase margin {m.phase_margin_deg:.1f} < "
                               f"{need:.1f} deg")
                if m.gain_margin_db < gm_db:
                    out.append(f"{r.name}: mode {i} gain margin {m.gain_margin_db:.1f} < "
                               f"{gm_db:g} dB")
        return out


def analyse(params: UVMSParams, cases: Sequence[LiftedCase], kp: Sequence[float] | float,
            kd: Sequence[float] | float, fw: JointFirmware, n_freq: int = N_FREQ
            ) -> CoupledAnalysis:
    n = cases[0].arm.n
    kp_ = np.broadcast_to(np.asarray(kp, float), (n,)).copy()
    kd_ = np.broadcast_to(np.asarray(kd, float), (n,)).copy()
    T = 1.0 / params.controller.rate_hz
    w = frequencies(T, n_freq)
    return CoupledAnalysis(kp_, kd_, fw, [evaluate_case(c, kp_, kd_, T, w) for c in cases])


# --------------------------------------------------------------------------- locked output


@dataclass(frozen=True)
class LockedLoop:
    """The torque loop with the output locked (the design condition of joint_design.py) for
    a firmware with the torque-rate term: margins of the loop broken at the sensed torque and
    the -3 dB bandwidth of T_ref -> T_sensed."""

    variant: str
    margins: LoopMargins
    bandwidth_hz: float
    peak_db: float


def torque_rate_response(fw: JointFirmware, T: float, w: np.ndarray) -> np.ndarray:
    """Backward difference of the sensed torque, first-order filtered (per N m)."""
    z = np.exp(1j * w * T)
    ad = math.exp(-2.0 * math.pi * fw.torque_derivative_filter_hz * T)
    return (1.0 - ad) * (1.0 - 1.0 / z) / T / (1.0 - ad / z)


def locked_loops(jm: JointModule, fw: JointFirmware,
                 variants: Sequence[HardwareVariant] | None = None) -> list[LockedLoop]:
    from .joint_design import bandwidth_hz, discrete_response, duty_to_sensed, pi_response

    variants = hardware_variants(jm) if variants is None else variants
    out = []
    for v in variants:
        plant = jmod.discrete_plant(v.joint_module, "locked")
        w = frequencies(plant.T, 3000)
        P = discrete_response(*duty_to_sensed(plant), plant.T, w)
        C = pi_response(fw.pi_kp, fw.pi_ki, plant.T, w)
        L = (C + fw.torque_derivative * torque_rate_response(fw, plant.T, w)) * P
        # Reference -> sensed torque: C P / (1 + L); bandwidth_hz takes L' with L'/(1+L')
        # equal to it.
        Tr = C * P / (1.0 + L)
        bw, peak = bandwidth_hz(Tr / (1.0 - Tr), w)
        out.append(LockedLoop(v.name, siso_margins(L, w), bw, peak))
    return out


# --------------------------------------------------------------------------- output impedance


def output_impedance(params: UVMSParams, fw: JointFirmware, f_hz: np.ndarray,
                     joint: str = "W1", seal: str = "slide", jm: JointModule | None = None
                     ) -> np.ndarray:
    """Z(f) = -T_out / w_o of one module with T_cmd = 0 (N m s/rad): the torque the module
    puts on a link that moves at w_o. Computed on a 1-DOF link driven by an ideal actuator;
    the ratio of the two responses does not depend on the link (at the torque-loop rate)."""
    jm = params.joint_module if jm is None else jm
    m = 1.0
    arm = ArmPoint(np.zeros((1, 1)), np.zeros((1, 1)), np.array([[1.0 / m, 1.0 / m]]),
                   np.array([[1.0]]), (1,), (joint,), np.array([[0.0], [1.0]]),
                   np.array([[m]]))
    fs = fast_system(arm, jm, seal_model(params, [joint], seal), fw)
    z = np.exp(2j * np.pi * np.asarray(f_hz, float) * fs.T)
    eye = np.eye(fs.A.shape[0])
    x = np.linalg.solve(z[:, None, None] * eye[None] - fs.A[None], fs.B[None, :, :1])[..., 0]
    return -(x @ fs.C_torque[0]) / x[:, 1]


# --------------------------------------------------------------------------- designs and printout


@dataclass(frozen=True)
class Design:
    """Outer gains (uniform over W1..W3) and the firmware's changes from the parameter file."""

    name: str
    kp: float
    kd: float
    firmware: tuple[tuple[str, object], ...] = ()

    def joint_firmware(self, params: UVMSParams) -> JointFirmware:
        return JointFirmware.from_params(params, **dict(self.firmware))


def coupled_margins(params: UVMSParams, kp: Sequence[float] | float | None = None,
                    kd: Sequence[float] | float | None = None,
                    firmware: JointFirmware | None = None, model: UVMSModel | None = None,
                    points: int = 7, variants: Sequence[HardwareVariant] | None = None,
                    modes: Iterable[str] = MODES, seal_cases: Iterable[str] = SEAL_CASES,
                    valve_cases: Iterable[str] = VALVE_CASES,
                    arms: Sequence[ArmPoint] | None = None, delay: int = 0,
                    n_freq: int = N_FREQ) -> CoupledAnalysis:
    """The coupled loop's margins for given outer gains (default: the parameter file's) and
    joint firmware (default: as the parameter file configures it) along the valve task, for
    every hardware variant (default: all), seal, valve-friction case and controller mode."""
    from modeling.model import build_model

    if arms is None:
        model = model if model is not None else build_model(params, check=False)
        arms = arm_points(model, points, valve_cases, modes)
    fw = JointFirmware.from_params(params) if firmware is None else firmware
    kp = params.controller.kp if kp is None else kp
    kd = params.controller.kd if kd is None else kd
    cases = lifted_cases(params, arms, fw, variants, seal_cases, delay)
    return analyse(params, cases, kp, kd, fw, n_freq)


def summary_line(a: CoupledAnalysis) -> str:
    """One line: stability, the worst margins per mode (the ideal-torque loop's in brackets),
    the worst gain margin and the least damping ratio."""
    bad = a.unstable_count
    head = (f"{'stable' if not bad else f'UNSTABLE in {bad}/{len(a.results)} cases'} "
            f"(max |z| {a.worst_spectral_radius:.5f})" + ("; the stable ones:" if bad else ","))
    parts: list[str] = []
    for i in range(len(a.results[0].modes)):
        v, _, _ = a.worst("phase_margin_deg", i)
        vi, _, _ = a.worst("phase_margin_deg", i, ideal=True)
        parts.append(f"PM{i} {v:.1f} [{vi:.1f}]")
    g, _, _ = a.worst("gain_margin_db")
    z, rz = a.least_damping
    parts.append(f"GM {g:.1f} dB")
    parts.append(f"disk margin {min(r.disk_margin for r in a.results if r.stable):.2f}"
                 if a.unstable_count < len(a.results) else "disk margin -")
    parts.append(f"zeta {z:.3f} at {rz.least_damped_hz:.1f} Hz")
    return head + " " + ", ".join(parts)


def format_analysis(a: CoupledAnalysis, label: str) -> str:
    fw = a.firmware
    lines = [f"{label}: K_P {' '.join(f'{x:g}' for x in a.kp)}, K_D "
             f"{' '.join(f'{x:g}' for x in a.kd)}; firmware PI {fw.pi_kp:g}/{fw.pi_ki:g}, "
             f"torque-rate {fw.torque_derivative:g} ({fw.torque_derivative_filter_hz:g} Hz), "
             f"back-EMF ff {fw.back_emf_feedforward:g}, seal ff "
             f"{'on' if fw.seal_feedforward else 'off'}, rate filter "
             f"{fw.velocity_filter_hz:g} Hz; {len(a.results)} cases",
             f"  {summary_line(a)}"]
    if a.unstable_count:
        lines.append(f"  {a.unstable_count} of {len(a.results)} cases unstable; the margins "
                     "below are those of the stable ones")
    worst_r = max(a.results, key=lambda r: r.spectral_radius)
    lines.append(f"  largest |pole|     {worst_r.spectral_radius:.6f} ({worst_r.name})")
    z, rz = a.least_damping
    lines.append(f"  least damped pole  zeta {z:.3f} at {rz.least_damped_hz:.1f} Hz ({rz.name})")
    for i in range(len(a.results[0].modes)):
        v, r, _ = a.worst("phase_margin_deg", i)
        vi, _, _ = a.worst("phase_margin_deg", i, ideal=True)
        m = r.modes[i]
        lines.append(f"  mode {i} (M_hat eigenvalue {r.m_hat_eigenvalues[i]:.3g} kg m^2 there): "
                     f"PM {v:.1f} deg at {m.crossover_hz:.2f} Hz ({r.name}); ideal torques "
                     f"{vi:.1f} deg")
    g, r, i = a.worst("gain_margin_db")
    lines.append(f"  gain margin        {g:.1f} dB at {r.modes[i].phase_crossover_hz:.1f} Hz "
                 f"(mode {i}, {r.name})")
    d, r, i = a.worst("disk_margin")
    dm = r.modes[i]
    lines.append(f"  disk margin        {d:.2f} per mode (mode {i}: "
                 f"+-{dm.disk_phase_margin_deg:.1f} deg with +-{dm.disk_gain_margin_db:.1f} dB "
                 f"at once), all modes at once "
                 f">= {min((x.disk_margin for x in a.results if x.stable), default=0.0):.2f}")
    fails = a.requirement_failures()
    lines.append(f"  requirement        {'met' if not fails else f'NOT MET in {len(fails)} places'}"
                 f" (phase margin >= {MIN_PHASE_MARGIN_DEG:g} deg or the ideal loop's, gain "
                 f"margin >= {MIN_GAIN_MARGIN_DB:g} dB, every case)")
    lines.extend(f"    {f}" for f in fails[:5])
    return "\n".join(lines)


# The design before the torque-rate term (PI 24/100 alone, the outer gains of the file): the
# finding of docs/joint.md, unstable while the valve slides.
PI_ONLY = (("pi_kp", 24.0), ("pi_ki", 100.0), ("torque_derivative", 0.0))
# The hardware variant where the file's design keeps the least gain margin (soft gear): the
# full analysis (``python -m validation.coupled_analysis``) finds it.
WORST_VARIANT = "gear 0.7 x K1, winding cold"

# The alternatives the printout compares (nominal hardware, every point, both modes); the
# outer gains are K_P 300 / K_D 20 (the file's) unless named.
OPTIONS = (
    Design("PI 24/100 alone (before the torque-rate term)", 300.0, 20.0, PI_ONLY),
    Design("(a) PI alone, K_D 8", 300.0, 8.0, PI_ONLY),
    Design("(a) PI alone, K_D 5", 300.0, 5.0, PI_ONLY),
    Design("(a) PI alone, K_P, K_D x 0.137 (the 5x rule)", 41.1, 2.74, PI_ONLY),
    Design("(b) PI alone + back-EMF ff, 20 Hz rate filter", 300.0, 20.0,
           (*PI_ONLY, ("back_emf_feedforward", 1.0))),
    Design("(b) PI alone + back-EMF ff, 100 Hz rate filter", 300.0, 20.0,
           (*PI_ONLY, ("back_emf_feedforward", 1.0), ("velocity_filter_hz", 100.0))),
    Design("(b) file's + back-EMF ff 0.7 (the bench's beta)", 300.0, 20.0,
           (("back_emf_feedforward", 0.7),)),
    Design("(c) PI alone, seal ff off", 300.0, 20.0, (*PI_ONLY, ("seal_feedforward", False))),
    Design("(d) PI 24/100 + torque-rate 0.05", 300.0, 20.0,
           (("pi_kp", 24.0), ("pi_ki", 100.0), ("torque_derivative", 0.05))),
    Design("(d) PI 30/100 + torque-rate 0.05 (earlier proposal)", 300.0, 20.0,
           (("pi_kp", 30.0), ("pi_ki", 100.0), ("torque_derivative", 0.05))),
    Design("(d) the same, K_D 10", 300.0, 10.0,
           (("pi_kp", 30.0), ("pi_ki", 100.0), ("torque_derivative", 0.05))),
    Design("(d) PI 30/100 + torque-rate 0.1", 300.0, 20.0,
           (("pi_kp", 30.0), ("pi_ki", 100.0), ("torque_derivative", 0.1))),
    Design("file's: PI 42/150 + torque-rate 0.15", 300.0, 20.0),
    Design("(d) PI 45/160 + torque-rate 0.15", 300.0, 20.0,
           (("pi_kp", 45.0), ("pi_ki", 160.0))),
    Design("(d) PI 48/170 + torque-rate 0.2", 300.0, 20.0,
           (("pi_kp", 48.0), ("pi_ki", 170.0), ("torque_derivative", 0.2))),
)
IMPEDANCE_HZ = (0.01, 0.1, 1.0, 10.0, 30.0, 57.0, 100.0)
DELAY_PERIODS = 10  # torque-loop periods of command latency for the sensitivity line (1 ms)


def format_locked(loops: Sequence[LockedLoop]) -> str:
    lines = ["  locked output (design condition of joint_design.py), per variant:"]
    for ll in loops:
        m = ll.margins
        lines.append(f"    {ll.variant:<28} PM {m.phase_margin_deg:5.1f} deg  GM "
                     f"{m.gain_margin_db:5.1f} dB  bandwidth {ll.bandwidth_hz:5.1f} Hz  peak "
                     f"{ll.peak_db:4.1f} dB")
    return "\n".join(lines)


def format_impedance(params: UVMSParams, fws: Sequence[tuple[str, JointFirmware]]) -> str:
    f = np.asarray(IMPEDANCE_HZ)
    lines = ["  output impedance -T_out / w_o of W1, seal sliding (N m s/rad, real + imag):",
             "    " + " " * 22 + "".join(f"{x:>16g} Hz" for x in f)]
    for name, fw in fws:
        Z = output_impedance(params, fw, f)
        lines.append(f"    {name:<22}" + "".join(f"{z.real:10.1f}{z.imag:+8.1f}j" for z in Z))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    from modeling.model import build_model
    from modeling.params import load_params

    ap = argparse.ArgumentParser(prog="python -m validation.coupled_analysis",
                                 description="Outer PD loop coupled with the joint modules' "
                                             "torque loops: margins along the valve task.")
    ap.add_argument("--params", default=None, help="parameter file (default: the project's)")
    ap.add_argument("--points", type=int, default=7, help="task points (default 7)")
    args = ap.parse_args(argv)
    params = load_params(args.params)
    model = build_model(params, check=False)
    arms = arm_points(model, args.points, VALVE_CASES, MODES)
    nominal = hardware_variants(params.joint_module, nominal_only=True)
    print(f"{args.points} task points x valve {'/'.join(VALVE_CASES)} x seal "
          f"{'/'.join(SEAL_CASES)} x {'/'.join(MODES)}; vehicle thrusters ideal\n")
    default = Design("default", float(params.controller.kp[0]), float(params.controller.kd[0]))
    before = Design("before", default.kp, default.kd, PI_ONLY)
    for d, label in ((default, "the parameter file's design"),
                     (before, "PI 24/100 alone (before the torque-rate term)")):
        fw = d.joint_firmware(params)
        a = coupled_margins(params, d.kp, d.kd, fw, arms=arms)
        print(format_analysis(a, f"{label}, every hardware variant"))
        print(format_locked(locked_loops(params.joint_module, fw)))
        delayed = coupled_margins(params, d.kp, d.kd, fw, arms=arms, variants=nominal,
                                  delay=DELAY_PERIODS)
        print(f"  with {DELAY_PERIODS * params.joint_module.torque_loop.period * 1e3:g} ms of "
              f"command latency (nominal hardware): {summary_line(delayed)}\n")
    print("options on the nominal hardware (PMi: phase margin of mode i of M_hat, lightest "
          "first, worst case; [ideal-torque loop]):")
    for d in OPTIONS:
        fw = d.joint_firmware(params)
        a = coupled_margins(params, d.kp, d.kd, fw, arms=arms, variants=nominal)
        fails = len(a.requirement_failures())
        print(f"  {d.name:<48} {summary_line(a)}; requirement "
              f"{'met' if not fails else f'fails {fails}x'}")
    print()
    print(format_impedance(params, [("file's firmware", JointFirmware.from_params(params)),
                                    ("PI 24/100 alone", before.joint_firmware(params)),
                                    ("PI alone + back-EMF ff", JointFirmware.from_params(
                                        params, **dict(PI_ONLY), back_emf_feedforward=1.0))]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
