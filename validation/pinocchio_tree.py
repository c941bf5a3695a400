"""Pinocchio model of the UVMS kinematic tree, built from UVMSParams only.

Validation-only reference (DESIGN.md 4, rung 2): nothing here imports the CasADi expressions;
only the validated parameters (and, for the closed loop, the derived scene geometry) are read.

Tree: universe -> free-flyer (vehicle) -> W1 -> W2 -> ... and vehicle -> C1 -> C2 -> C3,
optionally plus a passive valve revolute joint hanging from the universe. Joint order is
working arm, clamping arm, valve, so pinocchio's velocity vector is
v = [nu (local [v; w]); q_w_dot; q_c_dot (; q_v_dot)] = zeta (; q_v_dot).

Placements follow ``modeling.kinematics.arm_chain``: joint 1 of an arm sits at the arm's
mount position, rotated by mount_rpy then its own origin_rpy; joint i > 1 sits at the end of
link i-1 (link_length * link_direction in the frame of joint i-1), rotated by origin_rpy; each
joint turns about its ``axis`` (in its own frame); the tool frame sits at the end of the last
link, rotated by tool_rpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin

from modeling.params import Arm, Joint, UVMSParams

from .rotations import euler_rate_matrix, rpy_matrix

InertiaKind = Literal["rigid", "buoyancy"]


# --------------------------------------------------------------------------- numpy helpers


def eta_dot(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Fossen's kinematics eta_dot = J(eta) nu (NED position rate, Euler angle rates)."""
    R = rpy_matrix(eta[3:6])
    return np.concatenate([R @ nu[0:3], euler_rate_matrix(eta[3:6]) @ nu[3:6]])


def q_r_dot(q_r: np.ndarray, zeta: np.ndarray) -> np.ndarray:
    """Coordinate rates [eta_dot; joint rates] from the generalized velocity zeta."""
    return np.concatenate([eta_dot(q_r[0:6], zeta[0:6]), zeta[6:]])


def eta_to_xyzquat(eta: np.ndarray) -> np.ndarray:
    """Pinocchio free-flyer configuration [x y z qx qy qz qw] of the Euler pose eta."""
    quat = pin.Quaternion(rpy_matrix(np.asarray(eta[3:6], dtype=float)))
    quat.normalize()
    return np.concatenate([np.asarray(eta[0:3], dtype=float), quat.coeffs()])


def q_r_to_pin(q_r: np.ndarray) -> np.ndarray:
    """q_r = [eta, q_w, q_c] (or q_all with q_v appended) -> pinocchio q (xyz + quaternion)."""
    q_r = np.asarray(q_r, dtype=float)
    return np.concatenate([eta_to_xyzquat(q_r[0:6]), q_r[6:]])


# --------------------------------------------------------------------------- the tree


@dataclass
class UVMSTree:
    """A pinocchio model of the UVMS and the indices a caller needs."""

    model: pin.Model
    data: pin.Data
    vehicle_joint: int
    link_joints: list[int]  # pinocchio joint ids of W1.., C1.. (model order)
    link_params: list[Joint]  # matching parameter records
    working_tool_frame: int
    clamp_tool_frame: int
    valve_joint: int | None = None
    valve_grip_frame: int | None = None
    pipe_frame: int | None = None
    names: list[str] = field(default_factory=list)

    @property
    def nv(self) -> int:
        return int(self.model.nv)


def _link_inertia(jp: Joint, kind: InertiaKind, rho: float) -> pin.Inertia:
    if kind == "rigid":
        return pin.Inertia(jp.link_mass, np.asarray(jp.link_com, float),
                           np.asarray(jp.link_inertia, float))
    m = rho * jp.link_displaced_volume
    return pin.Inertia(m, np.asarray(jp.link_center_of_buoyancy, float), np.zeros((3, 3)))


def _add_arm(model: pin.Model, parent: int, arm: Arm, kind: InertiaKind, rho: float
             ) -> tuple[list[int], int]:
    """Append one arm below ``parent``; returns its joint ids and the tool frame id."""
    ids: list[int] = []
    R_off = rpy_matrix(arm.mount_rpy)
    p_off = np.asarray(arm.mount_position, dtype=float)
    for jp in arm.joints:
        placement = pin.SE3(R_off @ rpy_matrix(jp.origin_rpy), p_off)
        jid = model.addJoint(parent, pin.JointModelRevoluteUnaligned(np.asarray(jp.axis, float)),
                             placement, jp.name)
        model.appendBodyToJoint(jid, _link_inertia(jp, kind, rho), pin.SE3.Identity())
        model.addFrame(pin.Frame(f"{jp.name}_body", jid, pin.SE3.Identity(),
                                 pin.FrameType.BODY))
        ids.append(jid)
        parent = jid
        R_off = np.eye(3)
        p_off = np.asarray(jp.link_vector, dtype=float)
    tool = pin.Frame(f"{arm.name}_tool", parent, pin.SE3(rpy_matrix(arm.tool_rpy), p_off),
                     pin.FrameType.OP_FRAME)
    return ids, model.addFrame(tool)


def build_tree(params: UVMSParams, *, kind: InertiaKind = "rigid",
               valve_centre: np.ndarray | None = None,
               valve_base_rotation: np.ndarray | None = None,
               clamp_rotation: np.ndarray | None = None) -> UVMSTree:
    """Build the tree.

    kind="rigid": bodies carry the link/vehicle mass, CoM and inertia (about the CoM, in the
    joint frame). kind="buoyancy": bodies are point masses rho*V at the centres of buoyancy,
    so minus the generalized gravity of this tree is the generalized buoyancy force.

    With ``valve_centre`` and ``valve_base_rotation`` (the scene, R_OV at q_v = 0) a massless
    valve revolute joint about the stem (z of R_OV) is added under the universe, with a frame
    at the rim grip ({E} pose in the rotating valve frame); with ``clamp_rotation`` a fixed
    pipe frame at the origin of {O} is added for the clamp weld.
    """
    rho = params.water_density
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, params.gravity])  # NED: gravity along +z
    ve = params.vehicle
    vid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "vehicle")
    if kind == "rigid":
        inertia = pin.Inertia(ve.mass, np.asarray(ve.center_of_gravity, float),
                              np.asarray(ve.inertia, float))
    else:
        inertia = pin.Inertia(rho * ve.displaced_volume,
                              np.asarray(ve.center_of_buoyancy, float), np.zeros((3, 3)))
    model.appendBodyToJoint(vid, inertia, pin.SE3.Identity())
    model.addFrame(pin.Frame("vehicle_body", vid, pin.SE3.Identity(), pin.FrameType.BODY))
    w_ids, w_tool = _add_arm(model, vid, params.working, kind, rho)
    c_ids, c_tool = _add_arm(model, vid, params.clamping, kind, rho)
    tree = UVMSTree(model=model, data=model.createData(), vehicle_joint=vid,
                    link_joints=[*w_ids, *c_ids],
                    link_params=[*params.working.joints, *params.clamping.joints],
                    working_tool_frame=w_tool, clamp_tool_frame=c_tool)
    if valve_centre is not None and valve_base_rotation is not None:
        # Massless: no body is appended, so the joint's subtree inertia is exactly zero.
        vj = model.addJoint(0, pin.JointModelRZ(),
                            pin.SE3(np.asarray(valve_base_rotation, float),
                                    np.asarray(valve_centre, float)), "valve")
        grip = pin.SE3(rpy_matrix(params.valve.grip_rpy),
                       np.array([params.valve.wheel_radius, 0.0, 0.0]))
        tree.valve_joint = vj
        tree.valve_grip_frame = model.addFrame(
            pin.Frame("valve_grip", vj, grip, pin.FrameType.OP_FRAME))
    if clamp_rotation is not None:
        tree.pipe_frame = model.addFrame(
            pin.Frame("pipe_grip", 0, pin.SE3(np.asarray(clamp_rotation, float), np.zeros(3)),
                      pin.FrameType.OP_FRAME))
    tree.data = model.createData()
    tree.names = [str(n) for n in model.names]
    return tree


def mass_matrix(tree: UVMSTree, q: np.ndarray) -> np.ndarray:
    """Full symmetric CRBA mass matrix (pinocchio fills the upper triangle only)."""
    M = np.array(pin.crba(tree.model, tree.data, q))
    return np.triu(M) + np.triu(M, 1).T
