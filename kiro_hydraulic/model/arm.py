"""KIRO arm kinematics and rigid-body dynamics (paper Table A1), built as a Pinocchio model.

Frames: the base frame ``base_link`` is DH frame 0 of Table A1 (z up, gravity along −z); joint i
rotates about z of modified-DH (Craig) frame i; ``tool0`` sits ``tool_d`` along z of frame 6.
Units are SI (m, rad, kg, N, N·m) everywhere in this module.

The model is built directly from the DH table: the placement of joint i in its parent is
``RotX(α_{i−1}) · TransX(a_{i−1}) · TransZ(d_i)`` (the ``RotZ(θ_i)`` factor is the joint motion
itself; it commutes with ``TransZ(d_i)``). :func:`urdf_from_dh` writes the same chain as a URDF
for RViz/Foxglove users; a test loads that URDF back and checks it gives the same model.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pinocchio as pin

from kiro_hydraulic.model.joints import JOINT_NAMES, N_JOINTS  # also imported from here (nodes, tests)

LINK_NAMES = ("base_link",) + tuple(f"link_{i}" for i in range(1, N_JOINTS + 1))
TOOL_FRAME = "tool0"
_LOWER = np.tril_indices(N_JOINTS, -1)


@dataclass(frozen=True)
class ArmParams:
    """Geometry and inertia of the arm, SI units.

    dh_alpha, dh_a, dh_d: modified DH columns α_{i−1} [rad], a_{i−1} [m], d_i [m] for joints 1..6.
    tool_d: tool offset along z6 [m]. mass [kg], com [m] (in link frame), inertia [kg·m²]
    (3×3 about the COM, link axes), armature [kg·m²] (reflected actuator inertia at each joint).
    """

    dh_alpha: np.ndarray
    dh_a: np.ndarray
    dh_d: np.ndarray
    dh_theta_offset: np.ndarray
    tool_d: float
    gravity: np.ndarray
    mass: np.ndarray
    com: np.ndarray  # (6, 3)
    inertia: np.ndarray  # (6, 3, 3)
    armature: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def from_config(cls, cfg) -> ArmParams:
        """Build from a validated :class:`kiro_hydraulic.config.Config` (paper mm/deg → SI)."""
        inertia = np.zeros((N_JOINTS, 3, 3))
        flat = np.asarray(cfg["robot.link_inertia_kgm2"], dtype=float).reshape(N_JOINTS, 6)
        for i, (ixx, iyy, izz, ixy, ixz, iyz) in enumerate(flat):
            inertia[i] = [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]
        return cls(
            dh_alpha=np.deg2rad(cfg["robot.dh_alpha_deg"]),
            dh_a=np.asarray(cfg["robot.dh_a_mm"]) * 1e-3,
            dh_d=np.asarray(cfg["robot.dh_d_mm"]) * 1e-3,
            dh_theta_offset=np.deg2rad(cfg["robot.dh_theta_offset_deg"]),
            tool_d=float(cfg["robot.tool_d_mm"]) * 1e-3,
            gravity=np.asarray(cfg["robot.gravity_m_s2"], dtype=float),
            mass=np.asarray(cfg["robot.link_mass_kg"], dtype=float),
            com=np.asarray(cfg["robot.link_com_m"], dtype=float).reshape(N_JOINTS, 3),
            inertia=inertia,
            armature=np.asarray(cfg["robot.armature_kgm2"], dtype=float),
            lower=np.deg2rad(cfg["robot.joint_lower_deg"]),
            upper=np.deg2rad(cfg["robot.joint_upper_deg"]),
        )


def dh_transform(alpha: float, a: float, d: float, theta: float) -> np.ndarray:
    """Modified-DH homogeneous transform T_i^{i−1} (Craig), docs/equations.md §1."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array(
        [
            [ct, -st, 0.0, a],
            [st * ca, ct * ca, -sa, -sa * d],
            [st * sa, ct * sa, ca, ca * d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def joint_placements(p: ArmParams) -> list[pin.SE3]:
    """Placement of each joint frame in its parent at q = 0 (including a fixed θ offset)."""
    out = []
    for i in range(N_JOINTS):
        out.append(pin.SE3(dh_transform(p.dh_alpha[i], p.dh_a[i], p.dh_d[i], p.dh_theta_offset[i])))
    return out


def build_model(p: ArmParams) -> pin.Model:
    """Pinocchio model of the arm: six revolute-z joints, link inertias, the tool frame."""
    model = pin.Model()
    model.name = "kiro"
    model.gravity = pin.Motion(p.gravity, np.zeros(3))
    parent = 0
    for i, placement in enumerate(joint_placements(p)):
        jid = model.addJoint(
            parent,
            pin.JointModelRZ(),
            placement,
            JOINT_NAMES[i],
            max_effort=np.array([1e6]),
            max_velocity=np.array([10.0]),
            min_config=np.array([p.lower[i]]),
            max_config=np.array([p.upper[i]]),
        )
        model.appendBodyToJoint(jid, pin.Inertia(p.mass[i], p.com[i], p.inertia[i]), pin.SE3.Identity())
        joint_frame = model.addJointFrame(jid, -1)
        model.addBodyFrame(LINK_NAMES[i + 1], jid, pin.SE3.Identity(), joint_frame)
        parent = jid
    model.armature = np.asarray(p.armature, dtype=float).copy()
    tool = pin.SE3(np.eye(3), np.array([0.0, 0.0, p.tool_d]))
    model.addFrame(pin.Frame(TOOL_FRAME, parent, model.getFrameId(LINK_NAMES[-1]), tool, pin.FrameType.OP_FRAME))
    return model


class KiroArm:
    """Kinematics and dynamics of the KIRO arm (SI units, base frame = DH frame 0).

    All methods take joint angles ``q`` [rad] and velocities ``v`` [rad/s] as length-6 arrays.
    The wrench convention follows eq. (1): ``f_ext`` is the force [N] (and moment [N·m]) the tool
    exerts on the environment, expressed in the base frame at the tool point; it loads the joints
    as ``τ_ext = Jᵀ f_ext``.
    """

    def __init__(self, params: ArmParams):
        self.params = params
        self.model = build_model(params)
        self.data = self.model.createData()
        self.tool_id = self.model.getFrameId(TOOL_FRAME)

    @classmethod
    def from_config(cls, cfg) -> KiroArm:
        return cls(ArmParams.from_config(cfg))

    @cached_property
    def arrays(self) -> tuple[np.ndarray, ...]:
        """This model packed for the compiled kernels, ``(Rp, pp, mass, com, inertia, armature, gravity, tool)``
        (:func:`kiro_hydraulic.model.rigid_body.rigid_body_arrays`): built once per arm, and shared by everything
        that steps it (plant, inner loop, outer loop, IK). Treat as read-only."""
        from kiro_hydraulic.model import rigid_body as rb  # numba's import is paid only by who compiles

        return rb.rigid_body_arrays(self.model, self.tool_id)

    @property
    def kinematic_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Rp, pp, tool)`` of :attr:`arrays`: what forward kinematics needs (``rigid_body.kinematics``)."""
        Rp, pp, *_, tool = self.arrays
        return Rp, pp, tool

    # --- kinematics -------------------------------------------------------------------------
    def tool_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Tool position [m] and rotation matrix in the base frame."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        oMf = self.data.oMf[self.tool_id]
        return oMf.translation.copy(), oMf.rotation.copy()

    def jacobian(self, q) -> np.ndarray:
        """6×6 geometric Jacobian of the tool point, rows (v_x, v_y, v_z, ω_x, ω_y, ω_z), base axes."""
        q = np.asarray(q, dtype=float)
        return pin.computeFrameJacobian(self.model, self.data, q, self.tool_id, pin.LOCAL_WORLD_ALIGNED)

    def tool_velocity(self, q, v) -> np.ndarray:
        """Tool twist (linear [m/s], angular [rad/s]) in base axes."""
        return self.jacobian(q) @ np.asarray(v, dtype=float)

    # --- dynamics ---------------------------------------------------------------------------
    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia M(q) [kg·m²] including the armature, symmetric."""
        M = pin.crba(self.model, self.data, np.asarray(q, dtype=float)).copy()
        M[_LOWER] = M.T[_LOWER]  # crba fills the upper triangle
        return M

    def coriolis(self, q, v) -> np.ndarray:
        """Coriolis/centrifugal matrix C(q, v) with Ṁ − 2C skew (Pinocchio's choice)."""
        return pin.computeCoriolisMatrix(self.model, self.data, np.asarray(q, float), np.asarray(v, float)).copy()

    def gravity(self, q) -> np.ndarray:
        """Gravity torque G(q) [N·m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float)).copy()

    def nonlinear_effects(self, q, v) -> np.ndarray:
        """C(q, v) v + G(q) [N·m]."""
        return pin.nonLinearEffects(self.model, self.data, np.asarray(q, float), np.asarray(v, float)).copy()

    def forward_dynamics(self, q, v, tau, f_ext=None) -> np.ndarray:
        """Joint accelerations [rad/s²] from eq. (1) with Δ = 0: M q̈ = τ − C v − G − Jᵀ f_ext."""
        tau = np.asarray(tau, dtype=float)
        if f_ext is not None:
            tau = tau - self.jacobian(q).T @ np.asarray(f_ext, dtype=float)
        return pin.aba(self.model, self.data, np.asarray(q, float), np.asarray(v, float), tau).copy()

    # --- inverse kinematics -----------------------------------------------------------------
    def inverse_kinematics(self, p_target, R_target, q_guess, tol=1e-10, max_iter=200) -> np.ndarray:
        """Joint angles placing the tool at ``p_target`` [m] with rotation ``R_target``.

        Damped Newton on the 6-D pose error (position, log3 of the rotation error in base axes).
        Raises ``RuntimeError`` if it does not converge to ``tol`` (position [m], rotation [rad]).
        """
        q = np.asarray(q_guess, dtype=float).copy()
        for _ in range(max_iter):
            p, R = self.tool_pose(q)
            err = np.concatenate([p_target - p, pin.log3(R_target @ R.T)])
            if np.linalg.norm(err) < tol:
                return q
            J = self.jacobian(q)
            q += np.linalg.solve(J.T @ J + 1e-9 * np.eye(N_JOINTS), J.T @ err)
        raise RuntimeError(f"inverse kinematics did not converge (residual {np.linalg.norm(err):.3e})")


def urdf_from_dh(p: ArmParams) -> str:
    """URDF text of the same chain (joint origins from the DH table, inertials, tool0 fixed frame)."""

    def origin(T: np.ndarray) -> str:
        rpy = pin.rpy.matrixToRpy(T[:3, :3])
        xyz = " ".join(f"{v:.9g}" for v in T[:3, 3])
        return f'<origin xyz="{xyz}" rpy="{" ".join(f"{v:.12g}" for v in rpy)}"/>'

    lines = ['<?xml version="1.0"?>', '<robot name="kiro">', '  <link name="base_link"/>']
    for i, placement in enumerate(joint_placements(p)):
        I = p.inertia[i]
        lines += [
            f'  <link name="{LINK_NAMES[i + 1]}">',
            "    <inertial>",
            f'      <origin xyz="{" ".join(f"{v:.9g}" for v in p.com[i])}" rpy="0 0 0"/>',
            f'      <mass value="{p.mass[i]:.9g}"/>',
            f'      <inertia ixx="{I[0, 0]:.9g}" ixy="{I[0, 1]:.9g}" ixz="{I[0, 2]:.9g}" '
            f'iyy="{I[1, 1]:.9g}" iyz="{I[1, 2]:.9g}" izz="{I[2, 2]:.9g}"/>',
            "    </inertial>",
            "  </link>",
            f'  <joint name="{JOINT_NAMES[i]}" type="revolute">',
            f'    <parent link="{LINK_NAMES[i]}"/>',
            f'    <child link="{LINK_NAMES[i + 1]}"/>',
            f"    {origin(placement.homogeneous)}",
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{p.lower[i]:.9g}" upper="{p.upper[i]:.9g}" effort="1e6" velocity="10"/>',
            "  </joint>",
        ]
    lines += [
        f'  <link name="{TOOL_FRAME}"/>',
        '  <joint name="tool_joint" type="fixed">',
        f'    <parent link="{LINK_NAMES[-1]}"/>',
        f'    <child link="{TOOL_FRAME}"/>',
        f'    <origin xyz="0 0 {p.tool_d:.9g}" rpy="0 0 0"/>',
        "  </joint>",
        "</robot>",
    ]
    return "\n".join(lines) + "\n"
