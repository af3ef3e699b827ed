"""Levant second-order exact differentiator (SOED, paper eq. 28), discretised after Livne & Levant.

Continuous law (recursive form, signs restored, docs/equations.md §3), per joint::

    ż0 = v0,  v0 = −κ0 |z0 − q|^{2/3} sign(z0 − q) + z1
    ż1 = v1,  v1 = −κ1 |z1 − v0|^{1/2} sign(z1 − v0) + z2
    ż2 = −κ2 sign(z2 − v1)

with κ0 = k0 L^{1/3}, κ1 = k1 L^{1/2}, κ2 = k2 L, (k0, k1, k2) = ``kappa`` = (2, 1.5, 1.1) by default
(Levant 2003) and L ≥ |q⃛| a bound on the third derivative of the input.

Discretisation: the homogeneous discrete differentiator of Livne & Levant, "Proper discretization of
homogeneous differentiators", Automatica 50 (2014). With sampling step τ, the one-step map is::

    z0(k+1) = z0 + τ v0 + τ²/2 z2
    z1(k+1) = z1 + τ v1
    z2(k+1) = z2 − τ κ2 sign(z2 − v1)

where v0, v1 are the continuous corrections above evaluated at step k with q = q(t_k). The Taylor term
τ²/2 z2 keeps the map homogeneous, so the asymptotic accuracy of the continuous differentiator is
kept (Levant): without noise, for |q⃛| ≤ L,

    |z0 − q| = O(L τ³),   |z1 − q̇| = O(L τ²),   |z2 − q̈| = O(L τ),

reached in finite time from any initial state. With bounded measurement noise ε the errors are
O(ε), O(L^{1/3} ε^{2/3}), O(L^{2/3} ε^{1/3}). Plain explicit Euler (no τ²/2 z2 term) loses the
τ² velocity accuracy (it becomes O(τ) with a q̈-dependent constant); ``taylor=False`` gives that
scheme, kept only so tests can show the difference.

A sign-based discrete differentiator cannot sit exactly on its fixed point: for a constant input
z2 keeps switching by ±τκ2 and the estimates settle on a homogeneous limit cycle of size
|z1| ≈ 3.8 L τ², |z2| ≤ 2.2 L τ (measured, test/test_soed.py) — small, and scaling with τ as the
theory says, but not zero.

Units: q in rad (or any unit u); z0, z1, z2 in u, u/s, u/s². L in u/s³, dt in s. Vectorised over
``n`` joints; every joint may have its own L.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _spow(x, p):
    """Signed power |x|^p sign(x), elementwise (array x, float p)."""
    return np.abs(x) ** p * np.sign(x)


@njit(cache=True)
def soed_step(z0, z1, z2, q, k0, k1, k2, tau, taylor):
    """The one-step map of :meth:`LevantDifferentiator.step` (compiled): returns the new (z0, z1, z2)."""
    v0 = -k0 * _spow(z0 - q, 2.0 / 3.0) + z1
    v1 = -k1 * _spow(z1 - v0, 0.5) + z2
    z0_new = z0 + tau * v0
    if taylor:
        z0_new = z0_new + 0.5 * tau * tau * z2
    return z0_new, z1 + tau * v1, z2 - tau * k2 * np.sign(z2 - v1)


class LevantDifferentiator:
    """Discrete second-order exact differentiator for ``n`` independent signals.

    State: ``z0, z1, z2`` (arrays of length n) = estimates of q, q̇, q̈ at the sampling instant of the
    next call of :meth:`step`.
    """

    def __init__(
        self,
        n: int,
        lipschitz: float | np.ndarray,
        dt: float,
        kappa: tuple[float, float, float] = (2.0, 1.5, 1.1),
        *,
        taylor: bool = True,
    ) -> None:
        """n: number of signals; lipschitz: L ≥ |q⃛| [u/s³], scalar or (n,); dt: sampling step τ [s];
        kappa: (k0, k1, k2) of κ0 = k0 L^{1/3}, κ1 = k1 L^{1/2}, κ2 = k2 L; taylor: use the
        Livne–Levant Taylor term (True, default) or plain explicit Euler (False, comparison only)."""
        L = np.broadcast_to(np.asarray(lipschitz, dtype=float), (n,)).copy()
        if n < 1 or dt <= 0.0 or np.any(L <= 0.0):
            raise ValueError("need n >= 1, dt > 0 and lipschitz > 0")
        self.n = int(n)
        self.dt = float(dt)
        self.lipschitz = L
        self.k0 = kappa[0] * L ** (1.0 / 3.0)
        self.k1 = kappa[1] * L**0.5
        self.k2 = kappa[2] * L
        self.taylor = bool(taylor)
        self.z0 = np.zeros(n)
        self.z1 = np.zeros(n)
        self.z2 = np.zeros(n)

    def reset(self, q0, v0=None, a0=None) -> None:
        """Set the state to (q0, v0, a0); missing derivatives start at 0."""
        self.z0 = np.broadcast_to(np.asarray(q0, dtype=float), (self.n,)).copy()
        self.z1 = np.zeros(self.n) if v0 is None else np.broadcast_to(np.asarray(v0, float), (self.n,)).copy()
        self.z2 = np.zeros(self.n) if a0 is None else np.broadcast_to(np.asarray(a0, float), (self.n,)).copy()

    def step(self, q, gap: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Take the sample q(t_k) and return (z0, z1, z2) ≈ (q, q̇, q̈) at t_k.

        The returned estimate is the state predicted for t_k by the previous steps (it depends on
        q(t_0) … q(t_{k−1})); q(t_k) then drives the one-step map to the estimate for t_{k+1}. The
        accuracy orders in the module docstring refer to this pairing (estimate vs. truth at t_k).
        Returned arrays are copies.

        ``gap`` [s]: t_k − t_{k−1} when samples were missed (> dt). The previous step predicted t_{k−1} + dt;
        the state is carried over the rest of the gap, h = gap − dt, by the same Taylor prediction without a
        correction (z0 += h z1 + h²/2 z2, z1 += h z2): the estimate at t_k is then that of the time it is for.
        """
        q = np.asarray(q, dtype=float)
        if gap is not None and gap > self.dt:
            h = gap - self.dt
            self.z0 = self.z0 + h * self.z1 + 0.5 * h * h * self.z2
            self.z1 = self.z1 + h * self.z2
        out = (self.z0.copy(), self.z1.copy(), self.z2.copy())
        self.z0, self.z1, self.z2 = soed_step(self.z0, self.z1, self.z2, q, self.k0, self.k1, self.k2, self.dt,
                                              self.taylor)
        return out
