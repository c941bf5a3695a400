"""Nonlinear time-domain check of the outer loop with the joint modules in the loop (docs/joint.md,
"Coupling with the outer loop"; the linear counterpart is ``validation.coupled_analysis``).

Per torque-loop period T (10 kHz):

* plant: the constrained UVMS dynamics (``model["constrained_forward_dynamics"]``, with the
  valve's smoothed Coulomb + viscous friction) together with the six joint modules' motor,
  gear and sensor states (the sympy model's [i, q_m, w_m, q_f, w_f], output axis = the arm
  joint), integrated by classical RK4 (``substeps`` per period) with the duty register, the
  vehicle wrench and the seal torque held over the period. Vehicle thrusters are ideal.
* seal: Dahl (alpha = 1, exact update from the true output angle step) + viscous, with the SIL
  plant's "true" values (calibration x ``test_rig.true_seal_scale``), held over the period;
* firmware, per joint: torque sensor through the 12-bit ADC (quantised, white noise of
  ``torque_sensor.noise_counts`` RMS), output encoder in counts; backward-difference rate with
  the first-order filter; Dahl estimate from the encoder counts (exact update with the
  calibration values) + b v as the seal feed-forward; PI (+ the optional torque-rate and
  back-EMF terms of ``coupled_analysis.JointFirmware``); duty limit and slew of the calibration
  table, integrator frozen while the duty is limited (conditional integration); the new duty
  acts in the next period;
* outer loop every N = rate ratio periods: the cooperative controller on the true (projected)
  state, as in ``validation.closed_loop``, and projection of q_all onto g = 0.

The ideal-torque reference is ``validation.closed_loop.ClosedLoop`` with the same gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from modeling import joint_module as jmod
from modeling.assembly import assemble, start_configuration
from modeling.controller import MODES, build_controller_functions
from modeling.model import UVMSModel, nominal_friction
from modeling.params import JointModule

from .coupled_analysis import JointFirmware

SUBSTEPS = 2  # RK4 steps per torque-loop period: the flange mode (~2.3 kHz) at lambda h = 0.7


@dataclass(frozen=True)
class SimulationOptions:
    quantise: bool = True  # ADC counts and encoder counts
    torque_noise: bool = True  # white ADC noise, torque_sensor.noise_counts RMS
    limits: bool = True  # duty limit and slew of the calibration table
    linear_seal: bool = False  # Dahl replaced by its sticking slope sigma0 (plant and estimate)
    seed: int = 0


# What the linear model (coupled_analysis, seal "stick") assumes.
LINEAR_OPTIONS = SimulationOptions(quantise=False, torque_noise=False, limits=False,
                                   linear_seal=True)


def coupled_step_function(model: UVMSModel, jm: JointModule, substeps: int = SUBSTEPS
                          ) -> ca.Function:
    """One torque-loop period of arm + joint modules (RK4, inputs held):

    step(q_all, q_u_dot, x_j, duty, tau_vehicle, seal_torque, f_d, valve_friction, h) ->
    (q_all_next, q_u_dot_next, x_j_next, joint_rates_next); x_j is [i, q_m, w_m, q_f, w_f] of
    every joint (joint-major), joint_rates = the joint rows of F q_u_dot."""
    lay = model.layout
    nj = lay.n_r - 6
    c = jmod.continuous_plant(jm, "load", 0.0, (0.0, 0.0))
    iq, iw = c.states.index("q_o"), c.states.index("w_o")
    inner = [k for k in range(len(c.states)) if k not in (iq, iw)]
    ni = len(inner)
    Ai = ca.DM(c.A[np.ix_(inner, inner)])
    a_q, a_w = ca.DM(c.A[inner, iq]), ca.DM(c.A[inner, iw])
    b_d = ca.DM(c.B[inner, c.inputs.index("duty")])
    ko = c.outputs.index("output_torque")
    Co, Co_q, Co_w = ca.DM(c.C[ko, inner]).T, float(c.C[ko, iq]), float(c.C[ko, iw])
    Do_seal = float(c.D[ko, c.inputs.index("seal_torque")])
    fwd = model["constrained_forward_dynamics"]
    SX = ca.SX
    q = SX.sym("q_all", lay.n_all)
    qd = SX.sym("q_u_dot", lay.n_w)
    xj = SX.sym("x_j", ni * nj)
    duty = SX.sym("duty", nj)
    tau_v = SX.sym("tau_vehicle", 6)
    seal = SX.sym("seal_torque", nj)
    fd = SX.sym("f_d", 6)
    fr = SX.sym("valve_friction", 3)
    h_all = SX.sym("h")
    h = h_all / substeps
    F = model["F"]

    def rhs(x_q: SX, x_qd: SX, x_j: SX) -> tuple[SX, SX, SX]:
        rates = (F(x_q) @ x_qd)[6:]
        angles = x_q[6:6 + nj]
        torques, dx = [], []
        for j in range(nj):
            xs = x_j[ni * j:ni * (j + 1)]
            torques.append(Co @ xs + Co_q * angles[j] + Co_w * rates[j] + Do_seal * seal[j])
            dx.append(Ai @ xs + a_q * angles[j] + a_w * rates[j] + b_d * duty[j])
        acc, q_dot = fwd(x_q, x_qd, ca.vertcat(tau_v, *torques), fd, fr)
        return q_dot, acc, ca.vertcat(*dx)

    x = (q, qd, xj)
    for _ in range(substeps):
        k1 = rhs(*x)
        k2 = rhs(*(a + h / 2 * b for a, b in zip(x, k1, strict=True)))
        k3 = rhs(*(a + h / 2 * b for a, b in zip(x, k2, strict=True)))
        k4 = rhs(*(a + h * b for a, b in zip(x, k3, strict=True)))
        x = tuple(a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
                  for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True))
    rates_next = (F(x[0]) @ x[1])[6:]
    return ca.Function("coupled_step", [q, qd, xj, duty, tau_v, seal, fd, fr, h_all],
                       [*x, rates_next],
                       ["q_all", "q_u_dot", "x_j", "duty", "tau_vehicle", "seal_torque", "f_d",
                        "valve_friction", "h"],
                       ["q_all_next", "q_u_dot_next", "x_j_next", "joint_rates_next"])


def dahl_step(T_prev: np.ndarray, dtheta: np.ndarray, sigma0: np.ndarray, tc: np.ndarray
              ) -> np.ndarray:
    """``joint_module.dahl_update`` for every joint at once (exact alpha = 1 update)."""
    s = np.sign(dtheta)
    out = s * tc + (T_prev - s * tc) * np.exp(-sigma0 * np.abs(dtheta) / tc)
    return np.where(dtheta == 0.0, T_prev, out)


@dataclass
class CoupledResult:
    t: np.ndarray  # (N,) outer ticks
    q_all: np.ndarray  # (N, n_all)
    q_u_dot: np.ndarray  # (N, n_u)
    tau_cmd: np.ndarray  # (N, n_r) commands held over [t_k, t_k+1)
    output_torque: np.ndarray  # (N, n_j) joint output torque, mean over [t_k, t_k+1)
    output_torque_max_dev: np.ndarray  # (N, n_j) max |output torque - that mean| in the period
    sensed_torque: np.ndarray  # (N, n_j) measured torque at t_k
    duty_peak: np.ndarray  # (n_j,) max |duty| over the run
    limited_fraction: np.ndarray  # (n_j,) share of torque-loop periods with the duty limited

    @property
    def q_v(self) -> np.ndarray:
        return self.q_all[:, -1]


class CoupledClosedLoop:
    """The outer loop at the controller rate with the joint modules at the torque-loop rate."""

    def __init__(self, model: UVMSModel, jm: JointModule | None = None,
                 substeps: int = SUBSTEPS) -> None:
        self.model = model
        p = model.params
        self.jm = p.joint_module if jm is None else jm
        self.ctrl = build_controller_functions(model)
        self.step = coupled_step_function(model, self.jm, substeps)
        lay = model.layout
        names = [j.name for j in p.working.joints] + [j.name for j in p.clamping.joints]
        self.cals = [self.jm.calibration(n) for n in names]
        self.n_j = lay.n_r - 6
        ratio = self.jm.torque_loop.rate_hz / p.controller.rate_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError("the torque-loop rate must be an integer multiple of the outer rate")
        self.steps = round(ratio)

    def run(self, kp: np.ndarray, kd: np.ndarray, fw: JointFirmware, duration: float,
            options: SimulationOptions = SimulationOptions(), mode: str = "cooperative",
            hold_at: np.ndarray | None = None, perturbation: float = 0.0
            ) -> CoupledResult:
        """The valve task from the start posture, or (``hold_at`` given) the desired motion at
        rest at that configuration with q_u started ``perturbation`` rad off on every joint."""
        m, p, jm = self.model, self.model.params, self.jm
        lay = m.layout
        nj, T = self.n_j, jm.torque_loop.period
        kp, kd = np.asarray(kp, float), np.asarray(kd, float)
        ctrl, traj = self.ctrl["cooperative_controller"], self.ctrl["trajectory_step"]
        mode_v = float(MODES[mode])
        friction = nominal_friction(p)
        fd = np.zeros(6)
        rng = np.random.default_rng(options.seed)
        # Sensor and plant constants.
        c = jmod.continuous_plant(jm, "load", 0.0, (0.0, 0.0))
        ks = jm.torque_sensor.stiffness
        adc_step = 2.0 * jm.torque_sensor.range / (1 << jm.torque_sensor.adc_bits)
        cpr = np.array([cal.encoder_counts_per_rev for cal in self.cals], float)
        inner = [k for k in range(len(c.states)) if c.states[k] not in ("q_o", "w_o")]
        i_qf = inner.index(c.states.index("q_f"))
        ko = c.outputs.index("output_torque")
        Co = c.C[ko, inner]
        Co_q = c.C[ko, c.states.index("q_o")]
        Co_w = c.C[ko, c.states.index("w_o")]
        Do_seal = c.D[ko, c.inputs.index("seal_torque")]
        true = np.array([jmod.true_seal(p, cal.joint) for cal in self.cals])  # sigma0 Tc b
        est = np.array([(cal.dahl_sigma0, cal.dahl_tc, cal.viscous_b) for cal in self.cals])
        limit = np.array([cal.duty_limit for cal in self.cals], float)
        slew = np.array([cal.duty_slew for cal in self.cals], float)
        a_v = math.exp(-2.0 * math.pi * fw.velocity_filter_hz * T)
        a_d = math.exp(-2.0 * math.pi * fw.torque_derivative_filter_hz * T)
        duty_per_rate = (jm.gear.ratio * jm.motor.torque_constant * jm.driver.duty_full_scale
                         / jm.driver.bus_voltage)
        g = fw.pi_kp + fw.pi_ki * T

        if hold_at is None:
            q = start_configuration(m)
            q_d = q.copy()
        else:
            q_d = np.asarray(hold_at, float).copy()
            q = assemble(m, q_d[lay.independent] + perturbation, q_d)
        qd = np.zeros(lay.n_w)
        angles = q[6:6 + nj].copy()
        xj = np.zeros((nj, len(inner)))
        for k, name in enumerate(inner):
            if c.states[name] in ("q_m", "q_f"):
                xj[:, k] = angles
        rates = np.zeros(nj)

        def encoder(a: np.ndarray) -> np.ndarray:
            if not options.quantise:
                return a.copy()
            step = 2.0 * np.pi / cpr
            return np.floor(a / step) * step

        enc_prev = encoder(angles)
        dahl_true = np.zeros(nj)
        seal_dahl_hat = np.zeros(nj)
        if options.linear_seal:
            # The linear seal is a spring about the operating point: released from a
            # perturbation, it starts deflected (the linear model's initial state).
            rest = q_d[6:6 + nj]
            dahl_true = true[:, 0] * (angles - rest)
            seal_dahl_hat = est[:, 0] * (enc_prev - encoder(rest))
        seal_true = dahl_true.copy()
        vel = np.zeros(nj)
        integ = np.zeros(nj)
        register = np.zeros(nj)
        sensed_prev: np.ndarray | None = None
        t_rate = np.zeros(nj)

        n_out = round(duration * p.controller.rate_hz) + 1
        out_q = np.empty((n_out, lay.n_all))
        out_qd = np.empty((n_out, lay.n_w))
        out_tau = np.empty((n_out, lay.n_r))
        out_T = np.zeros((n_out, nj))
        out_dev = np.zeros((n_out, nj))
        out_s = np.empty((n_out, nj))
        duty_peak = np.zeros(nj)
        limited = np.zeros(nj)
        for kk in range(n_out):
            t = kk / p.controller.rate_hz
            if hold_at is None:
                q_d_next, qud_d = traj(q_d, t, 1.0 / p.controller.rate_hz)
            else:
                q_d_next, qud_d = q_d, np.zeros(lay.n_w)
            tau, _ = ctrl(q, qd, q_d, qud_d, fd, kp, kd, p.weights, mode_v)
            tau = np.asarray(tau).ravel()
            out_q[kk], out_qd[kk], out_tau[kk] = q, qd, tau
            if kk == n_out - 1:
                out_s[kk] = ks * (xj[:, i_qf] - angles)
                out_T[kk] = Co @ xj.T + Co_q * angles + Co_w * rates + Do_seal * seal_true
                break
            cmd = tau[6:]
            torque_samples = np.empty((self.steps, nj))
            for s in range(self.steps):
                # Firmware: measure, estimate, control (the duty acts from the next period).
                sensed = ks * (xj[:, i_qf] - angles)
                if s == 0:
                    out_s[kk] = sensed
                meas = sensed
                if options.torque_noise:
                    meas = meas + jm.torque_sensor.noise_counts * adc_step * rng.standard_normal(nj)
                if options.quantise:
                    meas = np.round(meas / adc_step) * adc_step
                enc = encoder(angles)
                vel = a_v * vel + (1.0 - a_v) * (enc - enc_prev) / T
                if fw.seal_feedforward:
                    if options.linear_seal:
                        seal_dahl_hat = seal_dahl_hat + est[:, 0] * (enc - enc_prev)
                    else:
                        seal_dahl_hat = dahl_step(seal_dahl_hat, enc - enc_prev, est[:, 0],
                                                  est[:, 1])
                    seal_hat = seal_dahl_hat + est[:, 2] * vel
                else:
                    seal_hat = np.zeros(nj)
                enc_prev = enc
                if sensed_prev is not None:
                    t_rate = a_d * t_rate + (1.0 - a_d) * (meas - sensed_prev) / T
                sensed_prev = meas
                e = cmd + seal_hat - meas
                raw = (g * e + integ + fw.back_emf_feedforward * duty_per_rate * vel
                       - fw.torque_derivative * t_rate)
                new = raw
                if options.limits:
                    new = np.clip(raw, -limit, limit)
                    new = np.clip(new, register - slew, register + slew)
                held = new != raw
                integ = np.where(held, integ, integ + fw.pi_ki * T * e)
                limited += held
                # Plant over the period with the duty in the register.
                w_o = rates
                T_out = Co @ xj.T + Co_q * angles + Co_w * w_o + Do_seal * seal_true
                torque_samples[s] = T_out
                qn, qdn, xn, rn = self.step(q, qd, xj.ravel(), register, tau[:6], seal_true,
                                            fd, friction, T)
                duty_peak = np.maximum(duty_peak, np.abs(register))
                register = new
                q = np.asarray(qn).ravel()
                qd = np.asarray(qdn).ravel()
                xj = np.asarray(xn).reshape(nj, len(inner))
                rates = np.asarray(rn).ravel()
                new_angles = q[6:6 + nj]
                if options.linear_seal:
                    dahl_true = dahl_true + true[:, 0] * (new_angles - angles)
                else:
                    dahl_true = dahl_step(dahl_true, new_angles - angles, true[:, 0],
                                          true[:, 1])
                seal_true = dahl_true + true[:, 2] * rates
                angles = new_angles.copy()
            out_T[kk] = torque_samples.mean(axis=0)
            out_dev[kk] = np.max(np.abs(torque_samples - out_T[kk]), axis=0)
            q = assemble(m, q[lay.independent], q)
            angles = q[6:6 + nj].copy()
            q_d = np.asarray(q_d_next).ravel()
        return CoupledResult(np.arange(n_out) / p.controller.rate_hz, out_q, out_qd, out_tau,
                             out_T, out_dev, out_s, duty_peak,
                             limited / max(1, (n_out - 1) * self.steps))


# --------------------------------------------------------------------------- comparison


@dataclass
class Comparison:
    """A coupled run against the ideal-torque loop with the same gains."""

    label: str
    t: np.ndarray
    valve_difference_deg: np.ndarray  # q_v coupled - q_v ideal
    valve_error_deg: np.ndarray  # q_v_d - q_v of the coupled run
    torque_difference: np.ndarray  # (N, n_j) output torque (period mean) - ideal command
    ripple: np.ndarray  # (n_j,) max deviation from the period mean within a period
    duty_peak: np.ndarray
    limited_fraction: np.ndarray
    joints: tuple[str, ...]

    def oscillation(self, f_min_hz: float = 20.0) -> tuple[float, float, str]:
        """(amplitude N m, frequency Hz, joint) of the largest spectral line above f_min_hz of
        the torque difference over the second half of the run (Hann window, amplitude-
        corrected)."""
        n = len(self.t)
        x = self.torque_difference[n // 2:]
        dt = self.t[1] - self.t[0]
        win = np.hanning(len(x))
        spec = np.abs(np.fft.rfft((x - x.mean(axis=0)) * win[:, None], axis=0)) * 2 / win.sum()
        f = np.fft.rfftfreq(len(x), dt)
        spec[f < f_min_hz] = 0.0
        k, j = np.unravel_index(int(np.argmax(spec)), spec.shape)
        return float(spec[k, j]), float(f[k]), self.joints[j]


def compare(model: UVMSModel, kp: float, kd: float, fw: JointFirmware, duration: float,
            label: str, loop: CoupledClosedLoop | None = None,
            options: SimulationOptions = SimulationOptions(), mode: str = "cooperative"
            ) -> Comparison:
    from .closed_loop import ClosedLoop, ClosedLoopCase

    n = model.layout.n_w
    kp_, kd_ = np.full(n, float(kp)), np.full(n, float(kd))
    ideal = ClosedLoop(model).run(ClosedLoopCase("ideal", mode=mode, kp=kp_, kd=kd_,
                                                 duration=duration))
    loop = loop or CoupledClosedLoop(model)
    r = loop.run(kp_, kd_, fw, duration, options, mode=mode)
    p = model.params
    names = tuple(j.name for j in (*p.working.joints, *p.clamping.joints))
    return Comparison(label, r.t, np.rad2deg(r.q_v - ideal.q_v), np.rad2deg(ideal.q_v_d - r.q_v),
                      r.output_torque - ideal.tau_r[:, 6:], r.output_torque_max_dev.max(axis=0),
                      r.duty_peak, r.limited_fraction, names)


def format_comparison(c: Comparison) -> str:
    n = len(c.t)
    amp, f, j = c.oscillation()
    lines = [f"{c.label} ({c.t[-1]:g} s of the valve task)",
             f"  valve angle - ideal loop's: max {np.max(np.abs(c.valve_difference_deg)):.4f} deg"
             f", at the end {c.valve_difference_deg[-1]:+.4f} deg (valve error at the end "
             f"{c.valve_error_deg[-1]:.4f} deg)",
             f"  largest torque-difference line above 20 Hz (second half): {amp:.3g} N m at "
             f"{f:.1f} Hz ({j})",
             "  joint  max|T_out - tau_ideal|  first half  second half  ripple in period  "
             "max|duty|  limited"]
    for k, name in enumerate(c.joints):
        d = np.abs(c.torque_difference[:, k])
        lines.append(f"  {name:<5}  {d.max():10.4f} N m        {d[:n // 2].max():8.4f}  "
                     f"{d[n // 2:].max():11.4f}  {c.ripple[k]:12.4f} N m  {c.duty_peak[k]:9.0f}"
                     f"  {100 * c.limited_fraction[k]:6.2f} %")
    return "\n".join(lines)


def tracking_cost(model: UVMSModel, kp: float, kd_values: tuple[float, ...],
                  mode: str = "cooperative") -> list[tuple[float, float, float, float]]:
    """The whole valve turn with ideal torques for each K_D: (K_D, RMS and max valve error,
    max joint error W1..W3), degrees."""
    from .closed_loop import ClosedLoop, ClosedLoopCase

    n = model.layout.n_w
    loop = ClosedLoop(model)
    out = []
    for kd in kd_values:
        r = loop.run(ClosedLoopCase(f"K_D {kd:g}", mode=mode, kp=np.full(n, kp),
                                    kd=np.full(n, kd)))
        e = np.rad2deg(r.valve_error)
        ej = np.rad2deg(r.q_all_d[:, 6:6 + n] - r.q_all[:, 6:6 + n])
        out.append((kd, float(np.sqrt(np.mean(e**2))), float(np.max(np.abs(e))),
                    float(np.max(np.abs(ej)))))
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse

    from modeling.model import build_model
    from modeling.params import load_params

    from .coupled_analysis import PI_ONLY, Design

    ap = argparse.ArgumentParser(prog="python -m validation.coupled_simulation",
                                 description="Nonlinear valve task with the joint modules in "
                                             "the loop against the ideal-torque loop.")
    ap.add_argument("--params", default=None)
    ap.add_argument("--duration", type=float, default=3.0, help="seconds of the task (3)")
    ap.add_argument("--tracking", action="store_true",
                    help="also the 30 s ideal-torque runs at K_D 20 and 10 (what a K_D change "
                         "would cost; the file's design keeps K_D)")
    args = ap.parse_args(argv)
    params = load_params(args.params)
    model = build_model(params, check=False)
    loop = CoupledClosedLoop(model)
    default = Design("default", float(params.controller.kp[0]), float(params.controller.kd[0]))
    before = Design("before", default.kp, default.kd, PI_ONLY)
    for d, label in ((default, "the parameter file's design"),
                     (before, "PI 24/100 alone (before the torque-rate term)")):
        c = compare(model, d.kp, d.kd, d.joint_firmware(params), args.duration,
                    f"{label}: K_P {d.kp:g}, K_D {d.kd:g}", loop)
        print(format_comparison(c))
    if args.tracking:
        print("ideal torques, whole valve turn (cost of the outer gains):")
        for kd, rms, mx, mj in tracking_cost(model, default.kp, (default.kd, 10.0)):
            print(f"  K_P {default.kp:g}, K_D {kd:g}: valve error RMS {rms:.3f} deg, max "
                  f"{mx:.3f} deg; max joint error {mj:.3f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
