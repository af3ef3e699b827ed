"""Outer-loop position-based force impedance (paper eq. 29–30), exact zero-order-hold step.

Per Cartesian axis i (base frame, x, y, z)::

    D_m Δẍ + B_m Δẋ + K_m Δx = u_cl,        Δx = x_d − x_ref                           (29)
    u_imp = K_pf e + K_if ∫e dt + η_f sign(e),   e = F_ext − F_d                        (30)

Units (docs/equations.md §8): Δx in mm, Δẋ in mm/s, Δẍ in mm/s², forces in N, so D_m is in
N·s²/mm, B_m in N·s/mm, K_m in N/mm and Table 3's numbers are used as they are. Energies reported by
this module are in joules (N·mm / 1000).

F_ext is the force the tool exerts on the environment, positive along +axis when pushing into a wall
that lies in the +axis direction. The reference handed to the inner loop is
x_ref = x_d − Δx, ẋ_ref = ẋ_d − Δẋ, ẍ_ref = ẍ_d − Δẍ. Conventional impedance control is u_cl = u_imp.

Discretisation:

* ``force_law`` is called once per tick with the sampled F_ext(t_k). The integral term uses
  I_k = Σ_{j<k} e_j dt, i.e. the exact integral of the zero-order-held error up to t_k; the sample
  e_k is added after u_imp(t_k) has been formed (forward Euler in the integral).
* ``integrate`` advances (Δx, Δẋ) over one step with u_cl held constant (zero-order hold) using the
  matrix exponential of the 2×2 system per axis, precomputed at construction: exact and
  unconditionally stable although D_m/B_m = 10 ms is only ten steps. The energy integrals of the
  step (∫Δẋ dt, ∫Δẋ² dt) are computed exactly too (Van Loan's block exponential), so an energy
  ledger closes to round-off; they are kept in :attr:`ForceImpedance.last_step`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.linalg import expm

N_AXES = 3
MM_TO_J = 1e-3  # N·mm → J


def _vec(value, name: str) -> np.ndarray:
    v = np.broadcast_to(np.asarray(value, dtype=float), (N_AXES,)).copy()
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite")
    return v


@dataclass(frozen=True)
class StepEnergy:
    """Exact energy integrals of one ZOH impedance step (all in J except ``disp``).

    disp: ∫Δẋ dt per axis over the step = Δx(t_{k+1}) − Δx(t_k) [mm].
    supplied: ∫Δẋᵀ u_cl dt / 1000, the energy the force port put into the impedance.
    dissipated: ∫Δẋᵀ B_m Δẋ dt / 1000 (≥ 0).
    kinetic_change, potential_change: change of ½ΔẋᵀD_mΔẋ/1000 and ½ΔxᵀK_mΔx/1000 over the step.
    """

    disp: np.ndarray
    supplied: float
    dissipated: float
    kinetic_change: float
    potential_change: float


class ForceImpedance:
    """Force-tracking impedance filter with explicit state Δx, Δẋ [mm, mm/s] and ∫e dt [N·s]."""

    def __init__(self, D_m, B_m, K_m, K_pf, K_if, eta_f, dt: float) -> None:
        """Gains are scalars or 3-vectors (diagonal matrices): D_m [N·s²/mm], B_m [N·s/mm],
        K_m [N/mm], K_pf [-], K_if [1/s], eta_f [N]; dt: control step [s]."""
        self.D_m, self.B_m, self.K_m = _vec(D_m, "D_m"), _vec(B_m, "B_m"), _vec(K_m, "K_m")
        self.K_pf, self.K_if, self.eta_f = _vec(K_pf, "K_pf"), _vec(K_if, "K_if"), _vec(eta_f, "eta_f")
        if dt <= 0.0 or np.any(self.D_m <= 0.0) or np.any(self.B_m < 0.0) or np.any(self.K_m < 0.0):
            raise ValueError("need dt > 0, D_m > 0, B_m >= 0, K_m >= 0")
        self.dt = float(dt)
        # Augmented state w = (Δx, Δẋ, u), ẇ = Ā w with u constant over the step.
        self._phi = np.empty((N_AXES, 3, 3))  # e^{Ā dt}
        self._gram = np.empty((N_AXES, 3, 3))  # ∫_0^dt e^{Āᵀs} e2 e2ᵀ e^{Ās} ds  → ∫Δẋ² = wᵀ G w
        q = np.zeros((3, 3))
        q[1, 1] = 1.0
        for i in range(N_AXES):
            a = np.array(
                [[0.0, 1.0, 0.0], [-self.K_m[i] / self.D_m[i], -self.B_m[i] / self.D_m[i], 1.0 / self.D_m[i]],
                 [0.0, 0.0, 0.0]]
            )
            vl = expm(np.block([[-a.T, q], [np.zeros((3, 3)), a]]) * self.dt)
            self._phi[i] = vl[3:, 3:]
            self._gram[i] = vl[3:, 3:].T @ vl[:3, 3:]
        self.reset(np.zeros(N_AXES))

    # ----------------------------------------------------------------- state
    def reset(self, dx0, dxdot0=0.0, integral0=0.0) -> None:
        """Set Δx [mm], Δẋ [mm/s] and the force-error integral [N·s]; Δẍ is set to 0."""
        self.dx = _vec(dx0, "dx0")
        self.dxdot = _vec(dxdot0, "dxdot0")
        self.dxddot = np.zeros(N_AXES)
        self.integral = _vec(integral0, "integral0")
        self.last_step: StepEnergy | None = None

    @property
    def kinetic_energy(self) -> float:
        """½ ΔẋᵀD_mΔẋ / 1000 [J]."""
        return 0.5 * float(self.D_m @ (self.dxdot * self.dxdot)) * MM_TO_J

    @property
    def potential_energy(self) -> float:
        """½ ΔxᵀK_mΔx / 1000 [J]."""
        return 0.5 * float(self.K_m @ (self.dx * self.dx)) * MM_TO_J

    @property
    def energy(self) -> float:
        """Stored impedance energy H = kinetic + potential [J]."""
        return self.kinetic_energy + self.potential_energy

    # ----------------------------------------------------------------- laws
    def force_law(self, F_ext, F_d) -> np.ndarray:
        """u_imp(t_k) of eq. (30) [N] from the sampled F_ext(t_k), F_d(t_k) [N]; then ∫e += e dt.

        Call exactly once per control step."""
        e = np.asarray(F_ext, dtype=float) - np.asarray(F_d, dtype=float)
        u = self.K_pf * e + self.K_if * self.integral + self.eta_f * np.sign(e)
        self.integral = self.integral + e * self.dt
        return u

    def integrate(self, u_cl) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance D_m Δẍ + B_m Δẋ + K_m Δx = u_cl exactly over dt with u_cl [N] held.

        Returns copies of (Δx [mm], Δẋ [mm/s], Δẍ [mm/s²]) at t_{k+1}; Δẍ = D_m⁻¹(u_cl − B_mΔẋ − K_mΔx)
        is evaluated at the new state with the held input. Records :attr:`last_step`."""
        u = np.asarray(u_cl, dtype=float)
        if u.shape != (N_AXES,):
            u = _vec(u, "u_cl")
        elif not np.isfinite(u).all():
            raise ValueError("u_cl must be finite")
        self.dx, self.dxdot, self.dxddot, disp, energies = zoh_step(self._phi, self._gram, self.dx, self.dxdot, u,
                                                                     self.D_m, self.B_m, self.K_m)
        self.last_step = StepEnergy(disp, *energies.tolist())
        return self.dx.copy(), self.dxdot.copy(), self.dxddot.copy()

    def reference(self, x_d, xdot_d, xddot_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x_ref = x_d − Δx, ẋ_ref = ẋ_d − Δẋ, ẍ_ref = ẍ_d − Δẍ (mm, mm/s, mm/s²)."""
        return (
            np.asarray(x_d, float) - self.dx,
            np.asarray(xdot_d, float) - self.dxdot,
            np.asarray(xddot_d, float) - self.dxddot,
        )


@njit(cache=True)
def zoh_step(phi, gram, dx, dxdot, u, D_m, B_m, K_m):
    """One exact ZOH step of D_m Δẍ + B_m Δẋ + K_m Δx = u per axis (compiled).

    phi, gram (3,3,3): e^{Ā dt} and the Van Loan Gram matrix of the augmented state w = (Δx, Δẋ, u);
    dx [mm], dxdot [mm/s], u [N], D_m, B_m, K_m (3,). Returns (Δx', Δẋ' [mm/s], Δẍ' [mm/s²], disp [mm],
    energies [J]) with energies = (supplied, dissipated, kinetic_change, potential_change) as in
    :class:`StepEnergy`.
    """
    dx1 = np.empty(N_AXES)
    dxdot1 = np.empty(N_AXES)
    disp = np.empty(N_AXES)
    supplied = dissipated = ke0 = pe0 = ke1 = pe1 = 0.0
    for i in range(N_AXES):
        w0, w1, w2 = dx[i], dxdot[i], u[i]
        dx1[i] = phi[i, 0, 0] * w0 + phi[i, 0, 1] * w1 + phi[i, 0, 2] * w2
        dxdot1[i] = phi[i, 1, 0] * w0 + phi[i, 1, 1] * w1 + phi[i, 1, 2] * w2
        vel_sq = (w0 * (gram[i, 0, 0] * w0 + gram[i, 0, 1] * w1 + gram[i, 0, 2] * w2)
                  + w1 * (gram[i, 1, 0] * w0 + gram[i, 1, 1] * w1 + gram[i, 1, 2] * w2)
                  + w2 * (gram[i, 2, 0] * w0 + gram[i, 2, 1] * w1 + gram[i, 2, 2] * w2))  # ∫Δẋ² dt [mm²/s]
        disp[i] = dx1[i] - w0
        supplied += w2 * disp[i]
        dissipated += B_m[i] * vel_sq
        ke0 += D_m[i] * w1 * w1
        pe0 += K_m[i] * w0 * w0
        ke1 += D_m[i] * dxdot1[i] * dxdot1[i]
        pe1 += K_m[i] * dx1[i] * dx1[i]
    dxddot1 = (u - B_m * dxdot1 - K_m * dx1) / D_m
    energies = np.empty(4)
    energies[0] = supplied * MM_TO_J
    energies[1] = dissipated * MM_TO_J
    energies[2] = 0.5 * ke1 * MM_TO_J - 0.5 * ke0 * MM_TO_J
    energies[3] = 0.5 * pe1 * MM_TO_J - 0.5 * pe0 * MM_TO_J
    return dx1, dxdot1, dxddot1, disp, energies
