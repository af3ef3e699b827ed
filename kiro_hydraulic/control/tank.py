"""Energy tank on the impedance force port, used as contact-loss detector (paper eq. 31–40, 43–47).

Power-balanced form (docs/equations.md §4; derivation and decisions in docs/decisions/0003-energy-tank.md).
With P_u = Δẋᵀu_imp/1000 and P_B = Δẋᵀ B_m Δẋ/1000 [W] (Δẋ in mm/s, u in N)::

    γ = 1 if P_u ≤ 0 else 0,   α = 1 if T > T_l else 0,   β = 0 if T ≥ T_u else 1 (latched)
    Ṫ    = β (P_B − γ P_u) − α (1 − γ) P_u^φ,        P_u^φ = Σ_i φ_i Δẋ_i u_imp,i / 1000
    u_cl = β γ u_imp + β α (1 − γ) φ ⊙ u_imp

i.e. x_t ẋ_t of (31) with u_t = κ_ρᵀΔẋ, u_f = −κ_ρ x_t, κ_ρ = φ κ, κ = −α(1−γ) u_imp / x_t, T = ½x_t².
With β = 1 the sum T + H (H = ½ΔẋᵀD_mΔẋ/1000 + ½ΔxᵀK_mΔx/1000, the impedance's stored energy) is
invariant whatever α, γ, φ: the tank gains exactly what the impedance releases.

``kinetic=False`` (the deployment setting, see the decision record) leaves the virtual mass's
kinetic energy out of the balance: the tank is also credited with β ΔKE, so that T + ½ΔxᵀK_mΔx/1000
is the invariant and the tank rises when the impedance *spring* unloads, as at a contact loss.

Discretisation: α, β, γ, u_imp and φ are sampled at t_k and held over the step, like u_cl (ZOH).
The energy of the step uses the exact integrals of the ZOH impedance step (``StepEnergy``):
∫P_u dt = u_imp·ΔΔx/1000 exactly (input constant, ∫Δẋ dt = ΔΔx) and ∫P_B dt from Van Loan's
formula, so the discrete ledger closes to round-off. Because α is sampled, T may undershoot T_l by
one step's outflow; T is not clipped (that would break the ledger).

Latch (deployment decision): once β = 0 it stays 0 until :meth:`EnergyTank.reset`/``arm`` — a
contact-loss trip behaves like a protective stop; ``latch=False`` gives the paper's memoryless β.
Arming: a disarmed tank is transparent (α = β = φ = 1, u_cl = u_imp, no detection; it still
integrates). :class:`ContactArming` decides when steady contact is established and measures the wall;
:class:`ContactLossDetector` (the deployed detector, docs/decisions/0008-contact-anchored-tank.md) re-anchors
the tank's spring (:func:`contact_anchor`, offset c: the tank counts ½K_m(Δx − c)²) at every period in
which the F/T sensor confirms the contact, so that β trips after a set advance of x_ref without force.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from kiro_hydraulic.control.impedance import MM_TO_J, StepEnergy, zoh_step


class TankSwitch(NamedTuple):
    alpha: int
    beta: int
    gamma: int


def initial_tank_energy(T_u: float, margin: float, dx0, dxdot0, D_m, K_m, T_l: float = 0.1) -> float:
    """T0 = T_u + margin − H(Δx0, Δẋ0) [J]: trip iff the stored impedance energy falls below ``margin``.

    The literal start-of-run initialisation (paper, decision 0003, used by the tests of the tank law);
    the deployed detector arms with :func:`contact_anchor` instead. dx0 [mm], dxdot0 [mm/s], D_m [N·s²/mm],
    K_m [N/mm] (scalars or 3-vectors). Raises ValueError if T0 ≤ T_l (the impedance holds more energy than
    the tank may pay for) or if T0 ≥ T_u (the state holds less than ``margin``: it would trip at once)."""
    dx0, dxdot0 = np.asarray(dx0, float), np.asarray(dxdot0, float)
    H0 = 0.5 * float(np.sum(np.asarray(D_m, float) * dxdot0**2 + np.asarray(K_m, float) * dx0**2)) * MM_TO_J
    T0 = T_u + margin - H0
    dist = float(np.linalg.norm(dx0))
    if T0 <= T_l:
        raise ValueError(
            f"start distance |x_d - x_ref| = {dist:.1f} mm stores H = {H0:.3f} J: initial tank energy "
            f"{T0:.3f} J <= T_l = {T_l} J (start closer to the contact or raise T_u)"
        )
    if T0 >= T_u:
        raise ValueError(f"|x_d - x_ref| = {dist:.1f} mm stores only H = {H0:.3f} J <= margin: "
                         "immediate trip")
    return T0


class Anchor(NamedTuple):
    """Where the tank's virtual spring rests, set at every period with confirmed contact (decision 0008).

    offset: c [mm] (3,), the tank counts the spring energy ½K_m(Δx − c)² instead of ½K_mΔx²;
    T0: the tank energy at the anchor [J]; trip_energy: T_u − T0 [J], the spring energy an advance of
    ``advance_mm`` along F_d releases; preload_mm: ℓ; fallback: True if the budget had to be capped."""

    offset: np.ndarray
    T0: float
    trip_energy: float
    advance_mm: float
    preload_mm: float
    fallback: bool


def contact_anchor(dx, F_d, F_contact, K_m, advance_mm: float, T_u: float, T_l: float) -> Anchor:
    """Anchor the tank's spring at the present impedance state Δx [mm] (decision 0008).

    On each axis with F_d,i ≠ 0 the spring is preloaded along sign(F_d,i) by ℓ_i = |F_contact,i| / K_m,i
    (the virtual spring holds the measured contact force [N]); on the other axes it rests at Δx_i.
    An advance δ of x_ref along F_d then releases ½K_m(ℓ² − (ℓ − δ)²) ≈ |F_contact| δ into the tank —
    the work the missing contact force would have absorbed — and the tank reaches T_u after δ =
    ``advance_mm``: T0 = T_u − that energy. ℓ is at least 2δ, so the released energy still grows at δ
    (at ℓ = δ the spring would pass its rest point exactly there). Fallback (never an exception): if the
    budget would not fit between T_l and T_u, the preload is reduced to ℓ = 2δ and, if still too large,
    the budget is capped at half the tank's range (the trip then comes after a shorter advance)."""
    dx = np.asarray(dx, float)
    F_d = np.broadcast_to(np.asarray(F_d, float), dx.shape)
    K_m = np.broadcast_to(np.asarray(K_m, float), dx.shape)
    axes = F_d != 0.0
    s = np.sign(F_d)
    delta = max(float(advance_mm), 0.0)
    ell = np.where(axes, np.maximum(np.abs(np.broadcast_to(np.asarray(F_contact, float), dx.shape)) /
                                    K_m, 2.0 * delta), 0.0)
    budget_max = 0.5 * (T_u - T_l)

    def energy(ell_):
        return 0.5 * float(np.sum(np.where(axes, K_m * (ell_**2 - (ell_ - delta) ** 2), 0.0))) * MM_TO_J

    E = energy(ell)
    fallback = False
    if E > budget_max:
        fallback = True
        ell = np.where(axes, 2.0 * delta, 0.0)
        E = min(energy(ell), budget_max)
    offset = np.where(axes, dx - s * ell, dx)
    return Anchor(offset, T_u - E, E, delta, float(np.max(ell)) if axes.any() else 0.0, fallback)


class EnergyTank:
    """Tank state T [J], switching state and cumulative energy ledger [J]."""

    def __init__(self, T_u: float, T_l: float, T0: float, latch: bool = True, *, kinetic: bool = True,
                 armed: bool = True) -> None:
        if not T_l < T_u:
            raise ValueError("need T_l < T_u")
        self.T_u, self.T_l = float(T_u), float(T_l)
        self.latch = bool(latch)
        self.kinetic = bool(kinetic)
        self.reset(T0, armed=armed)

    def reset(self, T0: float, armed: bool = True) -> None:
        """Set T = T0 [J], clear the latch, the detection and the ledger."""
        self.T = float(T0)
        self.armed = bool(armed)
        self.arm_time: float | None = None
        self.detected = False
        self.detection_time: float | None = None
        self._beta = 1
        self.switches = TankSwitch(1, 1, 1)
        self._pending: tuple | None = None
        self.supplied = 0.0  # Σ ∫Δẋᵀu_cl dt/1000: energy the force port injected into the impedance
        self.dissipated = 0.0  # Σ ∫P_B dt: energy dissipated in B_m
        self.lost = 0.0  # energy that left tank+impedance (only while β = 0)
        self.offset = np.zeros(3)  # c [mm]: the tank counts the spring energy ½K_m(Δx − c)² (Anchor)
        self._offset_force = np.zeros(3)  # K_m c [N]

    def anchor(self, anchor: Anchor, K_m) -> None:
        """Re-anchor an armed, untripped tank: T = anchor.T0, spring offset c (the ledger continues);
        K_m [N/mm] of the impedance. Called at every period in which the F/T sensor confirms the contact
        (decision 0008)."""
        self.T = float(anchor.T0)
        self.offset = np.asarray(anchor.offset, float).copy()
        self._offset_force = np.asarray(K_m, float) * self.offset

    def shift_spring(self, dx, ddx, K_m) -> None:
        """Book a change ddx [mm] of Δx that the impedance was commanded to make but did not (the workspace
        box refused it) as if it had been made: the tank's spring coordinate Δx − c moves by ddx (c ← c −
        ddx) and T gains the spring energy that releases, ½K_m((Δx − c)² − (Δx − c + ddx)²), so
        T + ½K_m(Δx − c)² stays invariant (decision 0008, the reach limit). dx [mm], K_m [N/mm]."""
        a = np.asarray(dx, float) - self.offset
        b = a + np.asarray(ddx, float)
        K_m = np.asarray(K_m, float)
        self.T += 0.5 * float(np.sum(K_m * (a * a - b * b))) * MM_TO_J
        self.offset = self.offset - np.asarray(ddx, float)
        self._offset_force = K_m * self.offset

    def arm(self, T0: float, t: float | None = None) -> None:
        """Reset to T0 and enable detection (call when steady contact is established)."""
        self.reset(T0, armed=True)
        self.arm_time = t

    @property
    def energy(self) -> float:
        """Tank energy T [J]."""
        return self.T

    @property
    def beta(self) -> int:
        """β that the next :meth:`modulate` will return (0 once tripped), e.g. for the fading set point."""
        return 0 if self.armed and (self.T >= self.T_u or (self.latch and self._beta == 0)) else 1

    def stored(self, impedance) -> float:
        """T + impedance energy counted by this tank (H, or its potential part if kinetic=False) [J], the
        spring energy taken about the anchor offset c: ½K_m(Δx − c)²."""
        d = impedance.dx - self.offset
        spring = 0.5 * float(impedance.K_m @ (d * d)) * MM_TO_J
        return self.T + spring + (impedance.kinetic_energy if self.kinetic else 0.0)

    def modulate(self, dxdot, u_imp, phi=1.0, t: float | None = None) -> tuple[np.ndarray, TankSwitch]:
        """Sample the switches at t_k and return (u_cl [N], TankSwitch) for this step.

        dxdot: Δẋ(t_k) [mm/s]; u_imp: eq. (30) [N]; phi: shaping (3,) or scalar; t: time [s] (stored as
        detection_time at the first β = 0)."""
        u_imp = np.array(u_imp, dtype=float)  # a copy: kept for absorb()
        if isinstance(phi, np.ndarray) and phi.shape == u_imp.shape:
            phi = phi.astype(float)  # a copy
        else:
            phi = np.broadcast_to(np.asarray(phi, dtype=float), u_imp.shape).copy()
        gamma = 1 if float(np.dot(dxdot, u_imp)) <= 0.0 else 0
        beta = self.beta
        if self.armed:
            alpha = 1 if self.T > self.T_l else 0
        else:
            alpha, phi = 1, np.ones_like(u_imp)
        if beta == 0 and not self.detected:
            self.detected, self.detection_time = True, t
        self._beta = beta
        self.switches = TankSwitch(alpha, beta, gamma)
        self._pending = (alpha, beta, gamma, u_imp, phi)
        # u_cl = β γ u_imp + β α (1 − γ) φ ⊙ u_imp with the 0/1 switches resolved
        if beta == 0 or (gamma == 0 and alpha == 0):
            u_cl = np.zeros_like(u_imp)
        elif gamma == 1:
            u_cl = u_imp.copy()
        else:
            u_cl = phi * u_imp
        return u_cl, self.switches

    def absorb(self, step: StepEnergy) -> float:
        """Book the energy of the impedance step taken with the last :meth:`modulate` output; return T."""
        if self._pending is None:
            raise RuntimeError("absorb() needs a preceding modulate()")
        alpha, beta, gamma, u_imp, phi = self._pending
        self._pending = None
        e_u = float(np.dot(u_imp, step.disp)) * MM_TO_J  # ∫P_u dt
        e_u_phi = float(np.dot(phi * u_imp, step.disp)) * MM_TO_J
        e_b = step.dissipated
        d_kin = 0.0 if self.kinetic else step.kinetic_change
        e_c = self._offset_energy(step.disp)
        self.T += beta * (e_b - gamma * e_u) - alpha * (1 - gamma) * e_u_phi + beta * d_kin + beta * e_c
        self.lost += (1 - beta) * (e_b + alpha * (1 - gamma) * e_u_phi + d_kin + e_c)
        self.supplied += step.supplied
        self.dissipated += e_b
        return self.T

    def step(self, impedance, u_imp, phi=1.0, t: float | None = None) -> tuple[np.ndarray, TankSwitch]:
        """modulate → impedance.integrate(u_cl) → absorb for a :class:`ForceImpedance`, in one compiled call.

        Same result as calling the three in turn (``test_impedance_tank.py`` checks it); u_imp [N], phi (3,)
        or scalar, t [s]. Leaves ``impedance`` (Δx, Δẋ, Δẍ, last_step) and the tank as the three would.
        """
        u_imp = np.asarray(u_imp, dtype=float)
        if not (isinstance(phi, np.ndarray) and phi.shape == u_imp.shape):
            phi = np.broadcast_to(np.asarray(phi, dtype=float), u_imp.shape)
        beta = self.beta
        alpha, gamma, u_cl, dx, dxdot, dxddot, disp, energies, ledger = tank_zoh_step(
            self.T, self.T_l, beta, self.armed, self.kinetic, impedance.dx, impedance.dxdot, u_imp,
            np.asarray(phi, dtype=float), impedance._phi, impedance._gram, impedance.D_m, impedance.B_m,
            impedance.K_m)
        if not np.isfinite(u_cl).all():
            raise ValueError("u_cl must be finite")
        if beta == 0 and not self.detected:
            self.detected, self.detection_time = True, t
        self._beta = beta
        self.switches = TankSwitch(alpha, beta, gamma)
        self._pending = None
        impedance.dx, impedance.dxdot, impedance.dxddot = dx, dxdot, dxddot
        impedance.last_step = StepEnergy(disp, *energies.tolist())
        d_T, d_lost = ledger[0], ledger[1]
        e_c = self._offset_energy(disp)
        self.T += d_T + beta * e_c
        self.lost += d_lost + (1 - beta) * e_c
        self.supplied += energies[0]
        self.dissipated += energies[1]
        return u_cl, self.switches

    def _offset_energy(self, disp) -> float:
        """Σ K_m c_i ΔΔx_i / 1000 [J]: what moving the spring's rest point by c changes in the step's
        spring energy (½K_m(Δx − c)² = ½K_mΔx² − K_m cΔx + const), so that T + ½K_m(Δx − c)² is invariant."""
        if not self._offset_force.any():
            return 0.0
        return float(np.dot(self._offset_force, disp)) * MM_TO_J


@njit(cache=True)
def tank_zoh_step(T, T_l, beta, armed, kinetic, dx, dxdot, u_imp, phi, imp_phi, imp_gram, D_m, B_m, K_m):
    """Compiled :meth:`EnergyTank.modulate` + ZOH impedance step + :meth:`EnergyTank.absorb` (same formulas).

    T, T_l [J]; beta: the tank's sampled β; dx [mm], dxdot [mm/s], u_imp [N], phi (3,); imp_phi, imp_gram,
    D_m, B_m, K_m: the impedance's step matrices and gains (:func:`impedance.zoh_step`). Returns (α, γ, u_cl [N],
    Δx', Δẋ', Δẍ', disp [mm], energies [J] of the step, (ΔT, Δlost) [J]).
    """
    n = u_imp.shape[0]
    p_u = 0.0
    for i in range(n):
        p_u += dxdot[i] * u_imp[i]
    gamma = 1 if p_u <= 0.0 else 0
    if armed:
        alpha = 1 if T > T_l else 0
        phi_s = phi.copy()
    else:
        alpha = 1
        phi_s = np.ones(n)
    if beta == 0 or (gamma == 0 and alpha == 0):
        u_cl = np.zeros(n)
    elif gamma == 1:
        u_cl = u_imp.copy()
    else:
        u_cl = phi_s * u_imp
    dx1, dxdot1, dxddot1, disp, energies = zoh_step(imp_phi, imp_gram, dx, dxdot, u_cl, D_m, B_m, K_m)
    e_u = 0.0
    e_u_phi = 0.0
    for i in range(n):
        e_u += u_imp[i] * disp[i]
        e_u_phi += phi_s[i] * u_imp[i] * disp[i]
    e_u *= MM_TO_J  # ∫P_u dt
    e_u_phi *= MM_TO_J
    e_b = energies[1]
    d_kin = 0.0 if kinetic else energies[2]
    ledger = np.empty(2)
    ledger[0] = beta * (e_b - gamma * e_u) - alpha * (1 - gamma) * e_u_phi + beta * d_kin
    ledger[1] = (1 - beta) * (e_b + alpha * (1 - gamma) * e_u_phi + d_kin)
    return alpha, gamma, u_cl, dx1, dxdot1, dxddot1, disp, energies, ledger


class ContactArming:
    """Latches True once steady contact is established: on every axis with F_d,i ≠ 0 the contact force
    F_ext,i·sign(F_d,i) [N] has stayed within band·|F_d,i| for ``dwell_s`` seconds without a break.

    It also measures the wall (decision 0008): the tool position x [mm] at which the force last rose
    through ``contact_fraction``·|F_d| (x_touch) and, at arming, the force F_arm and position x_arm.
    Their ratio is the measured contact stiffness K̂_e = (F_arm − f|F_d|) / ((x_arm − x_touch)·sign F_d)
    [N/mm]; ``trip_advance_mm`` = f·|F_arm| / K̂_e is the advance after which a wall of that stiffness
    would push back with the confirmation force f|F_d|."""

    def __init__(self, F_d, dwell_s: float = 1.0, band: tuple[float, float] = (0.5, 1.5),
                 contact_fraction: float = 0.1) -> None:
        self.F_d = np.asarray(F_d, dtype=float)
        self.dwell_s, self.band = float(dwell_s), band
        self.fraction = float(contact_fraction)
        self.reset()

    def reset(self, keep_touch: bool = False) -> None:
        """Disarm. ``keep_touch`` (after a hold, :meth:`OuterLoop.hold`): if the first sample is already in
        contact, the contact went on through the hold and began where it was measured before: that x_touch is
        kept (a new one, taken in the wall, would make the measured wall tens of times too stiff: 83 N/mm
        instead of 2 N/mm after a 1 s hold in case 1, a trip advance of 0.12 mm instead of 5.2 mm)."""
        touch = getattr(self, "x_touch", None)
        if touch is None:  # a hold of several periods resets again before any sample
            touch = getattr(self, "_kept_touch", None)
        self._kept_touch = touch if keep_touch else None
        self.armed = False
        self.arm_time: float | None = None
        self._since: float | None = None
        self._touching: bool | None = None if keep_touch else False  # None: no sample since the reset yet
        self.x_touch: np.ndarray | None = None
        self.F_arm: np.ndarray | None = None
        self.stiffness: float | None = None  # K̂_e [N/mm] (smallest over the force axes)
        self.trip_advance_mm = 0.0

    def confirmed(self, F_ext) -> bool:
        """True if on every axis with F_d,i ≠ 0 the force F_ext,i·sign(F_d,i) ≥ contact_fraction·|F_d,i|."""
        axes = self.F_d != 0.0
        if not axes.any():
            return False
        F = np.asarray(F_ext, float)[axes] * np.sign(self.F_d[axes])
        return bool(np.all(F >= self.fraction * np.abs(self.F_d[axes])))

    def update(self, F_ext, t: float, x_meas=None) -> bool:
        """Advance with the measured F_ext [N] at t [s] and the tool position x_meas [mm] (optional)."""
        if self.armed:
            return True
        axes = self.F_d != 0.0
        if not axes.any():
            return False
        touching = self.confirmed(F_ext)
        if touching and self._touching is None and self._kept_touch is not None:
            self.x_touch = self._kept_touch  # in contact through a hold: it began where it was measured
        elif touching and not self._touching and x_meas is not None:
            self.x_touch = np.asarray(x_meas, float).copy()
        self._touching = touching
        ratio = np.asarray(F_ext, float)[axes] * np.sign(self.F_d[axes]) / np.abs(self.F_d[axes])
        if np.all((ratio >= self.band[0]) & (ratio <= self.band[1])):
            self._since = t if self._since is None else self._since
            if t - self._since >= self.dwell_s:
                self.armed, self.arm_time = True, t
                self._measure_wall(np.asarray(F_ext, float), x_meas)
        else:
            self._since = None
        return self.armed

    def _measure_wall(self, F_ext: np.ndarray, x_meas) -> None:
        axes = self.F_d != 0.0
        s = np.sign(self.F_d)
        self.F_arm = np.where(axes, F_ext * s, 0.0)
        if x_meas is None or self.x_touch is None:
            return
        depth = (np.asarray(x_meas, float) - self.x_touch) * s  # penetration since the force reached f|F_d|
        rise = self.F_arm - self.fraction * np.abs(self.F_d)
        ok = axes & (depth > 0.0) & (rise > 0.0)
        if not ok.any():
            return  # a wall stiffer than the encoders resolve: trip on any advance without force
        k = rise[ok] / depth[ok]
        self.stiffness = float(np.min(k))
        self.trip_advance_mm = float(np.min(self.fraction * self.F_arm[ok] / k))


class ContactLossDetector:
    """The deployed detector (decision 0008): :class:`ContactArming` + an :class:`EnergyTank`
    (kinetic=False, disarmed until steady contact) whose spring is re-anchored (:func:`contact_anchor`)
    at every period in which the F/T sensor confirms the contact.

    Call :meth:`prepare` once per period before ``tank.step``: a loss is β = 0, i.e. the tank reaching
    T_u from its anchor — x_ref has advanced along F_d by ``arming.trip_advance_mm`` since the force last
    confirmed the contact."""

    def __init__(self, F_d, T_u: float, T_l: float, latch: bool = True, dwell_s: float = 1.0,
                 band: tuple[float, float] = (0.5, 1.5), contact_fraction: float = 0.1) -> None:
        self.F_d = np.asarray(F_d, dtype=float)
        self.T_u, self.T_l, self.latch = float(T_u), float(T_l), bool(latch)
        self.arming = ContactArming(self.F_d, dwell_s, band, contact_fraction)
        self.reset()

    def reset(self, keep_touch: bool = False) -> None:
        """Disarm: a transparent tank (its level is immaterial until it is anchored) and a fresh arming
        (``keep_touch``: see :meth:`ContactArming.reset`)."""
        self.tank = EnergyTank(self.T_u, self.T_l, 0.5 * (self.T_u + self.T_l), self.latch, kinetic=False,
                               armed=False)
        self.arming.reset(keep_touch)
        self.anchor: Anchor | None = None
        self.confirmed = False  # the last prepare()'s force confirmation

    def count_held_advance(self, held, u_cl, dx, v_d, K_m, B_m, dt: float) -> None:
        """The reach limit (decision 0008): on the axes in ``held`` the workspace box has just set x_ref back
        onto its wall and Δẋ to ẋ_d, so the tank sees only the ≈ ½(u/D_m)dt² a from-rest impedance step
        makes per period, not the advance the impedance commands. While the contact is not confirmed, count
        that commanded advance as if x_ref had made it: along sign(F_d), at the impedance's quasi-static
        speed ẋ_ref = ẋ_d − (u_cl − K_mΔx)/B_m (damping balancing the net input; D_m/B_m is 10 ms) over dt,
        booked with :meth:`EnergyTank.shift_spring`. The tank then trips after the same δ_trip of
        (commanded) advance without force as anywhere else. u_cl [N], dx [mm], v_d [mm/s], K_m [N/mm],
        B_m [N·s/mm], dt [s]; ``held``: bool (3,), the box's clamped axes."""
        if not self.tank.armed or self.tank.detected or self.confirmed:
            return
        s = np.sign(self.F_d)
        axes = np.asarray(held, bool) & (s != 0.0)
        if not axes.any():
            return
        B_m = np.asarray(B_m, float)
        dxdot_qs = np.divide(np.asarray(u_cl, float) - np.asarray(K_m, float) * np.asarray(dx, float), B_m,
                             out=np.zeros(3), where=B_m > 0.0)
        advance = np.where(axes, np.maximum(s * (np.asarray(v_d, float) - dxdot_qs), 0.0) * dt, 0.0)
        if advance.any():
            self.tank.shift_spring(dx, -s * advance, K_m)

    def prepare(self, F_ext, t: float, x_meas, dx, K_m) -> bool:
        """Arm on steady contact, re-anchor while the contact is confirmed; F_ext [N], t [s], x_meas [mm]
        (tool position), dx = Δx [mm] and K_m [N/mm] of the impedance. Returns the force confirmation."""
        confirmed = self.arming.confirmed(F_ext)
        self.confirmed = confirmed
        if not self.tank.armed and self.arming.update(F_ext, t, x_meas):
            self.tank.arm(self.tank.T, t)
        if self.tank.armed and not self.tank.detected and confirmed:
            self.anchor = contact_anchor(dx, self.F_d, self.arming.F_arm, K_m, self.arming.trip_advance_mm,
                                         self.T_u, self.T_l)
            self.tank.anchor(self.anchor, K_m)
        return confirmed

    def take_over(self, old: ContactLossDetector, dx, K_m) -> None:
        """Continue an armed detector under new parameters (live tuning): arm at once with the wall ``old``
        measured at arming (the trip advance recomputed with this contact fraction), keeping its anchor and
        tank level (a loss in progress goes on being counted; the next confirmed period re-anchors with the
        new values); K_m [N/mm] of the new impedance. ``dx`` [mm] anchors a tank that was never anchored."""
        a, b = self.arming, old.arming
        a.armed, a.arm_time, a.x_touch, a.F_arm, a.stiffness = True, b.arm_time, b.x_touch, b.F_arm, b.stiffness
        a.trip_advance_mm = (a.fraction * float(np.min(b.F_arm[self.F_d != 0.0])) / b.stiffness
                             if b.stiffness and b.F_arm is not None else b.trip_advance_mm)
        self.tank.arm(self.tank.T, old.tank.arm_time)
        if old.anchor is not None:
            self.anchor = old.anchor
            self.tank.anchor(old.anchor, K_m)
            self.tank.T = old.tank.T
        elif b.F_arm is not None:
            self.anchor = contact_anchor(dx, self.F_d, b.F_arm, K_m, a.trip_advance_mm, self.T_u, self.T_l)
            self.tank.anchor(self.anchor, K_m)
