"""The CasADi Functions behind the FMUs' directional derivatives.

Forward-mode Jacobian-vector products (``casadi.jtimes``) of the model's own Functions, emitted
by the code generator like every other kernel (codegen/kernels.py, source "fmu"):

* ``plant_dynamics_jvp``: d(q_u_ddot, q_all_dot) along (d_q_all, d_q_u_dot, d_tau_r, d_f_d) of
  ``constrained_forward_dynamics`` (UVMSPlant: derivatives and outputs w.r.t. states and
  inputs);
* ``controller_jvp``: d(tau_r, u) along (d_q_all, d_q_u_dot, d_f_d) of
  ``cooperative_controller`` (UVMSController: outputs w.r.t. the measured inputs).
"""

from __future__ import annotations

import casadi as ca

from modeling.controller import build_controller_functions
from modeling.model import UVMSModel


def jvp_function(f: ca.Function, wrt: list[str], name: str) -> ca.Function:
    """f's inputs plus a seed ``d_<input>`` per input in ``wrt`` -> ``d_<output>`` for every
    output of f: the directional derivative J(x) . seed."""
    ins = f.sx_in()
    outs = f.call(ins)
    index = {f.name_in(i): i for i in range(f.n_in())}
    seeds = [ca.SX.sym(f"d_{w}", f.sparsity_in(index[w])) for w in wrt]
    x = ca.vertcat(*[ca.vec(ins[index[w]]) for w in wrt])
    v = ca.vertcat(*[ca.vec(s) for s in seeds])
    douts = [ca.reshape(ca.jtimes(ca.vec(o), x, v), o.shape) for o in outs]
    return ca.Function(name, [*ins, *seeds], douts,
                       [*(f.name_in(i) for i in range(f.n_in())), *(f"d_{w}" for w in wrt)],
                       [f"d_{f.name_out(i)}" for i in range(f.n_out())])


def fmu_functions(model: UVMSModel) -> dict[str, ca.Function]:
    ctrl = build_controller_functions(model)
    return {
        "plant_dynamics_jvp": jvp_function(model["constrained_forward_dynamics"],
                                           ["q_all", "q_u_dot", "tau_r", "f_d"],
                                           "plant_dynamics_jvp"),
        "controller_jvp": jvp_function(ctrl["cooperative_controller"],
                                       ["q_all", "q_u_dot", "f_d"], "controller_jvp"),
    }
