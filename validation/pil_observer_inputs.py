"""Which joint torques the disturbance observer would need in the PIL loop.

The Python observer (modeling/observer.py, every period, as validation.closed_loop runs it) is
evaluated offline on the plant trajectory of a PIL run (the true q_all and q_u_dot at t_k, the
thrusters' wrench that acted over [t_k-1, t_k)) with each candidate for the joint torques over
that period:

- ``delivered``: what the joint modules delivered to the links (the plant's joint torques);
- ``reported``: the modules' JointFeedback ``torque`` (the sensed torque less their seal
  estimate, 2.5 mN m quantisation: the firmware's observer input);
- ``commanded``: the JointTorqueCmd values;
- ``sensed``: the modules' torque-sensor reading.

The joint model puts the sensor before the seal (delivered = sensed - true seal, the sensor's
own damping term aside: firmware/joint/src/joint_sil.c), so the estimate with ``sensed`` carries
the whole seal torque, the one with ``reported`` the error of the modules' seal estimate (the
true seal drifts from the calibration: [joint_module.test_rig] true_seal_scale), and the one
with ``commanded`` also their torque-loop errors. The estimate error is
|f_hat_xy - f_d_xy| / |f_d_xy| (issue 12: within 10 %).

    .venv/bin/python -m validation.pil_observer_inputs [--duration S] [--mode MODE]
                                                      [--bandwidths BW ...] [--until S]
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from modeling.model import UVMSModel, nominal_friction
from modeling.observer import initial_state

from .closed_loop import ClosedLoop
from .pil import PIL_MODES, PilRun, run_pil, stderr_progress

INPUTS = ("delivered", "reported", "commanded", "sensed")
SETTLED = 2.0  # s: issue 12's "within 10 % in under 2 s"; errors are taken from here on


@dataclass
class InputError:
    name: str
    mean: float  # mean relative error of the X, Y estimate over t >= SETTLED
    max: float  # its maximum there
    rms_torque_error: float  # rms over joints and periods of (input - delivered), N m


def joint_inputs(run: PilRun) -> dict[str, np.ndarray]:
    """The candidate joint torques (N, 6) over [t_k, t_k+1) of a PIL run."""
    fw = run.firmware
    # Logged like the sensed torque: the mean over [t_k, t_k+1) (the vehicle has it at t_k+1).
    return {"delivered": run.result.tau_r[:, 6:], "reported": fw.feedback_torque,
            "commanded": fw.torque_cmd, "sensed": fw.sensed_torque}


def image_rates(model: UVMSModel, run: PilRun) -> np.ndarray:
    """q_u_dot (N, n_w) as the image has it at t_k: the JointFeedback rates the modules sent
    in period k - 1 (the independent joints are the first n_w modules, as in the firmware)."""
    fb = run.firmware.feedback_rate[:, :model.layout.n_w]
    return np.vstack([fb[:1], fb[:-1]])


def hold_index(model: UVMSModel, run: PilRun) -> int:
    """The first period whose estimate the firmware holds (firmware/README.md): the desired
    valve speed has been at or above 10 friction widths and falls below them again (set in
    that period, effective from the next); the run's length when it never does. The offline
    evaluations capture every 7th period from the run's start, the firmware from its ARM (a
    few periods earlier): a reproduction of its schedule, not bit for bit."""
    r = run.result
    thr = 10.0 * float(nominal_friction(model.params)[2])
    speed = np.abs(np.diff(r.q_v_d)) * model.params.controller.rate_hz
    fast = np.flatnonzero(speed >= thr)
    if fast.size == 0:
        return r.t.size
    slow = np.flatnonzero(speed[fast[0]:] < thr)
    return r.t.size if slow.size == 0 else int(fast[0] + slow[0] + 1)


def observer_estimate(model: UVMSModel, loop: ClosedLoop, run: PilRun, joints: np.ndarray,
                      bandwidth: float | None = None, every: int = 1,
                      rates: np.ndarray | None = None, hold: int | None = None) -> np.ndarray:
    """f_hat (N, 6) of the Python observer on the run's trajectory with ``joints``
    (``bandwidth`` 1/s, default the parameter file's ``bandwidth``). ``every`` > 1 is the
    firmware's sliced schedule (firmware/README.md): one evaluation every ``every`` periods
    with the mean efforts since the last one over dt = that many periods, its estimate used
    from ``every`` - 1 periods later. ``rates``: q_u_dot (N, n_w) instead of the plant's
    (``image_rates``). ``hold``: the estimate is held from this period on (``hold_index``)."""
    r = run.result
    qd = r.q_u_dot if rates is None else rates
    obs = loop.observer
    p = model.params
    bw = float(p.observer.bandwidth if bandwidth is None else bandwidth)
    friction = nominal_friction(p)
    dt = 1.0 / p.controller.rate_hz
    state = initial_state(model, qd[0])
    ns = state.size
    efforts = np.concatenate([r.tau_r[:, :6], joints], axis=1)
    est = np.zeros((r.t.size, 6))
    f_hat, pending, ready, last = np.zeros(6), np.zeros(6), 0, 0
    for k in range(1, r.t.size):
        if k % every == 0:
            tau = efforts[last:k].mean(axis=0)
            y = np.asarray(obs(r.q_all[k], qd[k], tau, state, (k - last) * dt, bw,
                               friction)).ravel()
            state, pending, ready, last = y[:ns], y[ns:ns + 6], k + every - 1, k
        if k >= ready and (hold is None or k < hold):
            f_hat = pending
        est[k] = f_hat
    return est


def relative_error(run: PilRun, f_hat: np.ndarray) -> np.ndarray:
    f_d = np.asarray(run.result.case.disturbance, float)[:2]
    return np.linalg.norm(f_hat[:, :2] - f_d, axis=1) / np.linalg.norm(f_d)


def input_errors(model: UVMSModel, loop: ClosedLoop, run: PilRun,
                 settled_after: float = SETTLED, bandwidth: float | None = None,
                 inputs: tuple[str, ...] = INPUTS, until: float = float("inf"),
                 every: int = 1, rates: np.ndarray | None = None,
                 hold: int | None = None) -> list[InputError]:
    """The estimate error with each of ``inputs``, over ``settled_after`` <= t < ``until``."""
    settled = (run.result.t >= settled_after) & (run.result.t < until)
    delivered = run.result.tau_r[:, 6:]
    out = []
    for name, joints in joint_inputs(run).items():
        if name not in inputs:
            continue
        est = observer_estimate(model, loop, run, joints, bandwidth, every, rates, hold)
        e = relative_error(run, est)[settled]
        rms = float(np.sqrt(np.mean((joints - delivered) ** 2)))
        out.append(InputError(name, float(e.mean()), float(e.max()), rms))
    return out


def main(argv: list[str] | None = None) -> int:
    from modeling import build_model, load_params

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--mode", choices=sorted(PIL_MODES), default="cooperative")
    ap.add_argument("--bandwidths", type=float, nargs="*", default=[],
                    help="also these observer bandwidths (1/s) besides the parameter file's two")
    ap.add_argument("--until", type=float, default=float("inf"),
                    help="errors over 2 s <= t < UNTIL (default: the whole run)")
    args = ap.parse_args(argv)
    model = build_model(load_params())
    loop = ClosedLoop(model)
    run = run_pil(model, loop, "disturbance", args.mode, args.duration,
                  compensation="observer", progress=stderr_progress("pil"))
    t = run.result.t
    fw_err = relative_error(run, run.result.f_d_hat)[(t >= SETTLED) & (t < args.until)]
    print(f"disturbance {args.mode} observer, {args.duration:g} s; errors over {SETTLED} s <= t "
          f"< {args.until:g} s")
    obs = model.params.observer
    print(f"  firmware estimate (telemetry, {obs.firmware_bandwidth:g} 1/s): mean "
          f"{fw_err.mean():.4f} max {fw_err.max():.4f}")
    for e in input_errors(model, loop, run, until=args.until):
        print(f"  Python observer on {e.name:9s}: mean {e.mean:.4f} max {e.max:.4f} "
              f"(input - delivered rms {e.rms_torque_error:.3f} N m)")
    fb = image_rates(model, run)
    rms = float(np.sqrt(np.mean((fb - run.result.q_u_dot) ** 2)))
    print(f"  JointFeedback rates - plant rates: rms {rms:.2e} rad/s")
    hold = hold_index(model, run)
    print(f"  sliced as the firmware: held from t = {run.result.t[min(hold, t.size - 1)]:.3f} s")
    for bw in dict.fromkeys([obs.firmware_bandwidth, obs.bandwidth, *args.bandwidths]):
        for rates, what in ((None, "plant rates"), (fb, "JointFeedback rates")):
            for e in input_errors(model, loop, run, bandwidth=bw, until=args.until, every=7,
                                  inputs=("delivered", "reported", "commanded"), rates=rates,
                                  hold=hold):
                print(f"  sliced, {bw:g} 1/s, {what:19s}, {e.name:9s}: mean {e.mean:.4f} "
                      f"max {e.max:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
