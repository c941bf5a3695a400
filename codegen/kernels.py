"""Which Functions become C, with which checks: the data-driven kernel list.

Adding a kernel is one line in ``KERNELS``. Each entry names a Function of the model
(``build_model(...).functions``), of the controller (``modeling.controller.
build_controller_functions(model)``) or of the FMUs' directional derivatives
(``codegen.fmu.derivatives.fmu_functions(model)``) and, optionally:

* ``singular``: matrices the Function inverts or factorises, each given as the name of a model
  (or controller) Function whose inputs are matched to the kernel's inputs by name, with its
  kind ("general" or "spd" for square matrices, "gram" for the tall F_W whose QR the
  controller uses). The kernel gets one extra output per matrix, ``rho_<name>`` in [0, 1]
  (``singularity_indicator``), and the C API returns UVMS_ERR_NEAR_SINGULAR when it is below
  UVMS_NEAR_SINGULAR_TOL;
* ``checks``: domain conditions on finite inputs, failing with UVMS_ERR_INVALID_INPUT;
* ``chunk_size``: instructions per emitted C function (see ``codegen.emitter.Chunk``).

The kernel Function is the original Function plus these indicator outputs, rebuilt with
CasADi's common-subexpression elimination (``cse``): the same math with fewer operations. The
tests compare the generated C with the original, unmodified Functions.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca

from modeling.linalg import gram_indicator
from modeling.model import UVMSModel
from modeling.observer import FIELD_DOCS as OBSERVER_FIELD_DOCS
from modeling.observer import XY_GRAM
from modeling.summary import joint_names


@dataclass(frozen=True)
class Check:
    """A domain condition on a finite input: ``in-><field>[index] <op> <value>`` for one element
    (``index``) or every element (``index`` None), membership in ``one_of``, or with
    ``max_ratio`` a spread limit over the whole field: max(field) <= max_ratio min(field)."""

    field: str
    op: str = ">"  # C comparison operator
    value: float = 0.0
    index: int | None = None
    one_of: tuple[float, ...] = ()
    max_ratio: float | None = None

    def describe(self, scalar: bool = False) -> str:
        """The condition in words; ``scalar``: the field is a single value (no "every entry")."""
        target = self.field if self.index is None else f"{self.field}[{self.index}]"
        if self.max_ratio is not None:
            return f"max({self.field}) <= {self.max_ratio:g} min({self.field})"
        if self.one_of:
            return f"{target} is one of {', '.join(f'{v:g}' for v in self.one_of)}"
        every = "every entry of " if self.index is None and not scalar else ""
        return f"{every}{target} {self.op} {self.value:g}"


@dataclass(frozen=True)
class Singular:
    """A matrix the kernel inverts or factorises: Function ``matrix`` of the model (or, with
    ``source`` "controller", of modeling.controller) evaluated at the kernel's inputs (matched
    by name; ``rename`` maps the matrix Function's input names to the kernel's)."""

    matrix: str
    kind: str = "general"  # "general" | "spd" | "gram"
    rename: tuple[tuple[str, str], ...] = ()
    source: str = "model"  # "model" | "controller" | "observer"


@dataclass(frozen=True)
class KernelSpec:
    name: str
    doc: str
    source: str = "model"  # "model" | "controller" | "fmu"
    singular: tuple[Singular, ...] = ()
    checks: tuple[Check, ...] = ()
    chunk_size: int | None = None  # instructions per emitted C function (None: CHUNK_SIZE)
    precisions: tuple[str, ...] = ("double", "float")  # which C backends get this kernel
    # Also emit the sliced API (<fn>_begin / <fn>_step per chunk / <fn>_finish): a caller can
    # spread one evaluation over several control periods (the vehicle firmware's observer).
    sliced: bool = False


# modeling.controller.MODES (cooperative, non-cooperative, vehicle compensation); a test
# checks that they agree.
CONTROLLER_MODES = (0.0, 1.0, 2.0)

G_V = Singular("G_v", "general")
M_HAT = Singular("M_hat", "spd")
# The weighted actuation map W_m^-1/2 F of the controller's mode (modeling.controller.F_W):
# its Householder QR gives the distribution, and rho_F_W >= UVMS_NEAR_SINGULAR_TOL bounds the
# float error of tau_r (docs/codegen.md, accuracy of the weighted distribution).
F_W = Singular("F_W", "gram", source="controller")
# Largest spread max(weights) / min(weights) the controller kernels accept (docs/codegen.md,
# accuracy of the weighted distribution). Near the task rho_F_W >= 0.69 / ratio (one cheap
# actuator that takes part dominates F_W), 7x above UVMS_NEAR_SINGULAR_TOL at this limit;
# and a cheap actuator that cannot take part (its row of F vanishes: C3 in the planar task)
# receives float rounding of F amplified by the ratio, which no conditioning indicator sees
# (1e-4 of the largest torque here, 1.4 at 1e8; tests/test_float_controller_accuracy.py).
MAX_WEIGHT_RATIO = 1e3
# Every kernel that takes the controller's weights and mode checks them the same way.
CONTROLLER_CHECKS = (Check("weights", ">", 0.0), Check("weights", max_ratio=MAX_WEIGHT_RATIO),
                     Check("mode", one_of=CONTROLLER_MODES))
FRICTION = (Check("valve_friction", ">=", 0.0, 0), Check("valve_friction", ">=", 0.0, 1),
            Check("valve_friction", ">", 0.0, 2))

KERNELS: tuple[KernelSpec, ...] = (
    KernelSpec("closure", "Closure residual g(q_all) (paper eq. 1): zero on a closed loop."),
    KernelSpec("constraint_jacobian", "Constraint Jacobian G = dg/dq_all (paper eq. 2)."),
    KernelSpec("Lambda", "Lambda: q_all_dot = Lambda q_u_dot (paper eq. 3); solves with G_v.",
               singular=(G_V,)),
    KernelSpec("Gamma", "Gamma: q_r_dot = Gamma q_u_dot, the 12 active rows of Lambda.",
               singular=(G_V,)),
    KernelSpec("J_f", "J_f: q_v_dot = J_f q_u_dot, the valve row of Lambda.", singular=(G_V,)),
    KernelSpec("J_b", "J_b: body twist nu = J_b q_u_dot (vehicle rows of F).", singular=(G_V,)),
    KernelSpec("F", "F: zeta = [nu; q_w_dot; q_c_dot] = F q_u_dot (actuated velocities).",
               singular=(G_V,)),
    KernelSpec("M_hat", "Constrained inertia M_hat = F^T M F (paper eq. 8).", singular=(G_V,)),
    KernelSpec("n_hat", "Constrained bias n_hat = F^T (M F_dot q_u_dot + C zeta + D zeta + g).",
               singular=(G_V,)),
    KernelSpec("constrained_forward_dynamics",
               "Constrained forward dynamics: q_u_ddot = M_hat^-1 (F^T tau_r + J_b^T f_d - "
               "J_f^T tau_valve - n_hat), and q_all_dot = Lambda q_u_dot.",
               singular=(G_V, M_HAT), checks=FRICTION),
    KernelSpec("trajectory_step",
               "One step of the desired trajectory (minimum actuated velocity, paper eq. 12-13 "
               "as corrected in modeling/controller.py): integrates q_all_d over dt at time t "
               "and gives the desired independent velocity q_u_dot_d.",
               source="controller", singular=(Singular("G_v", rename=(("q_all", "q_all_d"),)),),
               checks=(Check("dt", ">", 0.0),)),
    KernelSpec("cooperative_controller",
               "Cooperative controller (paper eq. 14-20, 24-25; modeling/controller.py): "
               "u = K_D e_dot + K_P e, tau_r = (F^T)^#_W u + tau_dis with disturbance "
               "compensation.",
               source="controller", singular=(G_V, F_W), checks=CONTROLLER_CHECKS,
               # Chunks of at most 600 instructions (3 for the default model): a few % more
               # instructions than one function, but a Cortex-M4F frame small enough that
               # newlib's sinf range reduction still fits 1 KiB (scripts/bench_codegen.py).
               chunk_size=600),
    # Disturbance observer (beyond the paper; modeling/observer.py, docs/observer.md): the
    # vehicle firmware runs the float kernel once per control period.
    KernelSpec("disturbance_observer",
               "Disturbance observer, one control period (modeling/observer.py): filtered "
               "generalised-momentum residual of the constrained dynamics, r_hat ~ J_b^T f_d, "
               "and the horizontal body force that explains it.",
               source="observer", singular=(G_V, Singular(XY_GRAM, "spd", source="observer")),
               checks=(Check("dt", ">", 0.0), Check("observer_bandwidth", ">", 0.0),
                       *FRICTION),
               # Its ~13 000 M4F instructions do not fit a control period next to the
               # controller: the firmware runs it sliced over several (firmware/README.md).
               sliced=True),
    # Directional derivatives of the FMUs (codegen/fmu/derivatives.py). The FMU layer checks
    # its variables' domains itself; the kernels check their inputs as the kernels they
    # differentiate do (tests/test_codegen.py compares the checks by input name). Double
    # only: the FMUs are double, and a float copy loses 1e-3 of the task max-norm of
    # d_q_u_ddot (the 1000 N m s/rad slope of the sticking valve friction amplifies
    # rounding), too much to verify to 1e-4.
    KernelSpec("plant_dynamics_jvp",
               "UVMSPlant directional derivative: d(q_u_ddot, q_all_dot) of "
               "constrained_forward_dynamics along (d_q_all, d_q_u_dot, d_tau_r, d_f_d).",
               source="fmu", singular=(G_V, M_HAT), checks=FRICTION, precisions=("double",)),
    KernelSpec("controller_jvp",
               "UVMSController directional derivative: d(tau_r, u) of cooperative_controller "
               "along (d_q_all, d_q_u_dot, d_f_d).", source="fmu", singular=(G_V, F_W),
               checks=CONTROLLER_CHECKS, precisions=("double",)),
)

# Field documentation by input/output name ({joints} etc. are filled from the model layout).
FIELD_DOCS: dict[str, str] = {
    "q_all": "all coordinates [{all}] (m, rad)",
    "q_all_d": "desired all coordinates [{all}] (m, rad)",
    "q_all_d_next": "desired all coordinates after the step [{all}] (m, rad)",
    "q_r": "active coordinates [{active}] (m, rad)",
    "q_u_dot": "independent joint rates [{independent}] (rad/s)",
    "q_u_dot_d": "desired independent joint rates [{independent}] (rad/s)",
    "q_u_ddot": "independent joint accelerations [{independent}] (rad/s^2)",
    "q_all_dot": "rates of all coordinates [{all}] (eta_dot: NED rates, rad/s)",
    "zeta": "[nu (body twist v, w), q_w_dot, q_c_dot] (m/s, rad/s)",
    "tau_r": "actuated forces [body wrench X Y Z K M N; joint torques {joints}] (N, N m)",
    "f_d": "external body wrench on the vehicle [X Y Z K M N] (N, N m)",
    "valve_friction": "valve friction [coulomb (N m), viscous (N m s/rad), smoothing speed "
                      "(rad/s, > 0)]",
    "closure": "g: [eta_w - eta (6, wrapped angles); eta_c* - [x y z psi] (4)] (m, rad)",
    "constraint_jacobian": "G = dg/dq_all, row-major [equation][coordinate]",
    "Lambda": "Lambda, row-major [coordinate of q_all][independent joint]",
    "Gamma": "Gamma, row-major [coordinate of q_r][independent joint]",
    "J_f": "J_f, the valve row: q_v_dot = J_f . q_u_dot",
    "J_b": "J_b, row-major [body twist component][independent joint]",
    "F": "F, row-major [component of zeta][independent joint]",
    "M_hat": "M_hat, row-major (kg m^2)",
    "n_hat": "n_hat (N m)",
    "t": "time since the start of the task (s)",
    "dt": "integration step (s, > 0)",
    "kp": "proportional gains K_P on [{independent}] (N m/rad)",
    "kd": "derivative gains K_D on [{independent}] (N m s/rad)",
    "weights": "diagonal of W: vehicle axes x y z phi theta psi, then joints {joints} (> 0, "
               f"max <= {MAX_WEIGHT_RATIO:g} min: the spread within which the float result "
               "stays within 1e-3 of double, docs/codegen.md)",
    "mode": "controller mode: 0 cooperative, 1 non-cooperative (vehicle thrust zero), "
            "2 vehicle-only disturbance compensation (UVMS_MODE_*)",
    "u": "joint-space command u = K_D e_dot + K_P e (N m)",
    "q_v_d": "desired valve angle (rad)",
    "d_q_all": "seed: direction in q_all [{all}]",
    "d_q_u_dot": "seed: direction in q_u_dot [{independent}]",
    "d_tau_r": "seed: direction in tau_r [X Y Z K M N; {joints}] (plant_dynamics_jvp); "
               "directional derivative of tau_r (controller_jvp)",
    "d_f_d": "seed: direction in f_d [X Y Z K M N]",
    "d_q_u_ddot": "directional derivative of q_u_ddot [{independent}]",
    "d_q_all_dot": "directional derivative of q_all_dot [{all}]",
    "d_u": "directional derivative of u [{independent}]",
    "rho_G_v": "singularity indicator of G_v, |det| / prod(row norms), in [0, 1]",
    "rho_M_hat": "singularity indicator of M_hat, det / prod(diagonal) if M_hat is positive "
                 "definite (leading minors > 0), else 0; in [0, 1]",
    "rho_F_W": "conditioning indicator of the weighted distribution: 3 / trace(C^-1), C the "
               "Gram matrix of the unit-normalised columns of F_W = W_m^-1/2 F over the "
               "actuators of the mode, in (0, 1]; cond_2 of the normalised F_W <= "
               "3 / sqrt(rho_F_W) (docs/codegen.md, accuracy of the weighted distribution)",
}


FIELD_DOCS.update(OBSERVER_FIELD_DOCS)


def field_doc(name: str, model: UVMSModel) -> str:
    names = joint_names(model)
    lay = model.layout
    fill = {
        "all": " ".join(names),
        "active": " ".join(names[i] for i in lay.active),
        "independent": " ".join(names[i] for i in lay.independent),
        "joints": " ".join(names[6:lay.n_r]),
    }
    return FIELD_DOCS.get(name, name).format(**fill)


def singularity_indicator(A: ca.SX, kind: str) -> ca.SX:
    """rho(A) in [0, 1]; 0 for a singular matrix, 1 for orthogonal rows (general), a diagonal
    SPD matrix (spd) or orthogonal columns (gram).

    general: |det A| / prod_i ||row_i||_2 (Hadamard's inequality gives rho <= 1; invariant under
    row scaling, so mixed units of the equations do not matter; for the row-normalised matrix
    rho / n^((n-1)/2) <= sigma_min <= rho^(1/n)).

    spd: det A / prod_i A_ii when every leading principal minor of A is positive (Sylvester's
    criterion: A is symmetric positive definite), else 0. Invariant under the symmetric scaling
    D A D that a change of units makes; in (0, 1] by Hadamard's inequality for SPD matrices. A
    symmetric matrix that is not positive definite (a broken parameter set) gives 0, also when
    its determinant is positive (e.g. two negative eigenvalues).

    gram: a tall m x n A of full column rank that the kernel factorises by Householder QR:
    n / trace(C^-1) with C = D A^T A D, the Gram matrix of the columns normalised to unit
    length, i.e. the harmonic mean of C's eigenvalues (modeling.linalg.gram_indicator), from
    the R of the same QR, so CSE shares the factorisation with the kernel. Invariant under
    column scaling; lambda_min(C) <= rho <= n lambda_min(C), so cond_2(A D) <= n / sqrt(rho).
    """
    if kind == "gram":
        if A.shape[0] <= A.shape[1]:
            raise ValueError(f"gram indicator of a {A.shape} matrix that is not tall")
        return gram_indicator(A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f"singularity indicator of a non-square {A.shape} matrix")
    if kind not in ("general", "spd"):
        raise ValueError(f"unknown matrix kind {kind!r}")
    scale = ca.SX(1)
    for i in range(n):
        scale = scale * (ca.norm_2(A[i, :]) if kind == "general" else A[i, i])
    if kind == "general":
        return ca.fabs(ca.det(A)) / scale
    positive_minors = ca.SX(1)
    for k in range(1, n + 1):
        positive_minors = ca.logic_and(positive_minors, ca.det(A[:k, :k]) > 0)
    return ca.if_else(positive_minors, ca.det(A) / scale, 0)


def _indicator_sources(spec: KernelSpec, model: UVMSModel) -> dict[str, dict[str, ca.Function]]:
    sources = {"model": model.functions}
    if any(s.source == "controller" for s in spec.singular):
        from modeling.controller import build_controller_functions  # 0.15 s, only when needed

        sources["controller"] = build_controller_functions(model)
    return sources


def kernel_function(spec: KernelSpec, f: ca.Function, model: UVMSModel,
                    source: Mapping[str, ca.Function] | None = None) -> ca.Function:
    """``f`` with the singularity indicators appended, rebuilt with CSE. ``source`` (the
    Functions the kernel comes from) is where indicators of ``Singular.source`` equal to the
    kernel's own source are looked up; the model and controller are built when needed."""
    ins = f.sx_in()
    outs = f.call(ins)
    names_out = list(f.name_out())
    by_name = {f.name_in(i): ins[i] for i in range(f.n_in())}
    sources = _indicator_sources(spec, model)
    if source is not None:
        sources[spec.source] = dict(source)
    for sing in spec.singular:
        if sing.matrix not in sources[sing.source]:
            raise ValueError(f"kernel {spec.name}: no {sing.source} Function {sing.matrix!r}")
        g = sources[sing.source][sing.matrix]
        rename = dict(sing.rename)
        try:
            args = [by_name[rename.get(g.name_in(i), g.name_in(i))] for i in range(g.n_in())]
        except KeyError as exc:
            raise ValueError(f"kernel {spec.name}: {sing.matrix} needs input {exc} which "
                             f"{spec.name} does not have") from None
        outs.append(singularity_indicator(g.call(args)[0], sing.kind))
        names_out.append(f"rho_{sing.matrix}")
    return ca.Function(f.name(), ins, outs, list(f.name_in()), names_out, {"cse": True})
