"""Outer loop: force-tracking impedance, energy tank, contact-loss detection and fade (eq. 29–49).

One period, at time t_k, from the measured wrench and joint angles:

1. x = f(q) (tool position, mm); F_ext from the F/T sensor (N, base frame);
2. u_imp = K_pf e + K_if ∫e + η_f sign(e), e = F_ext − F_d (eq. 30);
3. tank variant: the contact-loss detector (decision 0008) arms on steady contact and re-anchors the
   tank at every period whose force confirms the contact; the tank samples α, β, γ and the shaping φ
   and gives the applied input u_cl (eq. 40); conventional variant: u_cl = u_imp;
4. the impedance D_m Δẍ + B_m Δẋ + K_m Δx = u_cl is advanced by one period (exact ZOH); on the guarded
   approach (both variants, until the contact force first reaches F_d) the force integral is frozen and
   x_ref's speed along F_d is limited (``impedance.approach_speed_mm_s``);
5. before a detection x_ref = x_d − Δx; once β has switched (contact loss), the set point fades
   (C²) from the measured tool position at detection (force axes; the last x_ref on the others) to
   x_fade = x_contact − ε_set, and x_ref follows the fade (the force port is cut, so the impedance
   no longer moves the reference — docs/control.md);
6. closed-loop IK turns x_ref (orientation held) into (q_d, q̇_d, q̈_d) for the inner loop.

After a hold (:meth:`OuterLoop.hold`: valves disabled, a sensor fault, a mid-run start) the resume is
bumpless: the position reference starts at the measured tool position, and the IK's orientation starts
at the measured tool orientation and turns back to the held one along the geodesic at no more than
``impedance.resume_rate_rad_s`` (restarting the IK at the held orientation would turn the tool back at
the joints' speed limits: the CLIK gain times a realtime tracking error of 0.15 rad is 30 rad/s).

The impedance works in mm and N (docs/equations.md §8); everything crossing this class's boundary is SI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kiro_hydraulic.control.ik import ClosedLoopIK
from kiro_hydraulic.control.impedance import ForceImpedance
from kiro_hydraulic.control.shaping import FadingSetpoint, shaping_phi
from kiro_hydraulic.control.tank import ContactLossDetector, EnergyTank
from kiro_hydraulic.model import rigid_body as rb
from kiro_hydraulic.model.arm import KiroArm

_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


@dataclass
class OuterState:
    """What the outer loop publishes each period (SI except where noted)."""

    x_desired: np.ndarray  # task trajectory x_d [m]
    x_ref: np.ndarray  # reference x_ref handed to IK [m] (published as ee_pose_commanded)
    x_measured: np.ndarray  # tool position from the encoders [m]
    tank_energy: float  # T [J] (nan for the conventional variant)
    alpha: int
    beta: int
    gamma: int
    phi: float  # shaping φ on the force axis
    detected: bool
    armed: bool  # the contact-loss detector is armed (steady contact seen; never for the conventional variant)
    held_orientation: np.ndarray  # tool orientation IK holds, quaternion (x, y, z, w): the desired/commanded poses'


class OuterLoop:
    """Impedance + tank + fade + CLIK. ``variant`` is 'tank' or 'conventional'."""

    def __init__(self, cfg, arm: KiroArm, q0: np.ndarray, variant: str | None = None):
        self.arm = arm
        self.variant = variant or cfg["controller.variant"]
        self.dt = float(cfg["plant.dt_s"])
        self.F_d = np.asarray(cfg["task.force_desired_n"], dtype=float)
        self.x_d0 = np.asarray(cfg["task.x_desired_start_mm"], dtype=float)
        self.v_d = np.asarray(cfg["task.x_desired_velocity_mm_s"], dtype=float)
        self._configure(cfg)
        # no guard for a pure position task (F_d = 0): nothing to approach
        guard = bool(cfg["impedance.guarded_approach"]) and bool(np.any(self.F_d != 0.0))
        self.approach_speed = float(cfg["impedance.approach_speed_mm_s"]) if guard else None
        self.ws_min = np.asarray(cfg["impedance.workspace_min_mm"], dtype=float)
        self.ws_max = np.asarray(cfg["impedance.workspace_max_mm"], dtype=float)
        self.ik = ClosedLoopIK(arm, float(cfg["impedance.ik_gain"]), self.dt, cfg["impedance.joint_speed_limit_rad_s"])
        self.resume_step = float(cfg["impedance.resume_rate_rad_s"]) * self.dt  # [rad per period]
        self._kin = arm.kinematic_arrays  # compiled forward kinematics of the same model (rigid_body.tool_pose)
        self._phi_open = np.ones(3)  # φ of an open port (never written: the tank kernel copies it)
        self.reset(q0)

    def _configure(self, cfg) -> None:
        """Build the objects of the live-tunable parameters (impedance gains, tank, shaping) from ``cfg``."""
        self.imp = ForceImpedance(cfg["impedance.D_m"], cfg["impedance.B_m"], cfg["impedance.K_m"],
                                  cfg["impedance.K_pf"], cfg["impedance.K_if"], cfg["impedance.eta_f"], self.dt)
        self.detector = ContactLossDetector(self.F_d, float(cfg["tank.T_u_j"]), float(cfg["tank.T_l_j"]),
                                            bool(cfg["tank.latch"]), float(cfg["tank.arm_dwell_s"]),
                                            tuple(cfg["tank.arm_band"]), float(cfg["tank.contact_fraction"]))
        self.shaping = (float(cfg["shaping.dx_s_mm"]), float(cfg["shaping.d_max_mm"]))
        self.fade = FadingSetpoint(self.F_d, float(cfg["shaping.eps_set_mm"]), float(cfg["shaping.fade_time_s"]),
                                   self.dt, float(cfg["shaping.delay_s"]))

    def retune(self, cfg, t: float, dry_run: bool = False) -> None:
        """Take the live-tunable parameters of a validated ``cfg`` at the period boundary t [s], keeping the state.

        The impedance, tank, arming and fade objects are built again by :meth:`_configure` (the
        constructor's own code, so whatever parameters they read today is what a change reaches), and
        the state moves across: the impedance's Δx, Δẋ, Δẍ and ∫e carry over (x_ref is continuous); IK
        and the workspace box are untouched. The tank: after a detection the tripped detector and its
        fade are kept (the fault stays latched); an armed detector is armed again at once under the new
        parameters with the wall it measured at arming, and re-anchored at the present state (decision
        0008: the anchor always fits the tank, so no tank parameter is infeasible); a disarmed one is
        re-created disarmed and the arming dwell starts over. The fade's position delay line
        (``shaping.delay_s``) refills within that delay.

        Raises ValueError, with nothing changed, if building the new objects fails. ``dry_run``: check only.
        """
        saved = dict(self.__dict__)  # retune rebinds attributes and never mutates the old objects
        try:
            imp, tank, fade, detector = self.imp, self.tank, self.fade, self.detector
            self._configure(cfg)
            self.imp.reset(imp.dx, imp.dxdot, imp.integral)
            self.imp.dxddot = imp.dxddot.copy()
            if tank is not None and tank.detected:
                self.fade, self.detector = fade, detector
            elif tank is not None:
                self.tank = self._disarmed_tank()
                if tank.armed:
                    self.detector.take_over(detector, self.imp.dx, self.imp.K_m)
        except ValueError:
            self.__dict__.update(saved)
            raise
        if dry_run:
            self.__dict__.update(saved)

    def reset(self, q0: np.ndarray) -> None:
        p0, R0 = self.arm.tool_pose(q0)
        x0 = p0 * 1e3
        self.imp.reset(self.x_d0 - x0)  # Δx(0) = x_d(0) − x_ref(0), x_ref(0) = x_initial
        self.tank = self._disarmed_tank()
        self.fade.reset()
        self.ik.reset(q0, R0)
        self._R_held = np.array(R0, dtype=float)
        self._resuming = False  # after a hold: the IK's orientation is on its way back to the held one
        self._held = pin.Quaternion(R0).coeffs().copy()  # IK holds R0 from here on (hold() keeps it)
        self._held.flags.writeable = False
        self.q0 = np.asarray(q0, dtype=float).copy()
        self.x_ref = x0.copy()
        self._x_ref_at_detection: np.ndarray | None = None
        self.touched = False  # the F/T sensor has confirmed a contact (starts the force integral)
        self.reached = False  # the contact force has reached F_d once (ends the speed limit)
        self.state = OuterState(self.x_d0 * 1e-3, p0, p0, self.tank.energy if self.tank else float("nan"),
                                1, 1, 1, 1.0, False, False, self._held)

    def initial_reference(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """r_{−1}: the joint reference of the period before the first outer step, (q0, 0, 0) at rest in the
        configuration of the last :meth:`reset`; the inner loop's reference at t_0 (it uses r_{k−1} at t_k)."""
        return self.q0.copy(), np.zeros(6), np.zeros(6)

    @property
    def armed(self) -> bool:
        """The contact-loss detector is armed (False for the conventional variant)."""
        return bool(self.tank is not None and self.tank.armed)

    def _disarmed_tank(self, keep_touch: bool = False) -> EnergyTank | None:
        """The detector's tank, disarmed (transparent) until steady contact: the free approach would look
        like a loss. None for the conventional variant. ``keep_touch``: after a hold, a contact that went on
        through it keeps the touch point measured before (:meth:`ContactArming.reset`)."""
        if self.variant != "tank":
            return None
        self.detector.reset(keep_touch)
        return self.detector.tank

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Task trajectory x_d(t) [mm] and ẋ_d [mm/s] (paper sec. 4.2: linear in t)."""
        return self.x_d0 + self.v_d * t, self.v_d.copy()

    def step(self, t: float, wrench, q_meas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint reference (q_d, q̇_d, q̈_d) from the wrench [N] and encoder angles [rad] at time t [s]."""
        x_meas = rb.tool_pose(np.asarray(q_meas, dtype=float), *self._kin)[0] * 1e3
        F_ext = np.asarray(wrench, dtype=float)[:3]
        x_d, v_d = self.desired(t)
        integral = self.imp.integral  # force_law rebinds it to a new array: this keeps ∫e before the update
        u_imp = self.imp.force_law(F_ext, self.F_d)
        self.touched = self.touched or self.detector.arming.confirmed(F_ext)
        self.reached = self.reached or self._force_reached(F_ext)
        guarded = self.approach_speed is not None and not self.reached
        if self.approach_speed is not None and not self.touched:
            self.imp.integral = integral  # no force integral before the first contact: no wind-up in free space
        alpha = beta = gamma = 1
        phi = self._phi_open
        u_cl = u_imp
        if self.tank is not None:
            self.detector.prepare(F_ext, t, x_meas, self.imp.dx, self.imp.K_m)
        if self.tank is None:
            self.imp.integrate(u_imp)
        else:
            phi = shaping_phi(self.x_ref - x_meas, self.F_d, *self.shaping) if self.tank.detected else phi
            u_cl, (alpha, beta, gamma) = self.tank.step(self.imp, u_imp, phi, t)
        if guarded:
            self._limit_approach_speed(v_d)
        clamped = self._workspace_guard(x_d, v_d)
        if clamped.any():
            self.imp.integral = np.where(clamped, integral, self.imp.integral)  # anti-windup
            if self.tank is not None:  # the advance along F_d the box refused still counts for the detector
                x_box = x_d - self.imp.dx
                ahead = np.where(self.F_d > 0.0, x_box >= self.ws_max, np.where(self.F_d < 0.0, x_box <= self.ws_min,
                                                                                False))
                self.detector.count_held_advance(clamped & ahead, u_cl, self.imp.dx, v_d, self.imp.K_m,
                                                 self.imp.B_m, self.dt)
        x_imp, v_imp, _ = self.imp.reference(x_d, v_d, _ZERO3)
        detected = bool(self.tank is not None and self.tank.detected)
        if detected and self._x_ref_at_detection is None:
            # the fade starts where the tool *is* on the force axes: after the loss the force integral has
            # driven x_ref ahead of the tool (by ~20 mm at detection); starting there would command the
            # tool on into free space. Axes without desired force keep their last reference (docs/control.md).
            self._x_ref_at_detection = np.where(self.F_d != 0.0, x_meas, self.x_ref)
        if detected:
            x_hold, v_hold = self._x_ref_at_detection, _ZERO3
        else:
            x_hold, v_hold = x_imp, v_imp
        # the fade is updated every period: its delay line needs every measured position
        x_ref, v_ref, _ = self.fade.update(t, 0 if detected else 1, x_hold, v_hold, _ZERO3, x_meas)
        self.x_ref = x_ref
        if self._resuming:
            self._turn_back()
        q_d, qd_d, qdd_d = self.ik.step(x_ref * 1e-3, v_ref * 1e-3)
        self.state = OuterState(
            x_desired=x_d * 1e-3, x_ref=x_ref * 1e-3, x_measured=x_meas * 1e-3,
            tank_energy=self.tank.energy if self.tank else float("nan"),
            alpha=alpha, beta=beta, gamma=gamma, phi=float(phi[0]),
            detected=detected, armed=self.armed, held_orientation=self._held,
        )
        return q_d, qd_d, qdd_d

    def hold(self, t: float, q_meas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Re-initialise from the measured pose and return the holding reference (q_meas, 0, 0).

        For periods in which the valves are disabled (valve watchdog, ``valves_enabled`` false) and
        for a mid-run start: nothing the arm does then is the impedance's doing, so nothing may wind
        up. The next :meth:`step` goes on from the tool's measured position x at task time t [s]:
        x_ref = x (Δx = x_d(t) − x, Δẋ = ẋ_d so ẋ_ref = 0, force integral 0); before a detection the
        tank is disarmed again (it re-arms on steady contact, as at the start, measuring the wall from the
        touch point it measured before the hold when the contact went on through it); after one, the fade
        starts over from x to the same x_fade. IK restarts at q_meas with the measured orientation, which
        the following steps turn back to the held one at ``impedance.resume_rate_rad_s`` (bumpless resume).
        """
        q_meas = np.asarray(q_meas, dtype=float)
        p_meas, R_meas = rb.tool_pose(q_meas, *self._kin)
        x_meas = p_meas * 1e3
        x_d, v_d = self.desired(t)
        self.imp.reset(x_d - x_meas, v_d, 0.0)
        detected = bool(self.tank is not None and self.tank.detected)
        if detected:
            self._x_ref_at_detection = x_meas.copy()
            self.fade.t_detect = float(t)
        else:
            self.tank = self._disarmed_tank(keep_touch=True)
            self.fade.reset()
            self.touched = self.reached = False
        self.ik.reset(q_meas, R_meas)
        self._resuming = True
        self.x_ref = x_meas.copy()
        s = self.state
        self.state = OuterState(x_d * 1e-3, x_meas * 1e-3, x_meas * 1e-3,
                                self.tank.energy if self.tank else float("nan"), s.alpha, s.beta, s.gamma, s.phi,
                                detected, self.armed, self._held)
        return q_meas.copy(), np.zeros(6), np.zeros(6)

    def _turn_back(self) -> None:
        """Turn the IK's orientation R_ref towards the held one by at most one period's ``resume_rate_rad_s``
        (rotation about the fixed axis of R_held R_refᵀ, base frame); exactly the held one once within reach."""
        err = pin.log3(self._R_held @ self.ik.R_ref.T)
        angle = float(np.linalg.norm(err))
        if angle <= self.resume_step:
            self.ik.R_ref = self._R_held.copy()
            self._resuming = False
        else:
            self.ik.R_ref = pin.exp3(err * (self.resume_step / angle)) @ self.ik.R_ref

    def _force_reached(self, F_ext) -> bool:
        """True if on every axis with F_d,i ≠ 0 the contact force F_ext,i·sign(F_d,i) ≥ |F_d,i|."""
        axes = self.F_d != 0.0
        return bool(axes.any() and np.all(np.asarray(F_ext)[axes] * np.sign(self.F_d[axes]) >= np.abs(self.F_d[axes])))

    def _limit_approach_speed(self, v_d) -> None:
        """Guarded approach: until the contact force first reaches F_d, x_ref advances along F_d at no more
        than ``impedance.approach_speed_mm_s``. The limit acts on the impedance state (Δẋ set so that
        ẋ_ref·sign(F_d) = the limit); the force integral is frozen until the first confirmed contact, so
        nothing winds up in free space, and runs in contact, so the force does reach F_d."""
        s = np.sign(self.F_d)
        v_ref = (v_d - self.imp.dxdot) * s
        over = (s != 0.0) & (v_ref > self.approach_speed)
        if over.any():
            self.imp.dxdot = np.where(over, v_d - s * self.approach_speed, self.imp.dxdot)

    def _workspace_guard(self, x_d, v_d) -> np.ndarray:
        """Keep x_ref = x_d − Δx inside the workspace box; returns the clamped axes.

        In free space the force integral drives x_ref away at up to ~2.6 m/s, far beyond what the
        valve-limited arm follows and, within a second, beyond its reach. The box is a virtual
        wall on the impedance state (Δx clamped, Δẋ set so x_ref rests on it) and the force
        integral is frozen on a clamped axis (conditional integration). It never acts in contact.
        """
        x_ref = x_d - self.imp.dx
        clamped = (x_ref < self.ws_min) | (x_ref > self.ws_max)
        if clamped.any():
            self.imp.dx = np.where(clamped, x_d - np.clip(x_ref, self.ws_min, self.ws_max), self.imp.dx)
            self.imp.dxdot = np.where(clamped, v_d, self.imp.dxdot)
        return clamped
