"""The joint module's model, derived in sympy (DESIGN.md 2.7, docs/joint.md).

One module: a BLDC motor driven by a PWM duty (duty -> voltage -> current -> torque, with back
EMF), its rotor and the wave generator, a harmonic drive with a compliant flexspline, the
flexspline output flange and torque-sensor hub, the torque sensor (a torsion spring whose twist
is the measurement), and the output axis with the rotary seal behind the sensor.

Coordinates are output-side angles: ``q_m`` is the rotor angle divided by the gear ratio, so
the gear is the identity and the rotor inertia appears multiplied by N^2. States

    x = [i, q_m, w_m, q_f, w_f, q_o, w_o]

(motor current; motor, flange and output-axis angles and rates). Inputs u = [duty, T_seal,
T_ext]: the duty in counts of the driver's full scale, the seal's friction torque on the output
axis (opposing its motion when positive for positive w_o), and an external torque on the output
axis. Conditions (which load the output sees):

* ``locked``: the output is held by a test fixture (q_o = w_o = 0): the design condition of
  the torque loop. The seal does not move and carries no friction torque here.
* ``rig``: the output axis carries the software-in-the-loop test rig, an inertia on a torsion
  spring (``[joint_module.test_rig]``); the seal friction is an input, computed outside from
  the output motion with Dahl's model (the SIL harness does this).
* ``load``: the output axis drives a given inertia with the seal linearised: Dahl sticking
  (slope sigma0 at T = 0, a spring to ground) or sliding (saturated, slope 0), plus viscous b.

Everything here is exact linear algebra on the derived matrices; nothing depends on the rest
of the toolchain (modeling/ imports none of the other packages).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp

from .params import JointCalibration, JointModule, UVMSParams

CONDITIONS = ("locked", "rig", "load")
STATE_NAMES = ("i", "q_m", "w_m", "q_f", "w_f", "q_o", "w_o")
STATE_UNITS = ("A", "rad", "rad/s", "rad", "rad/s", "rad", "rad/s")
INPUT_NAMES = ("duty", "seal_torque", "external_torque")
INPUT_UNITS = ("counts", "N m", "N m")
OUTPUT_NAMES = ("sensed_torque", "output_torque", "output_angle", "output_velocity",
                "motor_current", "rotor_angle")
OUTPUT_UNITS = ("N m", "N m", "rad", "rad/s", "A", "rad")
SEAL_CASES = ("stick", "slide")


# --------------------------------------------------------------------------- sympy derivation


@dataclass(frozen=True)
class Derivation:
    """The symbolic model: parameters, equations of motion and the linear state space."""

    symbols: dict[str, sp.Symbol]
    states: tuple[sp.Symbol, ...]
    inputs: tuple[sp.Symbol, ...]
    equations: tuple[sp.Eq, ...]  # L di/dt = ..., and M q_ddot = Q - dV/dq - dD/dq_dot
    A: sp.Matrix
    B: sp.Matrix
    C: sp.Matrix
    D: sp.Matrix


@lru_cache(maxsize=1)
def derive() -> Derivation:
    """Derive the module's equations from its energies (Lagrange with Rayleigh dissipation for
    the mechanics, Kirchhoff's voltage law for the winding) and linearise them (they are
    linear: the result is exact)."""
    names = ("N R L k_t J_r b_m K_g c_g J_f K_s c_s J_o k_o c_o V_bus D_fs")
    sym = dict(zip(names.split(), sp.symbols(names, positive=True), strict=True))
    N, R, L, k_t, J_r, b_m = (sym[k] for k in ("N", "R", "L", "k_t", "J_r", "b_m"))
    K_g, c_g, J_f, K_s, c_s = (sym[k] for k in ("K_g", "c_g", "J_f", "K_s", "c_s"))
    J_o, k_o, c_o, V_bus, D_fs = (sym[k] for k in ("J_o", "k_o", "c_o", "V_bus", "D_fs"))
    i, q_m, w_m, q_f, w_f, q_o, w_o = sp.symbols("i q_m w_m q_f w_f q_o w_o", real=True)
    duty, T_seal, T_ext = sp.symbols("d T_seal T_ext", real=True)
    q = sp.Matrix([q_m, q_f, q_o])
    w = sp.Matrix([w_m, w_f, w_o])
    # Kinetic energy: rotor (+ wave generator) seen through the gear, flange + sensor hub,
    # output axis (+ whatever it carries: k_o, c_o, J_o describe the load of the condition).
    T_kin = (J_r * N**2 * w_m**2 + J_f * w_f**2 + J_o * w_o**2) / 2
    V_pot = (K_g * (q_m - q_f)**2 + K_s * (q_f - q_o)**2 + k_o * q_o**2) / 2
    D_ray = (b_m * N**2 * w_m**2 + c_g * (w_m - w_f)**2 + c_s * (w_f - w_o)**2
             + c_o * w_o**2) / 2
    # Generalised forces: the motor torque N k_t i on q_m; seal and external torque on q_o.
    Q = sp.Matrix([N * k_t * i, 0, T_ext - T_seal])
    M = sp.hessian(T_kin, list(w))
    rhs = Q - sp.Matrix([V_pot]).jacobian(q).T - sp.Matrix([D_ray]).jacobian(w).T
    qdd = M.LUsolve(rhs)
    voltage = V_bus * duty / D_fs  # averaged PWM: the bridge applies duty x bus voltage
    di = (voltage - R * i - k_t * N * w_m) / L  # back-EMF constant = k_t (SI)
    x = sp.Matrix([i, q_m, w_m, q_f, w_f, q_o, w_o])
    u = sp.Matrix([duty, T_seal, T_ext])
    f = sp.Matrix([di, w_m, qdd[0], w_f, qdd[1], w_o, qdd[2]])
    sensed = K_s * (q_f - q_o)  # the strain gauges measure the sensor's twist
    out_torque = K_s * (q_f - q_o) + c_s * (w_f - w_o) - T_seal
    y = sp.Matrix([sensed, out_torque, q_o, w_o, i, N * q_m])
    t = sp.Symbol("t")
    eqs = (sp.Eq(L * sp.Derivative(sp.Function("i")(t), t), sp.expand(di * L)),
           *(sp.Eq((M * sp.Matrix(sp.symbols("qdd_m qdd_f qdd_o")))[k], sp.expand(rhs[k]))
             for k in range(3)))
    return Derivation(symbols=sym, states=tuple(x), inputs=tuple(u), equations=eqs,
                      A=f.jacobian(x), B=f.jacobian(u), C=y.jacobian(x), D=y.jacobian(u))


@lru_cache(maxsize=1)
def _lambdified():
    d = derive()
    args = list(d.symbols.values())
    return args, tuple(sp.lambdify(args, m, "numpy") for m in (d.A, d.B, d.C, d.D))


def locked_transfer_function() -> sp.Expr:
    """Duty -> sensed torque with the output held, for a rigid flange (J_f = 0) and lossless
    springs (c_g = c_s = 0): the springs then act in series, K = K_g K_s / (K_g + K_s). The
    form the design reasons with (docs/joint.md); the numeric design uses the full model."""
    s = sp.Symbol("s")
    N, R, L, k_t, J_r, b_m, V_bus, D_fs = sp.symbols("N R L k_t J_r b_m V_bus D_fs",
                                                     positive=True)
    K = sp.Symbol("K", positive=True)
    i, q = sp.symbols("i q")
    duty = sp.Symbol("d")
    sol = sp.solve([sp.Eq((L * s + R) * i, V_bus * duty / D_fs - k_t * N * s * q),
                    sp.Eq((J_r * N**2 * s**2 + b_m * N**2 * s + K) * q, N * k_t * i)],
                   [i, q], dict=True)[0]
    return sp.factor(sp.simplify(K * sol[q] / duty))


# --------------------------------------------------------------------------- numeric model


def _values(jm: JointModule, condition: str, load_inertia: float = 0.0,
            seal: tuple[float, float] = (0.0, 0.0)) -> dict[str, float]:
    """Numeric value of every symbol; ``seal`` = (spring to ground, damper) of the load."""
    mo, ge, ts, rig = jm.motor, jm.gear, jm.torque_sensor, jm.test_rig
    vals = {
        "N": ge.ratio, "R": mo.terminal_resistance, "L": mo.terminal_inductance,
        "k_t": mo.torque_constant, "J_r": mo.rotor_inertia + ge.wave_generator_inertia,
        "b_m": mo.viscous_friction, "K_g": ge.stiffness, "c_g": ge.damping,
        "J_f": ge.output_inertia, "K_s": ts.stiffness, "c_s": ts.damping,
        "V_bus": jm.driver.bus_voltage, "D_fs": float(jm.driver.duty_full_scale),
    }
    if condition == "rig":
        vals.update(J_o=jm.output_inertia + rig.inertia, k_o=rig.stiffness, c_o=rig.damping)
    elif condition == "load":
        vals.update(J_o=jm.output_inertia + load_inertia, k_o=seal[0], c_o=seal[1])
    elif condition == "locked":
        vals.update(J_o=1.0, k_o=0.0, c_o=0.0)  # removed below
    else:
        raise ValueError(f"unknown condition {condition!r} (known: {', '.join(CONDITIONS)})")
    return vals


@dataclass(frozen=True)
class JointPlant:
    """A continuous linear model of one module in one condition (numpy matrices)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    condition: str


def continuous_plant(jm: JointModule, condition: str = "locked", load_inertia: float = 0.0,
                     seal: tuple[float, float] = (0.0, 0.0)) -> JointPlant:
    """The derived state space with the module's values. ``locked`` drops the output axis
    (q_o = w_o = 0) and the seal and external-torque inputs (the fixture takes them)."""
    args, fns = _lambdified()
    vals = _values(jm, condition, load_inertia, seal)
    A, B, C, D = (np.array(fn(*(vals[str(a)] for a in args)), dtype=float) for fn in fns)
    if condition == "locked":
        keep = [0, 1, 2, 3, 4]
        outs = [0, 1, 4, 5]  # output angle and rate are identically zero
        return JointPlant(A[np.ix_(keep, keep)], B[np.ix_(keep, [0])], C[np.ix_(outs, keep)],
                          D[np.ix_(outs, [0])], tuple(STATE_NAMES[k] for k in keep),
                          INPUT_NAMES[:1], tuple(OUTPUT_NAMES[k] for k in outs), condition)
    return JointPlant(A, B, C, D, STATE_NAMES, INPUT_NAMES, OUTPUT_NAMES, condition)


def seal_linearisation(cal: JointCalibration, case: str) -> tuple[float, float]:
    """(spring, damper) of the seal about rest: Dahl sticking has slope sigma0 at T = 0 (a
    spring), sliding is saturated (slope 0); the viscous part b acts in both."""
    if case == "stick":
        return cal.dahl_sigma0, cal.viscous_b
    if case == "slide":
        return 0.0, cal.viscous_b
    raise ValueError(f"unknown seal case {case!r} (known: {', '.join(SEAL_CASES)})")


def zoh(A: np.ndarray, B: np.ndarray, T: float, exact: bool = False
        ) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: expm([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]].

    scipy's expm is accurate to about 1e-12 relative on these stiff blocks (entries from 1e-16
    to 1e4), and its last digits move with the BLAS build; ``exact`` evaluates the exponential
    in 40-digit arithmetic (mpmath), correctly rounded to double and the same on every machine,
    for what the generator writes into generated_c/ (about 50 ms instead of 1 ms)."""
    n, m = B.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = A
    blk[:n, n:] = B
    if exact:
        import mpmath

        with mpmath.workdps(40):
            e = np.array((mpmath.expm(mpmath.matrix(blk.tolist()) * mpmath.mpf(T))).tolist(),
                         dtype=float)
    else:
        from scipy.linalg import expm

        e = expm(blk * T)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True)
class DiscretePlant:
    """The plant sampled at the torque-loop rate, with the PWM register's one-period delay:
    state [x; duty_applied]. A duty written in period k acts during period k + 1 (the timer
    loads it at the next update event); the seal and external torques are held over the
    period they are given in (zero-order hold)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    T: float
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    condition: str


def discrete_plant(jm: JointModule, condition: str = "rig", load_inertia: float = 0.0,
                   seal: tuple[float, float] = (0.0, 0.0), exact: bool = False
                   ) -> DiscretePlant:
    """``continuous_plant`` discretised exactly (ZOH) at the torque-loop period, duty delayed by
    one period (an extra state); ``exact``: see ``zoh``."""
    c = continuous_plant(jm, condition, load_inertia, seal)
    T = jm.torque_loop.period
    Ad, Bd = zoh(c.A, c.B, T, exact)
    n, m = Bd.shape
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = Ad
    A[:n, n] = Bd[:, 0]  # the duty in the register drives the plant
    B = np.zeros((n + 1, m))
    B[n, 0] = 1.0  # the new duty goes into the register
    B[:n, 1:] = Bd[:, 1:]
    C = np.hstack([c.C, np.zeros((c.C.shape[0], 1))])
    D = c.D.copy()
    D[:, 0] = 0.0  # the new duty reaches no output in the period it is written
    return DiscretePlant(A, B, C, D, T, (*c.states, "duty_applied"), c.inputs, c.outputs,
                         condition)


# --------------------------------------------------------------------------- seal friction


def dahl_update(T_prev: float, dtheta: float, sigma0: float, tc: float) -> float:
    """Dahl's model for alpha = 1 integrated exactly over an angle step (DESIGN.md 2.7):
    T_k = s Tc + (T_{k-1} - s Tc) exp(-sigma0 |d theta| / Tc), s = sgn(d theta). Exact for any
    step, so it is the same whether the motion arrives in one step or in many (encoder counts)."""
    if dtheta == 0.0 or tc <= 0.0:
        return T_prev if tc > 0.0 else 0.0
    s = 1.0 if dtheta > 0.0 else -1.0
    return s * tc + (T_prev - s * tc) * float(np.exp(-sigma0 * abs(dtheta) / tc))


DAHL_BLOCK = 32  # samples per block of the vectorised recurrence
DAHL_MIN_DECAY = 1e-8  # exp(-sigma0 |d theta| / Tc) below this is taken as this (T = s Tc)


def dahl_series(theta: np.ndarray, sigma0: float, tc: float, T0: float = 0.0) -> np.ndarray:
    """Dahl friction torque along an angle history: ``dahl_update`` applied at every sample,
    vectorised. The update is the affine recurrence T_k = a_k T_{k-1} + (1 - a_k) s_k Tc; within
    a block of DAHL_BLOCK samples it is T = A (T_start + cumsum(c / A)) with A the running
    product of a_k (>= DAHL_MIN_DECAY^DAHL_BLOCK, far from underflow)."""
    theta = np.asarray(theta, dtype=float)
    if tc <= 0.0:
        return np.zeros_like(theta)
    d = np.diff(theta)
    a = np.maximum(np.exp(-sigma0 * np.abs(d) / tc), DAHL_MIN_DECAY)
    c = (1.0 - a) * np.sign(d) * tc
    n = d.size
    nb = -(-n // DAHL_BLOCK)
    pad = nb * DAHL_BLOCK - n
    a = np.concatenate([a, np.ones(pad)]).reshape(nb, DAHL_BLOCK)
    c = np.concatenate([c, np.zeros(pad)]).reshape(nb, DAHL_BLOCK)
    A = np.cumprod(a, axis=1)
    S = A * np.cumsum(c / A, axis=1)
    out = np.empty((nb, DAHL_BLOCK))
    T = float(T0)
    for k in range(nb):
        out[k] = A[k] * T + S[k]
        T = float(out[k, -1])
    return np.concatenate([[float(T0)], out.ravel()[:n]])


def true_seal(params: UVMSParams, name: str) -> tuple[float, float, float]:
    """(sigma0, Tc, b) of the software-in-the-loop plant's seal for a joint: the calibration
    estimate scaled by ``joint_module.test_rig.true_seal_scale`` (the plant is not the model)."""
    cal = params.joint_module.calibration(name)
    s = params.joint_module.test_rig.true_seal_scale
    return (float(cal.dahl_sigma0 * s[0]), float(cal.dahl_tc * s[1]), float(cal.viscous_b * s[2]))


def counts_to_torque(cal: JointCalibration, counts: np.ndarray | float) -> np.ndarray:
    """Torque-sensor ADC counts -> N m with a module's offset and gain."""
    return (np.asarray(counts, dtype=float) - cal.torque_offset_counts) * cal.torque_gain


def counts_to_angle(cal: JointCalibration, counts: np.ndarray | float) -> np.ndarray:
    """Output encoder counts -> joint angle (rad) with the module's zero and direction."""
    return (cal.encoder_direction * (np.asarray(counts, dtype=float) - cal.encoder_zero_counts)
            * 2.0 * np.pi / cal.encoder_counts_per_rev)


# --------------------------------------------------------------------------- imposed motion

IMPOSED_STATE_NAMES = ("i", "q_m", "w_m", "q_f", "w_f", "q_o")
IMPOSED_INPUT_NAMES = ("duty", "output_velocity")
IMPOSED_OUTPUT_NAMES = ("sensed_torque", "load_torque", "motor_current", "rotor_angle")


def imposed_motion_plant(jm: JointModule) -> JointPlant:
    """The module with its output motion imposed by what it drives (the software-in-the-loop
    condition of a joint inside the UVMS plant: the arm's dynamics decide the output's motion).
    From the derived state space, the output axis' own equation of motion is dropped and its
    rate w_o becomes an input; q_o stays as the integral of w_o. States [i, q_m, w_m, q_f, w_f,
    q_o], inputs [duty, w_o], outputs sensed torque K_s (q_f - q_o), the torque on the load
    before the seal K_s (q_f - q_o) + c_s (w_f - w_o) (the seal, outside, is subtracted from
    it), motor current, rotor angle. Nothing of the output axis' inertia, load or seal enters:
    those are the host plant's."""
    c = continuous_plant(jm, "load", 0.0, (0.0, 0.0))
    iq, iw = STATE_NAMES.index("q_o"), STATE_NAMES.index("w_o")
    keep = [k for k in range(len(STATE_NAMES)) if k != iw]  # i q_m w_m q_f w_f q_o
    A = c.A[np.ix_(keep, keep)].copy()
    B = np.zeros((len(keep), 2))
    B[:, 0] = c.B[keep, INPUT_NAMES.index("duty")]
    B[:, 1] = c.A[keep, iw]
    A[keep.index(iq), :] = 0.0
    B[keep.index(iq), :] = [0.0, 1.0]  # dq_o/dt = w_o
    rows = [OUTPUT_NAMES.index(n) for n in ("sensed_torque", "output_torque", "motor_current",
                                            "rotor_angle")]
    C = c.C[np.ix_(rows, keep)]
    D = np.zeros((len(rows), 2))
    D[:, 0] = c.D[rows, INPUT_NAMES.index("duty")]
    D[:, 1] = c.C[rows, iw]
    return JointPlant(A, B, C, D, IMPOSED_STATE_NAMES, IMPOSED_INPUT_NAMES, IMPOSED_OUTPUT_NAMES,
                      "imposed")


def discrete_imposed_motion_plant(jm: JointModule) -> DiscretePlant:
    """``imposed_motion_plant`` discretised exactly (ZOH: duty and w_o held over a torque-loop
    period) with the PWM register's one-period delay as the last state, like
    ``discrete_plant``. This is the plant of the joint_sil library (firmware/joint/
    include/joint/joint_sil.h, joint_sil_plant)."""
    c = imposed_motion_plant(jm)
    T = jm.torque_loop.period
    Ad, Bd = zoh(c.A, c.B, T)
    n = Ad.shape[0]
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = Ad
    A[:n, n] = Bd[:, 0]
    B = np.zeros((n + 1, 2))
    B[n, 0] = 1.0
    B[:n, 1] = Bd[:, 1]
    C = np.hstack([c.C, np.zeros((c.C.shape[0], 1))])
    D = c.D.copy()
    D[:, 0] = 0.0
    return DiscretePlant(A, B, C, D, T, (*c.states, "duty_applied"), c.inputs, c.outputs,
                         "imposed")
