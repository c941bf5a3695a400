"""PI torque-loop design of the joint modules on the sympy model (docs/joint.md).

The loop the firmware runs, every torque-loop period T (``joint_module.torque_loop.rate_hz``):

    e_k = T_ref_k - T_sensed_k
    I_k = I_{k-1} + ki T e_k                       (integrator, duty counts)
    r_k = a r_{k-1} + (1 - a) (T_sensed_k - T_sensed_{k-1}) / T   (torque rate, filtered)
    duty_k = kp e_k + I_k - k_dt r_k               (duty counts; limits and slew: firmware)

and duty_k acts during period k + 1 (the PWM register's delay, part of
``modeling.joint_module.discrete_plant``). T_ref is the torque command plus the seal-friction
feed-forward (the sensor sits before the seal, so it must read command + friction for the
output to get the command).

Design, in two steps (``design``):

1. PI alone (``design_gains``): the gains (kp, ki) that give the widest worst-case closed-loop
   torque bandwidth of the
module with its output locked (the design condition: output held by a fixture, so the seal
does not move), subject to phase margin >= 45 deg and gain margin >= 6 dB on the nominal plant and
>= 35 deg / 10 dB on every locked variant of the hardware: gear stiffness 0.7 x K1, K1 and K3,
winding resistance cold and hot (+10 %: bridge, wiring and a warm winding). The bandwidth
maximised is the smallest over the variants (the -3 dB point of a loop whose proportional part
alone tracks only ~65 % moves by a decade for a small change of the plant, so the worst case is
the figure that holds). Gains are rounded to the steps below.
2. The torque-rate term (``design_torque_rate``): with PI alone the arm's link-on-spring mode
   (50-67 Hz, validation/coupled_analysis.py) is unstable with the outer PD loop. k_dt is the
   smallest on a 0.05 grid, and kp the largest on a 3-count grid from the PI-only kp up, for
   which (i) the locked-output rules of step 1 hold and the -3 dB bandwidth is >= 30 Hz on
   every variant, and (ii) the coupled loop with the file's outer gains meets the coupled
   analysis's requirement on the nominal hardware (every case stable, phase margin >= 45 deg
   or the ideal loop's, gain margin >= 6 dB). Smallest k_dt: the term differentiates sensor
   noise; largest kp: bandwidth. ki keeps the PI-only design's integrator pole
   ki G0 / (1 + kp G0) (G0 the locked DC gain), rounded: the same settling of the last
   percent, not more phase lag on the heavy arm modes.

The parameter file must hold exactly the result (a test checks it).

The coupled cases are evaluated with the same gains and reported (they must be stable, their
margins are not design constraints): the SIL test rig, and the output free on the bench (output
axis only), on the lightest and on the heaviest mode of the arm's M_hat along the task, each
with the seal sticking (Dahl slope sigma0 as a spring to ground) and sliding (viscous b only),
for every module's seal. On a compliant load the motor has to turn to build torque, and with a
voltage-driven winding its back EMF acts as a damper of N^2 k_t^2 / R at the output (96 N m s/rad
here): the loop gets a slow pole at k_load / that damper and a low crossover with small phase
margin (docs/joint.md).

The outer loop (the UVMS controller's joint-space PD) crosses over where the largest singular
value of M_hat^-1 (K_P + j w K_D) / w^2 is 1; with uniform gains that is the lightest mode of
M_hat. It is evaluated along the valve task with the file's default gains.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from modeling import joint_module as jmod
from modeling.params import JointModule, UVMSParams

MIN_PHASE_MARGIN_DEG = 45.0  # nominal locked plant (the requirement)
MIN_GAIN_MARGIN_DB = 6.0  # nominal locked plant
# Floor for the hardware variants (catalogue stiffness range, warm winding): our design rule.
# Demanding 45 deg there too caps the worst-case bandwidth at ~24 Hz (docs/joint.md, table).
VARIANT_MIN_PHASE_MARGIN_DEG = 35.0
VARIANT_MIN_GAIN_MARGIN_DB = 10.0
MIN_BANDWIDTH_HZ = 30.0
OUTER_BANDWIDTH_RATIO = 5.0  # torque bandwidth >= 5 x the outer loop's crossover
# Terminal resistance + bridge MOSFETs and wiring (~20 mOhm) + a warmer winding: at <= 10 N m
# the winding carries <= 1.9 A (1 W of copper loss in a water-cooled housing).
HOT_RESISTANCE = 1.10
SOFT_GEAR = 0.7  # flexspline stiffness 30 % below the catalogue K1
KP_STEP = 0.5  # duty counts per N m
KI_STEP = 10.0  # duty counts per N m s
KDT_STEP = 0.05  # duty counts per N m/s
KDT_MAX = 0.3  # 3 x the ADC noise of 0.1 (docs/joint.md): beyond it noise, not damping, rules
KP_SEARCH_STEP = 3.0  # duty counts per N m, the torque-rate design's kp grid
KP_SEARCH_MAX = 80.0
N_FREQ = 1500
TASK_POINTS = 7


# --------------------------------------------------------------------------- frequency response


def frequencies(T: float, n: int = N_FREQ, f_lo: float = 0.01) -> np.ndarray:
    """Log-spaced angular frequencies from f_lo Hz to just below the Nyquist frequency."""
    return 2 * np.pi * np.logspace(math.log10(f_lo), math.log10(0.4999 / T), n)


def discrete_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, T: float,
                      w: np.ndarray) -> np.ndarray:
    """C (zI - A)^-1 B + D at z = exp(j w T) for a SISO system, by eigen-decomposition."""
    lam, V = np.linalg.eig(A)
    cv = (C @ V).ravel()
    vb = np.linalg.solve(V, B).ravel()
    z = np.exp(1j * w * T)
    return (cv * vb / (z[:, None] - lam[None, :])).sum(axis=1) + float(D.ravel()[0])


def pi_response(kp: np.ndarray | float, ki: np.ndarray | float, T: float,
                w: np.ndarray) -> np.ndarray:
    """kp + ki T z / (z - 1) (the firmware's integrator includes the current error)."""
    z = np.exp(1j * w * T)
    return np.asarray(kp)[..., None] + np.asarray(ki)[..., None] * T * z / (z - 1.0)


def torque_rate_response(T: float, filter_hz: float, w: np.ndarray) -> np.ndarray:
    """r / T_sensed: backward difference, first-order filtered, (1 - a)(1 - z^-1) / (T (1 - a
    z^-1)) with a = exp(-2 pi filter_hz T)."""
    z = np.exp(1j * w * T)
    a = math.exp(-2.0 * math.pi * filter_hz * T)
    return (1.0 - a) * (1.0 - 1.0 / z) / T / (1.0 - a / z)


@dataclass(frozen=True)
class TorqueLoop:
    """The firmware's torque-loop law: PI on the error, torque-rate term on the measurement."""

    kp: float
    ki: float
    kdt: float = 0.0
    filter_hz: float = 1000.0

    def feedback(self, T: float, w: np.ndarray) -> np.ndarray:
        """Duty per N m of sensed torque (with the sign of -u): PI + k_dt R; the loop broken
        at the sensor is this times the plant."""
        return pi_response(self.kp, self.ki, T, w) + self.kdt * torque_rate_response(
            T, self.filter_hz, w)

    def tracking(self, P: np.ndarray, T: float, w: np.ndarray) -> np.ndarray:
        """T_ref -> T_sensed: PI P / (1 + L) (the rate term sees the measurement only)."""
        return pi_response(self.kp, self.ki, T, w) * P / (1.0 + self.feedback(T, w) * P)


def duty_to_sensed(plant: jmod.DiscretePlant) -> tuple[np.ndarray, ...]:
    """The SISO part duty -> sensed torque of a discrete plant (A, B, C, D)."""
    return plant.A, plant.B[:, :1], plant.C[:1], plant.D[:1, :1]


@dataclass(frozen=True)
class Margins:
    phase_margin_deg: float  # smallest angular distance from -1 over all gain crossovers
    gain_margin_db: float  # smallest over all phase crossovers (inf: none)
    crossover_hz: float  # gain crossover of the smallest phase margin
    phase_crossover_hz: float  # frequency of the smallest gain margin (nan: none)


def margins(L: np.ndarray, w: np.ndarray) -> Margins:
    """Margins of a sampled loop response (linear interpolation between samples)."""
    return _margins_batch(L[None, :], w)[0]


def _margins_batch(L: np.ndarray, w: np.ndarray) -> list[Margins]:
    out = []
    f = w / (2 * np.pi)
    for row in L:
        mag = np.abs(row)
        above = mag >= 1.0
        idx = np.nonzero(above[:-1] != above[1:])[0]
        pms, fcs = [], []
        for k in idx:
            a = (math.log(mag[k])) / (math.log(mag[k]) - math.log(mag[k + 1]))
            val = row[k] + a * (row[k + 1] - row[k])
            ph = math.degrees(math.atan2(val.imag, val.real))  # (-180, 180]
            # Angular distance from -1 (python-control's remainder(ph, 360) - 180 for a phase
            # in (-180, 0]; a crossover with phase lead, which the torque-rate term gives on a
            # moving output, is 180 - ph away from -1, not ph - 180 < 0).
            pms.append(180.0 - abs(ph))
            fcs.append(float(f[k] + a * (f[k + 1] - f[k])))
        im = row.imag
        jdx = np.nonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (row.real[:-1] < 0))[0]
        gm, fg = math.inf, math.nan
        for k in jdx:
            a = im[k] / (im[k] - im[k + 1])
            re = row.real[k] + a * (row.real[k + 1] - row.real[k])
            if re < 0:
                g = -20.0 * math.log10(-re)
                if g < gm:
                    gm, fg = g, float(f[k] + a * (f[k + 1] - f[k]))
        k = int(np.argmin(pms)) if pms else -1
        out.append(Margins(pms[k] if pms else math.inf, gm, fcs[k] if pms else math.nan, fg))
    return out


def bandwidth_hz(L: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """(-3 dB bandwidth in Hz, peak |T| in dB) of the closed loop T = L / (1 + L)."""
    Tm = np.abs(L / (1.0 + L))
    below = np.nonzero(Tm < 1.0 / math.sqrt(2.0))[0]
    peak = 20.0 * math.log10(float(Tm.max()))
    if below.size == 0:
        return math.inf, peak
    k = int(below[0])
    if k == 0:
        return 0.0, peak
    a = (Tm[k - 1] - 1 / math.sqrt(2)) / (Tm[k - 1] - Tm[k])
    return float((w[k - 1] + a * (w[k] - w[k - 1])) / (2 * np.pi)), peak


def closed_loop_bandwidth_hz(Tr: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """(-3 dB bandwidth in Hz, peak in dB) of a closed-loop response Tr."""
    return bandwidth_hz(Tr / (1.0 - Tr), w)


# --------------------------------------------------------------------------- closed loop


def closed_loop_matrices(plant: jmod.DiscretePlant, kp: float, ki: float, kdt: float = 0.0,
                         filter_hz: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """(Acl, Bcl) of plant + torque loop, state [x_plant; I_{k-1}] (+ [r_{k-1}; y_{k-1}] with
    the torque-rate term), input the torque reference, the other plant inputs zero. Outputs
    are the plant's (C padded with zero columns)."""
    A, Bd, Cs = plant.A, plant.B[:, :1], plant.C[:1]
    n = A.shape[0]
    g = kp + ki * plant.T
    m = n + (3 if kdt else 1)
    Acl = np.zeros((m, m))
    Acl[:n, :n] = A - g * Bd @ Cs
    Acl[:n, n:n + 1] = Bd
    Acl[n, :n] = -ki * plant.T * Cs
    Acl[n, n] = 1.0
    if kdt:
        a = math.exp(-2.0 * math.pi * filter_hz * plant.T)
        c = (1.0 - a) / plant.T
        # r_k = a r_{k-1} + c (C x_k - y_{k-1}); u_k gets -kdt r_k; y_k = C x_k.
        Acl[:n, :n] -= kdt * c * Bd @ Cs
        Acl[:n, n + 1:n + 2] = -kdt * a * Bd
        Acl[:n, n + 2:n + 3] = kdt * c * Bd
        Acl[n + 1, :n] = c * Cs
        Acl[n + 1, n + 1] = a
        Acl[n + 1, n + 2] = -c
        Acl[n + 2, :n] = Cs
    Bcl = np.zeros((m, 1))
    Bcl[:n] = g * Bd
    Bcl[n, 0] = ki * plant.T
    return Acl, Bcl


def spectral_radius(plant: jmod.DiscretePlant, kp: float, ki: float, kdt: float = 0.0,
                    filter_hz: float = 1000.0) -> float:
    """Largest closed-loop eigenvalue modulus. Without a spring to ground the whole module may
    turn as one body (every angle shifted alike): that eigenvalue 1 belongs to no torque and
    is left out."""
    Acl, _ = closed_loop_matrices(plant, kp, ki, kdt, filter_hz)
    if plant.condition != "locked":
        # Angles relative to the output's: z = S x with q_m - q_o, q_f - q_o in place of q_m,
        # q_f. Without a spring to ground nothing depends on q_o itself: drop it.
        st = list(plant.states)
        io = st.index("q_o")
        S = np.eye(Acl.shape[0])
        for name in ("q_m", "q_f"):
            S[st.index(name), io] = -1.0
        Z = S @ Acl @ np.linalg.inv(S)
        col = np.zeros(Z.shape[0])
        col[io] = 1.0
        if np.allclose(Z[:, io], col, rtol=0, atol=1e-9):
            keep = [k for k in range(Z.shape[0]) if k != io]
            Acl = Z[np.ix_(keep, keep)]
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


def control_closed_loop(plant: jmod.DiscretePlant, kp: float, ki: float):
    """The same closed loop built with python-control (series PI, unity feedback on the sensed
    torque): reference -> every plant output."""
    import control as ct

    T = plant.T
    P = ct.ss(plant.A, plant.B[:, :1], plant.C, plant.D[:, :1], dt=T)
    pi = ct.ss([[1.0]], [[ki * T]], [[1.0]], [[kp + ki * T]], dt=T)
    n_out = plant.C.shape[0]
    # Error e = r - y_0 feeds the PI; the loop is closed on output 0 only.
    fb = np.zeros((1, n_out))
    fb[0, 0] = 1.0
    open_ = P * pi
    return ct.feedback(open_, ct.ss([], [], [], fb, dt=T), sign=-1)


# --------------------------------------------------------------------------- outer loop


@dataclass(frozen=True)
class OuterLoop:
    """Crossover of the UVMS controller's joint-space PD along the valve task."""

    kp: np.ndarray
    kd: np.ndarray
    q_v_deg: np.ndarray  # valve angle of each task point
    m_hat_eigenvalues: np.ndarray  # (points, n) kg m^2
    crossover_hz: np.ndarray  # per point: largest-singular-value crossover

    @property
    def max_crossover_hz(self) -> float:
        return float(self.crossover_hz.max())


def pd_crossover_hz(m_hat: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> float:
    """Frequency where sigma_max(M_hat^-1 (K_P + j w K_D)) / w^2 = 1 (bisection in log w;
    the function falls monotonically for positive gains)."""
    Minv = np.linalg.inv(m_hat)

    def gain(wv: float) -> float:
        return float(np.linalg.svd(Minv @ (np.diag(kp) + 1j * wv * np.diag(kd)),
                                   compute_uv=False)[0]) / wv**2

    lo, hi = 1e-3, 1e5
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if gain(mid) > 1.0 else (lo, mid)
        if hi / lo < 1 + 1e-12:
            break
    return math.sqrt(lo * hi) / (2 * np.pi)


def outer_loop(params: UVMSParams, points: int = TASK_POINTS, model=None,
               kd: np.ndarray | None = None) -> OuterLoop:
    """The outer crossover along the task (builds the CasADi model unless given)."""
    from modeling.assembly import task_path
    from modeling.model import build_model

    model = model if model is not None else build_model(params, check=False)
    path = task_path(model, points)
    c = params.controller
    kd_ = c.kd if kd is None else np.asarray(kd, float)
    eigs, fcs, qv = [], [], []
    for q in path.q_all:
        M = np.array(model.eval("M_hat", q))
        eigs.append(np.linalg.eigvalsh(M))
        fcs.append(pd_crossover_hz(M, c.kp, kd_))
        qv.append(math.degrees(q[model.layout.i_v]))
    return OuterLoop(c.kp, kd_, np.array(qv), np.array(eigs), np.array(fcs))


def gain_scale_for_outer_crossover(params: UVMSParams, f_max_hz: float, model=None,
                                   points: int = TASK_POINTS) -> float:
    """Largest factor on the file's K_P and K_D together whose outer crossover stays below
    f_max_hz everywhere along the task (bisection; 1 if the file's gains already do)."""
    from modeling.assembly import task_path
    from modeling.model import build_model

    model = model if model is not None else build_model(params, check=False)
    Ms = [np.array(model.eval("M_hat", q)) for q in task_path(model, points).q_all]
    kp, kd = params.controller.kp, params.controller.kd

    def worst(a: float) -> float:
        return max(pd_crossover_hz(M, a * kp, a * kd) for M in Ms)

    lo, hi = 1e-6, 1.0
    if worst(hi) <= f_max_hz:
        return hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if worst(mid) <= f_max_hz else (lo, mid)
    return lo


# --------------------------------------------------------------------------- cases and design


@dataclass(frozen=True)
class Case:
    name: str
    plant: jmod.DiscretePlant


def _scaled(jm: JointModule, stiffness: float | None = None, resistance: float = 1.0
            ) -> JointModule:
    gear = jm.gear if stiffness is None else dataclasses.replace(jm.gear, stiffness=stiffness)
    motor = dataclasses.replace(jm.motor,
                                terminal_resistance=jm.motor.terminal_resistance * resistance)
    return dataclasses.replace(jm, gear=gear, motor=motor)


def design_cases(params: UVMSParams) -> list[Case]:
    """The locked-output plants the gains must hold the margins on (the first is nominal)."""
    jm = params.joint_module
    k1, k3 = jm.gear.stiffness, jm.gear.stiffness_high
    cases = [Case("locked, nominal", jmod.discrete_plant(jm, "locked"))]
    for label, k in ((f"{SOFT_GEAR:g} x K1", SOFT_GEAR * k1), ("K1", k1), ("K3", k3)):
        for rl, r in (("cold", 1.0), ("hot", HOT_RESISTANCE)):
            if label == "K1" and rl == "cold":
                continue
            cases.append(Case(f"locked, gear {label}, winding {rl}",
                              jmod.discrete_plant(_scaled(jm, k, r), "locked")))
    return cases


def coupled_cases(params: UVMSParams, arm_inertias: Sequence[float]) -> list[Case]:
    """Plants with a moving output, evaluated with the designed gains (stability required)."""
    jm = params.joint_module
    cases = [Case("test rig", jmod.discrete_plant(jm, "rig"))]
    loads = [("bench", 0.0), *((f"arm {m:.3g} kg m^2", m) for m in arm_inertias)]
    for cal in jm.joints:
        for lname, inertia in loads:
            for seal in jmod.SEAL_CASES:
                cases.append(Case(f"{cal.joint} on {lname}, seal {seal}",
                                  jmod.discrete_plant(jm, "load", inertia,
                                                      jmod.seal_linearisation(cal, seal))))
    return cases


@dataclass
class CaseResult:
    name: str
    margins: Margins
    bandwidth_hz: float
    peak_db: float
    spectral_radius: float


def evaluate(cases: Sequence[Case], kp: float, ki: float, kdt: float = 0.0,
             filter_hz: float = 1000.0) -> list[CaseResult]:
    loop = TorqueLoop(kp, ki, kdt, filter_hz)
    out = []
    for c in cases:
        T = c.plant.T
        w = frequencies(T)
        P = discrete_response(*duty_to_sensed(c.plant), T, w)
        L = loop.feedback(T, w) * P
        bw, peak = closed_loop_bandwidth_hz(loop.tracking(P, T, w), w)
        out.append(CaseResult(c.name, margins(L, w), bw, peak,
                              spectral_radius(c.plant, kp, ki, kdt, filter_hz)))
    return out


def _limits(index: int) -> tuple[float, float]:
    """(phase, gain) margin floor of design case ``index`` (0: the nominal plant)."""
    if index == 0:
        return MIN_PHASE_MARGIN_DEG, MIN_GAIN_MARGIN_DB
    return VARIANT_MIN_PHASE_MARGIN_DEG, VARIANT_MIN_GAIN_MARGIN_DB


def design_gains(cases: Sequence[Case]) -> tuple[float, float]:
    """Rounded (kp, ki) of the widest nominal bandwidth with the margins held in every case
    (grid search over kp and the PI zero ki/kp, then the rounded neighbourhood)."""
    T = cases[0].plant.T
    w = frequencies(T, 600)
    P = np.array([discrete_response(*duty_to_sensed(c.plant), T, w) for c in cases])

    def score(kp: np.ndarray, ki: np.ndarray) -> np.ndarray:
        C = pi_response(kp, ki, T, w)  # (k, w)
        feasible = np.ones(kp.size, bool)
        for j in range(len(cases)):
            pm, gm = _limits(j)
            ms = _margins_batch(C * P[j], w)
            feasible &= np.array([m.phase_margin_deg >= pm and m.gain_margin_db >= gm
                                  for m in ms])
        bws = np.array([min(bandwidth_hz(C[k] * P[j], w)[0] for j in range(len(cases)))
                        if feasible[k] else -1.0 for k in range(kp.size)])
        return bws

    kp_grid = np.geomspace(2.0, 80.0, 40)
    zero_grid = np.geomspace(0.5, 200.0, 28)  # ki / kp, rad/s
    KP, Z = np.meshgrid(kp_grid, zero_grid)
    s = score(KP.ravel(), (KP * Z).ravel())
    k = int(np.argmax(s))
    if s[k] < 0:
        raise RuntimeError("no PI gains hold the margins in every robustness case")
    kp0, ki0 = KP.ravel()[k], (KP * Z).ravel()[k]
    # Rounded neighbourhood: the best feasible rounded pair near the grid optimum.
    kps = np.round(np.linspace(0.8 * kp0, 1.2 * kp0, 17) / KP_STEP) * KP_STEP
    kis = np.round(np.linspace(0.6 * ki0, 1.6 * ki0, 21) / KI_STEP) * KI_STEP
    A, B = np.meshgrid(np.unique(kps), np.unique(kis))
    s2 = score(A.ravel(), B.ravel())
    k2 = int(np.argmax(s2))
    if s2[k2] < 0:
        raise RuntimeError("no rounded PI gains hold the margins in every robustness case")
    return float(A.ravel()[k2]), float(B.ravel()[k2])


def locked_dc_gain(params: UVMSParams) -> float:
    """Sensed torque per duty count at DC, output locked (nominal plant)."""
    plant = jmod.discrete_plant(params.joint_module, "locked")
    A, B, C, D = duty_to_sensed(plant)
    return float((C @ np.linalg.solve(np.eye(A.shape[0]) - A, B) + D).ravel()[0])


def ki_for_kp(kp: float, kp0: float, ki0: float, g0: float) -> float:
    """ki with the integrator's closed-loop pole ki G0 / (1 + kp G0) of (kp0, ki0), rounded."""
    return float(round(ki0 * (1.0 + kp * g0) / (1.0 + kp0 * g0) / KI_STEP) * KI_STEP)


@dataclass
class TorqueRateStep:
    """One candidate of ``design_torque_rate`` and why it was taken or not."""

    kdt: float
    kp: float
    ki: float
    locked_ok: bool  # step-1 margins and >= 30 Hz on every locked variant
    coupled_failures: int | None  # None: not evaluated (locked rules failed first)


def design_torque_rate(params: UVMSParams, cases: Sequence[Case], kp0: float, ki0: float,
                       model=None) -> tuple[float, float, float, list[TorqueRateStep]]:
    """(kp, ki, k_dt) by the rule of the module docstring (step 2), and the candidates
    tried. Raises RuntimeError if no k_dt up to KDT_MAX works."""
    from modeling.model import build_model

    from .coupled_analysis import (
        MODES,
        VALVE_CASES,
        JointFirmware,
        arm_points,
        coupled_margins,
        hardware_variants,
    )

    model = model if model is not None else build_model(params, check=False)
    arms = arm_points(model, TASK_POINTS, VALVE_CASES, MODES)
    nominal = hardware_variants(params.joint_module, nominal_only=True)
    jm = params.joint_module
    fr = jm.torque_loop.torque_rate_filter_hz
    g0 = locked_dc_gain(params)
    tried: list[TorqueRateStep] = []
    n_kdt = round(KDT_MAX / KDT_STEP)
    for i in range(1, n_kdt + 1):
        kdt = round(i * KDT_STEP, 10)
        kps = np.arange(kp0, KP_SEARCH_MAX + 1e-9, KP_SEARCH_STEP)[::-1]
        for kp in (float(k) for k in kps):
            ki = ki_for_kp(kp, kp0, ki0, g0)
            res = evaluate(cases, kp, ki, kdt, fr)
            ok = all(r.margins.phase_margin_deg >= _limits(j)[0]
                     and r.margins.gain_margin_db >= _limits(j)[1]
                     and r.bandwidth_hz >= MIN_BANDWIDTH_HZ and r.spectral_radius < 1.0
                     for j, r in enumerate(res))
            if not ok:
                tried.append(TorqueRateStep(kdt, kp, ki, False, None))
                continue
            fw = JointFirmware(kp, ki, velocity_filter_hz=jm.torque_loop.velocity_filter_hz,
                               torque_derivative=kdt, torque_derivative_filter_hz=fr)
            a = coupled_margins(params, firmware=fw, arms=arms, variants=nominal)
            fails = len(a.requirement_failures())
            tried.append(TorqueRateStep(kdt, kp, ki, True, fails))
            if fails == 0:
                return kp, ki, kdt, tried
    raise RuntimeError(f"no torque-rate gain up to {KDT_MAX:g} meets the coupled requirement")


@dataclass
class JointDesign:
    kp: float
    ki: float
    rate_hz: float
    results: list[CaseResult]  # design (locked) cases, nominal first
    coupled: list[CaseResult]
    outer: OuterLoop
    file_gains: dict[str, tuple[float, ...]] = field(default_factory=dict)
    gain_scale_for_ratio: float = math.nan
    kdt: float = 0.0
    pi_only: tuple[float, float] = (math.nan, math.nan)  # step 1's (kp, ki)
    tried: list[TorqueRateStep] = field(default_factory=list)

    @property
    def nominal(self) -> CaseResult:
        return self.results[0]

    @property
    def bandwidth_ratio(self) -> float:
        return self.nominal.bandwidth_hz / self.outer.max_crossover_hz

    def requirements(self) -> list[tuple[str, bool]]:
        n = self.nominal
        return [
            (f"phase margin >= {MIN_PHASE_MARGIN_DEG:g} deg (nominal, locked output)",
             n.margins.phase_margin_deg >= MIN_PHASE_MARGIN_DEG),
            (f"gain margin >= {MIN_GAIN_MARGIN_DB:g} dB (nominal, locked output)",
             n.margins.gain_margin_db >= MIN_GAIN_MARGIN_DB),
            (f"every locked variant >= {VARIANT_MIN_PHASE_MARGIN_DEG:g} deg and "
             f">= {VARIANT_MIN_GAIN_MARGIN_DB:g} dB",
             all(r.margins.phase_margin_deg >= VARIANT_MIN_PHASE_MARGIN_DEG
                 and r.margins.gain_margin_db >= VARIANT_MIN_GAIN_MARGIN_DB
                 for r in self.results)),
            ("closed loop stable in every case, locked and coupled",
             all(r.spectral_radius < 1 for r in [*self.results, *self.coupled])),
            (f"torque bandwidth >= {MIN_BANDWIDTH_HZ:g} Hz", n.bandwidth_hz >= MIN_BANDWIDTH_HZ),
            (f"torque bandwidth >= {MIN_BANDWIDTH_HZ:g} Hz on every locked variant",
             all(r.bandwidth_hz >= MIN_BANDWIDTH_HZ for r in self.results)),
            (f"torque bandwidth >= {OUTER_BANDWIDTH_RATIO:g} x outer crossover",
             self.bandwidth_ratio >= OUTER_BANDWIDTH_RATIO),
            ("parameter file holds the designed gains (kp, ki, torque-rate gain)",
             all(g == (self.kp, self.ki, self.kdt) for g in self.file_gains.values())),
        ]


def design(params: UVMSParams, model=None, with_kd: bool = True) -> JointDesign:
    """The whole design: outer crossover, robustness cases, PI, torque-rate term, evaluation."""
    from modeling.model import build_model

    model = model if model is not None else build_model(params, check=False)
    outer = outer_loop(params, model=model)
    inertias = (float(outer.m_hat_eigenvalues.min()), float(outer.m_hat_eigenvalues.max()))
    cases = design_cases(params)
    kp0, ki0 = design_gains(cases)
    kp, ki, kdt, tried = design_torque_rate(params, cases, kp0, ki0, model=model)
    fr = params.joint_module.torque_loop.torque_rate_filter_hz
    res = evaluate(cases, kp, ki, kdt, fr)
    coupled = evaluate(coupled_cases(params, inertias), kp, ki, kdt, fr)
    d = JointDesign(kp, ki, params.joint_module.torque_loop.rate_hz, res, coupled, outer,
                    {c.joint: (c.pi_kp, c.pi_ki, c.torque_rate_gain)
                     for c in params.joint_module.joints},
                    kdt=kdt, pi_only=(kp0, ki0), tried=tried)
    if with_kd:
        d.gain_scale_for_ratio = gain_scale_for_outer_crossover(
            params, res[0].bandwidth_hz / OUTER_BANDWIDTH_RATIO, model=model)
    return d


def format_design(d: JointDesign) -> str:
    n = d.nominal
    o = d.outer
    worst_pm = min(d.results, key=lambda r: r.margins.phase_margin_deg)
    worst_gm = min(d.results, key=lambda r: r.margins.gain_margin_db)
    worst_c = min(d.coupled, key=lambda r: r.margins.phase_margin_deg)
    lines = [
        f"joint torque loop at {d.rate_hz:g} Hz (PI on the sensed torque + torque-rate term, 1 "
        f"period PWM delay)",
        f"  PI alone (step 1)   kp {d.pi_only[0]:g}, ki {d.pi_only[1]:g}",
        "  torque-rate step    " + "; ".join(
            f"k_dt {t.kdt:g} kp {t.kp:g} ki {t.ki:g}: "
            + ("locked rules fail" if not t.locked_ok else
               f"coupled {'met' if t.coupled_failures == 0 else f'fails {t.coupled_failures}x'}")
            for t in d.tried if t.locked_ok),
        f"  designed gains      kp {d.kp:g} counts/N m, ki {d.ki:g} counts/(N m s), torque-rate "
        f"k_dt {d.kdt:g} counts/(N m/s)",
        f"  nominal (locked)    phase margin {n.margins.phase_margin_deg:.1f} deg at "
        f"{n.margins.crossover_hz:.1f} Hz, gain margin {n.margins.gain_margin_db:.1f} dB at "
        f"{n.margins.phase_crossover_hz:.0f} Hz",
        f"  torque bandwidth    {n.bandwidth_hz:.1f} Hz (-3 dB), peak {n.peak_db:.2f} dB; "
        f"worst locked variant {min(r.bandwidth_hz for r in d.results):.1f} Hz",
        f"  worst phase margin  {worst_pm.margins.phase_margin_deg:.1f} deg ({worst_pm.name})",
        f"  worst gain margin   {worst_gm.margins.gain_margin_db:.1f} dB ({worst_gm.name})",
        f"  coupled output      worst phase margin {worst_c.margins.phase_margin_deg:.1f} deg "
        f"({worst_c.name}), largest |pole| "
        f"{max(r.spectral_radius for r in d.coupled):.6f}",
        f"  outer PD crossover  {o.max_crossover_hz:.1f} Hz max along the task "
        f"({o.crossover_hz.min():.1f}..{o.crossover_hz.max():.1f} Hz; K_P "
        f"{' '.join(f'{x:g}' for x in o.kp)}, K_D {' '.join(f'{x:g}' for x in o.kd)}; "
        f"lambda_min(M_hat) {o.m_hat_eigenvalues.min():.4f} kg m^2)",
        f"  bandwidth / outer   {d.bandwidth_ratio:.2f} (required "
        f"{OUTER_BANDWIDTH_RATIO:g})",
    ]
    if not math.isnan(d.gain_scale_for_ratio):
        a = d.gain_scale_for_ratio
        lines.append(f"  outer gains for it  K_P and K_D x {a:.3f} (K_P {a * o.kp.max():.3g}, K_D "
                     f"{a * o.kd.max():.3g}) keep the outer crossover <= "
                     f"{n.bandwidth_hz / OUTER_BANDWIDTH_RATIO:.1f} Hz")
    lines.append("  cases (locked output: design; then coupled output: reported):")
    for r in [*d.results, *d.coupled]:
        lines.append(f"    {r.name:<42} PM {r.margins.phase_margin_deg:6.1f} deg  GM "
                     f"{r.margins.gain_margin_db:5.1f} dB  BW {r.bandwidth_hz:7.1f} Hz  "
                     f"rho {r.spectral_radius:.6f}")
    lines.append("  requirements:")
    for text, ok in d.requirements():
        lines.append(f"    [{'met' if ok else 'NOT MET'}] {text}")
    return "\n".join(lines)
