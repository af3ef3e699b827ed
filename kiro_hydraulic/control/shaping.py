"""Shaping function φ (paper eq. 48–49) and the fading set point after a contact loss (§3.3, Fig. 4).

Positions in mm, velocities in mm/s, accelerations in mm/s², Cartesian base frame, 3 axes; forces in N.

Shaping (reading of eq. 48, docs/equations.md §5; the paper's ψ is read as ζ)::

    ζ_i = (Δp_i − Δx_s,i) sign(F_d,i),       Δp = x_c − x   (set point minus measured position)
    φ_i = 1                              if F_d,i ζ_i ≥ 0
        = ½ (1 + cos(π ζ_i / d_max,i))   if F_d,i ζ_i < 0 and 0 < |ζ_i| < d_max,i
        = 0                              otherwise (F_d,i ζ_i < 0 and |ζ_i| ≥ d_max,i)

and φ_i = 1 on axes with F_d,i = 0. Since F_d,i ζ_i = |F_d,i| (Δp_i − Δx_s,i), the port is fully open
while the tool is at least Δx_s behind the set point, fades out over the next d_max and is closed once
the tool is more than d_max − Δx_s past it along the force direction. φ is continuous in Δp (1 at
ζ = 0, 0 at |ζ| = d_max). It multiplies the tank port (κ_ρ = φ κ, see tank.py).

Fading set point (design of the Fig. 4 flowchart, which the text does not give):

* while β = 1 (no detection) x_c = x_d is passed through;
* at the first β = 0 it latches x_contact per force axis from the measured position and the position
  ``delay_s`` earlier: if the tool has moved further along sign(F_d) during the delay (it is running
  away into free space), the earlier position is taken, otherwise the current one;
  x_fade,i = x_contact,i − ε_set,i sign(F_d,i). Axes without desired force are frozen at the value
  x_d had at detection (a protective stop, no new motion there);
* x_c then blends from the still-running x_d to x_fade with the quintic s(τ) = 10τ³ − 15τ⁴ + 6τ⁵,
  τ = (t − t_det)/fade_time_s: x_c = (1 − s) x_d + s x_fade. s, s′, s″ vanish at τ = 0 and s′, s″ at
  τ = 1, so x_c is C² (in particular C¹) across both ends and ends exactly at x_fade, at rest.
"""

from __future__ import annotations

from collections import deque

import numpy as np


def shaping_phi(delta_p_mm, F_d, dx_s_mm, d_max_mm) -> np.ndarray:
    """φ (3,) of eq. (48) from Δp = x_c − x [mm], F_d [N], Δx_s [mm] and d_max > 0 [mm]."""
    dp = np.asarray(delta_p_mm, dtype=float)
    F_d = np.broadcast_to(np.asarray(F_d, dtype=float), dp.shape)
    dx_s = np.broadcast_to(np.asarray(dx_s_mm, dtype=float), dp.shape)
    d_max = np.broadcast_to(np.asarray(d_max_mm, dtype=float), dp.shape)
    if np.any(d_max <= 0.0):
        raise ValueError("d_max must be > 0")
    zeta = (dp - dx_s) * np.sign(F_d)
    blend = 0.5 * (1.0 + np.cos(np.pi * zeta / d_max))
    open_ = F_d * zeta >= 0.0
    fading = ~open_ & (np.abs(zeta) > 0.0) & (np.abs(zeta) < d_max)
    phi = np.where(open_, 1.0, np.where(fading, blend, 0.0))
    return np.where(F_d == 0.0, 1.0, phi)


def _quintic(tau: float) -> tuple[float, float, float]:
    """s, ds/dτ, d²s/dτ² of 10τ³ − 15τ⁴ + 6τ⁵ on [0, 1] (clamped outside)."""
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    tau = max(tau, 0.0)
    return (
        tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau),
        30.0 * tau * tau * (1.0 - tau) ** 2,
        60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau),
    )


class FadingSetpoint:
    """Commanded impedance set point x_c: x_d before detection, a C² fade to x_fade after."""

    def __init__(self, F_d, eps_set_mm, fade_time_s: float, dt: float, delay_s: float = 0.010) -> None:
        """F_d [N] (3,); eps_set_mm ≥ 0 (3,) or scalar; fade_time_s > 0; dt: update period [s];
        delay_s: look-back of the position comparison [s] (rounded to whole steps, ≥ 1)."""
        if fade_time_s <= 0.0 or dt <= 0.0:
            raise ValueError("fade_time_s and dt must be > 0")
        self.F_d = np.asarray(F_d, dtype=float)
        self.eps = np.broadcast_to(np.asarray(eps_set_mm, dtype=float), self.F_d.shape).copy()
        self.fade_time_s = float(fade_time_s)
        self.delay_steps = max(1, round(delay_s / dt))
        self.reset()

    def reset(self) -> None:
        self._hist: deque = deque(maxlen=self.delay_steps + 1)
        self.detected = False
        self.t_detect: float | None = None
        self.x_contact: np.ndarray | None = None
        self.x_fade: np.ndarray | None = None

    def update(self, t: float, beta: int, x_d, xdot_d, xddot_d, x_meas) -> tuple[np.ndarray, ...]:
        """One step at time t [s] with the tank's β, desired (x_d, ẋ_d, ẍ_d) and measured position.

        Returns (x_c, ẋ_c, ẍ_c). Call every control step (the delay line needs every sample)."""
        x_d, xdot_d, xddot_d = (np.asarray(a, dtype=float) for a in (x_d, xdot_d, xddot_d))
        x_meas = np.asarray(x_meas, dtype=float)
        self._hist.append(x_meas.copy())
        if not self.detected and beta == 0:
            self._latch(t, x_d, x_meas)
        if not self.detected:
            return x_d.copy(), xdot_d.copy(), xddot_d.copy()
        s, ds, dds = _quintic((t - self.t_detect) / self.fade_time_s)
        T = self.fade_time_s
        gap = self.x_fade - x_d
        x_c = x_d + s * gap
        xdot_c = (1.0 - s) * xdot_d + ds / T * gap
        xddot_c = (1.0 - s) * xddot_d - 2.0 * ds / T * xdot_d + dds / T**2 * gap
        return x_c, xdot_c, xddot_c

    def _latch(self, t: float, x_d: np.ndarray, x_meas: np.ndarray) -> None:
        x_old = self._hist[0]  # delay_steps earlier (or the oldest sample available)
        direction = np.sign(self.F_d)
        running_away = (x_meas - x_old) * direction > 0.0
        contact = np.where(running_away, x_old, x_meas)
        force_axes = direction != 0.0
        self.x_contact = np.where(force_axes, contact, x_meas)
        self.x_fade = np.where(force_axes, contact - self.eps * direction, x_d)
        self.detected, self.t_detect = True, float(t)
