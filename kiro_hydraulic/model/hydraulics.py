"""Electro-hydraulic actuators of the KIRO arm: five cylinders and one rotary actuator (eq. 4–8).

Joints 1–5 are driven by differential cylinders mounted as a triangle: the cylinder length is
``L_i(q_i) = sqrt(a_i² + b_i² − 2 a_i b_i cos(q_i + φ_i))`` and the stroke coordinate is
``x_ai = L_i(q_i) − L_i(q_lower,i)`` so the cylinder is fully retracted at the lower joint limit.
Joint 6 is a rotary actuator with ``x_a6 = q_6 − q_lower,6``. ``J_a = diag(∂x_ai/∂q_i)``.

Pressures are gauge pressures in Pa; flows in m³/s; chamber 1 is the cap (head) side, chamber 2
the rod side; ``Q1`` flows into chamber 1 and ``Q2`` out of chamber 2 (docs/equations.md §2):

    Ṗ1 = β / V1 · ( Q1 − A1 ẋ_a − C_leak (P1 − P2))
    Ṗ2 = β / V2 · (−Q2 + A2 ẋ_a + C_leak (P1 − P2))

Cavitation: an absolute-vacuum floor (gauge ``P_VAPOUR``) stops a chamber pressure falling further;
port relief valves (``hydraulics.relief_pressure_pa``) stop it rising further (here in the derivative;
the plant's integrator also clamps its state at both, model/plant.py). The paper's scenarios reach
neither; valves closing on a moving arm (a realtime watchdog trip) reach both (without them: −15.6
and +305 bar).

The functions here are numba-compiled (they are called in the plant's inner loop) but take and
return plain numpy arrays, so tests and the controller call them from Python too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

N_ACT = 6
N_CYL = 5
P_VAPOUR = -0.95e5  # Pa gauge: ~5 kPa absolute, where the oil column cavitates


@dataclass(frozen=True)
class HydraulicParams:
    """Per-actuator arrays (length 6; the rotary actuator is index 5) and shared scalars, SI."""

    A1: np.ndarray  # cap-side area [m²] (rotary: displacement [m³/rad])
    A2: np.ndarray  # rod-side area [m²] (rotary: displacement [m³/rad])
    stroke: np.ndarray  # stroke [m] (rotary: angular range [rad])
    mount_a: np.ndarray  # [m], 0 for the rotary actuator
    mount_b: np.ndarray  # [m]
    mount_phi: np.ndarray  # [rad]
    L_min: np.ndarray  # cylinder length at the lower joint limit [m] (rotary: 0)
    q_lower: np.ndarray  # [rad]
    V01: np.ndarray  # dead volumes [m³]
    V02: np.ndarray
    C_leak: np.ndarray  # [m³/(s·Pa)]
    viscous: np.ndarray  # [N·s/m | N·m·s/rad]
    K_v: np.ndarray  # [m/V]
    u_max: float  # [V]
    beta: float  # [Pa]
    k_orifice: float  # C_d ω sqrt(2/ρ) [m²/sqrt(Pa·kg/m³)·...]: Q = k x_v sqrt(ΔP)
    P_s: float
    P_t: float
    P_relief: float  # port relief valves: the highest chamber pressure [Pa]
    stop_k: float  # cylinder end stops [N/m]
    stop_c: float  # [N·s/m]
    rot_stop_k: float  # rotary actuator end stops [N·m/rad]
    rot_stop_c: float  # [N·m·s/rad]

    @classmethod
    def from_config(cls, cfg) -> HydraulicParams:
        bore = np.asarray(cfg["hydraulics.cylinder_bore_mm"]) * 1e-3
        rod = np.asarray(cfg["hydraulics.cylinder_rod_mm"]) * 1e-3
        A_r = float(cfg["hydraulics.rotary_displacement_m3_per_rad"])
        q_lower = np.deg2rad(cfg["robot.joint_lower_deg"])
        q_upper = np.deg2rad(cfg["robot.joint_upper_deg"])
        a = np.append(np.asarray(cfg["hydraulics.mount_a_mm"]) * 1e-3, 0.0)
        b = np.append(np.asarray(cfg["hydraulics.mount_b_mm"]) * 1e-3, 0.0)
        phi = np.append(np.deg2rad(cfg["hydraulics.mount_phi_deg"]), 0.0)
        L_min = np.zeros(N_ACT)
        L_min[:N_CYL] = _triangle(a[:N_CYL], b[:N_CYL], q_lower[:N_CYL] + phi[:N_CYL])
        stroke = np.append(np.asarray(cfg["hydraulics.cylinder_stroke_mm"]) * 1e-3, q_upper[5] - q_lower[5])
        rho = float(cfg["hydraulics.oil_density_kg_m3"])
        return cls(
            A1=np.append(np.pi / 4 * bore**2, A_r),
            A2=np.append(np.pi / 4 * (bore**2 - rod**2), A_r),
            stroke=stroke,
            mount_a=a,
            mount_b=b,
            mount_phi=phi,
            L_min=L_min,
            q_lower=q_lower,
            V01=np.asarray(cfg["hydraulics.dead_volume_a_m3"], dtype=float),
            V02=np.asarray(cfg["hydraulics.dead_volume_b_m3"], dtype=float),
            C_leak=np.asarray(cfg["hydraulics.leakage_m3_per_s_pa"], dtype=float),
            viscous=np.asarray(cfg["hydraulics.viscous_friction"], dtype=float),
            K_v=np.asarray(cfg["hydraulics.valve_gain_m_per_v"], dtype=float),
            u_max=float(cfg["hydraulics.valve_voltage_limit_v"]),
            beta=float(cfg["hydraulics.bulk_modulus_pa"]),
            k_orifice=float(cfg["hydraulics.discharge_coefficient"])
            * float(cfg["hydraulics.orifice_area_gradient_m"])
            * np.sqrt(2.0 / rho),
            P_s=float(cfg["hydraulics.supply_pressure_pa"]),
            P_t=float(cfg["hydraulics.tank_pressure_pa"]),
            P_relief=float(cfg["hydraulics.relief_pressure_pa"]),
            stop_k=float(cfg["hydraulics.end_stop_stiffness"]),
            stop_c=float(cfg["hydraulics.end_stop_damping"]),
            rot_stop_k=float(cfg["hydraulics.rotary_end_stop_stiffness"]),
            rot_stop_c=float(cfg["hydraulics.rotary_end_stop_damping"]),
        )

    def geometry(self) -> np.ndarray:
        """(6, 6) array [a, b, φ, L_min, q_lower, stroke] for the compiled kernels."""
        return np.ascontiguousarray(
            np.stack([self.mount_a, self.mount_b, self.mount_phi, self.L_min, self.q_lower, self.stroke])
        )

    def chamber(self) -> np.ndarray:
        """(7, 6) array [A1, A2, V01, V02, C_leak, viscous, K_v] for the compiled kernels."""
        return np.ascontiguousarray(
            np.stack([self.A1, self.A2, self.V01, self.V02, self.C_leak, self.viscous, self.K_v])
        )

    def scalars(self) -> np.ndarray:
        """[u_max, β, k_orifice, P_s, P_t, stop_k, stop_c, rot_stop_k, rot_stop_c, P_relief] for the compiled
        kernels."""
        return np.array([self.u_max, self.beta, self.k_orifice, self.P_s, self.P_t, self.stop_k, self.stop_c,
                         self.rot_stop_k, self.rot_stop_c, self.P_relief])


def _triangle(a, b, theta):
    return np.sqrt(a * a + b * b - 2.0 * a * b * np.cos(theta))


@njit(cache=True)
def actuator_position(q, geom):
    """Stroke ``x_a`` [m | rad] and ``J_a = ∂x_a/∂q`` [m/rad | 1] of the six actuators."""
    xa = np.empty(N_ACT)
    ja = np.empty(N_ACT)
    for i in range(N_CYL):
        a, b, phi, L_min = geom[0, i], geom[1, i], geom[2, i], geom[3, i]
        th = q[i] + phi
        L = np.sqrt(a * a + b * b - 2.0 * a * b * np.cos(th))
        xa[i] = L - L_min
        ja[i] = a * b * np.sin(th) / L
    xa[5] = q[5] - geom[4, 5]
    ja[5] = 1.0
    return xa, ja


@njit(cache=True)
def valve_flows(u, p1, p2, chamber, scal):
    """Orifice flows (eq. 7–8) for valve commands ``u`` [V], saturated at ±u_max.

    Returns ``(Q1, Q2)`` [m³/s]: Q1 into chamber 1, Q2 out of chamber 2. Square-root arguments
    are clipped at 0 (no reverse flow through a metering edge).
    """
    u_max, k, P_s, P_t = scal[0], scal[2], scal[3], scal[4]
    q1 = np.empty(N_ACT)
    q2 = np.empty(N_ACT)
    for i in range(N_ACT):
        xv = chamber[6, i] * min(max(u[i], -u_max), u_max)
        if xv > 0.0:
            q1[i] = k * xv * np.sqrt(max(P_s - p1[i], 0.0))
            q2[i] = k * xv * np.sqrt(max(p2[i] - P_t, 0.0))
        else:
            q1[i] = k * xv * np.sqrt(max(p1[i] - P_t, 0.0))
            q2[i] = k * xv * np.sqrt(max(P_s - p2[i], 0.0))
    return q1, q2


@njit(cache=True)
def chamber_volumes(xa, geom, chamber):
    """Chamber volumes V1 = V01 + A1 x_a, V2 = V02 + A2 (stroke − x_a) [m³], floored at 1% of V0."""
    v1 = np.empty(N_ACT)
    v2 = np.empty(N_ACT)
    for i in range(N_ACT):
        v1[i] = max(chamber[2, i] + chamber[0, i] * xa[i], 0.01 * chamber[2, i])
        v2[i] = max(chamber[3, i] + chamber[1, i] * (geom[5, i] - xa[i]), 0.01 * chamber[3, i])
    return v1, v2


@njit(cache=True)
def pressure_rates(u, p1, p2, xa, xa_dot, geom, chamber, scal):
    """Chamber pressure derivatives (eq. 5–6) [Pa/s], with the cavitation floor and the relief ceiling."""
    beta, p_relief = scal[1], scal[9]
    q1, q2 = valve_flows(u, p1, p2, chamber, scal)
    v1, v2 = chamber_volumes(xa, geom, chamber)
    dp1 = np.empty(N_ACT)
    dp2 = np.empty(N_ACT)
    for i in range(N_ACT):
        leak = chamber[4, i] * (p1[i] - p2[i])
        dp1[i] = beta / v1[i] * (q1[i] - chamber[0, i] * xa_dot[i] - leak)
        dp2[i] = beta / v2[i] * (-q2[i] + chamber[1, i] * xa_dot[i] + leak)
        if p1[i] <= P_VAPOUR and dp1[i] < 0.0:
            dp1[i] = 0.0
        if p2[i] <= P_VAPOUR and dp2[i] < 0.0:
            dp2[i] = 0.0
        if p1[i] >= p_relief and dp1[i] > 0.0:
            dp1[i] = 0.0
        if p2[i] >= p_relief and dp2[i] > 0.0:
            dp2[i] = 0.0
    return dp1, dp2


@njit(cache=True)
def actuator_force(p1, p2, chamber):
    """Hydraulic actuator force y3 = A1 P1 − A2 P2 [N] (rotary: A_r (P1 − P2) [N·m])."""
    out = np.empty(N_ACT)
    for i in range(N_ACT):
        out[i] = chamber[0, i] * p1[i] - chamber[1, i] * p2[i]
    return out


@njit(cache=True)
def joint_torque(p1, p2, xa, xa_dot, ja, geom, chamber, scal):
    """Joint torques [N·m] of eq. (4): J_a (y3 − friction + end stop)."""
    y3 = actuator_force(p1, p2, chamber)
    tau = np.empty(N_ACT)
    for i in range(N_ACT):
        # the rotary actuator (index 5) has its own stop: the cylinders' N/m values read as N·m/rad on a
        # 0.3 kg·m² wrist put the stop's poles far outside the explicit integrator's stability region
        stop_k, stop_c = (scal[7], scal[8]) if i == N_ACT - 1 else (scal[5], scal[6])
        f = y3[i] - chamber[5, i] * xa_dot[i]
        if xa[i] < 0.0:
            f += -stop_k * xa[i] - stop_c * xa_dot[i]
        elif xa[i] > geom[5, i]:
            f += -stop_k * (xa[i] - geom[5, i]) - stop_c * xa_dot[i]
        tau[i] = ja[i] * f
    return tau


def holding_pressures(force, params: HydraulicParams, p2: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Chamber pressures giving actuator forces ``force`` [N | N·m] with P2 fixed (default mid-supply)."""
    p2 = np.full(N_ACT, 0.5 * (params.P_s + params.P_t) if p2 is None else p2)
    p1 = (np.asarray(force, dtype=float) + params.A2 * p2) / params.A1
    return p1, p2
