"""Tests of the discrete Levant differentiator (kiro_hydraulic/control/soed.py).

Constants are taken from the theory (errors O(L τ³), O(L τ²), O(L τ) for z0, z1, z2; O(L^{1/3} ε^{2/3})
for z1 under noise of size ε) with the factors measured for kappa = (2, 1.5, 1.1): on the sine set
below, max|z1 − q̇| / (L τ²) is 7.1 at L = |q⃛|max and 4.9 at L = 2|q⃛|max, the same for τ = 0.5, 1, 2 ms
(homogeneity); the bounds leave ~40 % headroom. Plain explicit Euler reaches 54–254 L τ².
"""

import numpy as np
import pytest

from kiro_hydraulic.control.soed import LevantDifferentiator

AMP = np.array([0.5, 1.0, 0.2])  # rad
OMEGA = np.array([2.0, 1.0, 5.0])  # rad/s
OFFSET = np.array([0.1, -0.3, 1.0])  # rad
JERK_MAX = AMP * OMEGA**3  # max |q⃛|, rad/s³


def signals(t):
    ph = np.outer(t, OMEGA)
    return AMP * np.sin(ph) + OFFSET, AMP * OMEGA * np.cos(ph), -AMP * OMEGA**2 * np.sin(ph)


def run(diff, q):
    z = [diff.step(qk) for qk in q]
    return tuple(np.array([zk[i] for zk in z]) for i in range(3))


def test_sine_accuracy_orders():
    """After the transient the errors are inside c·L τ^{3−i} with c from the homogeneous theory."""
    dt = 1e-3
    L = JERK_MAX.copy()  # tightest admissible bound
    t = np.arange(int(12.0 / dt)) * dt
    q, qd, qdd = signals(t)
    d = LevantDifferentiator(3, L, dt)
    d.reset(q[0], qd[0], qdd[0])
    z0, z1, z2 = run(d, q)
    s = t > 6.0
    assert np.all(np.abs(z0[s] - q[s]).max(0) <= 15.0 * L * dt**3)  # measured 9.6
    assert np.all(np.abs(z1[s] - qd[s]).max(0) <= 10.0 * L * dt**2)  # measured 7.1
    assert np.all(np.abs(z2[s] - qdd[s]).max(0) <= 6.0 * L * dt)  # measured 4.3


def test_accuracy_scales_with_tau_squared():
    """Halving τ divides the velocity error by four (the τ² order, not just 'small')."""
    L = 2.0 * JERK_MAX
    err = []
    for dt in (1e-3, 5e-4):
        t = np.arange(int(10.0 / dt)) * dt
        q, qd, qdd = signals(t)
        d = LevantDifferentiator(3, L, dt)
        d.reset(q[0], qd[0], qdd[0])
        _, z1, _ = run(d, q)
        err.append(np.abs(z1[t > 5.0] - qd[t > 5.0]).max(0))
    np.testing.assert_allclose(err[0] / err[1], 4.0, rtol=0.05)


def test_euler_discretisation_misses_the_bound():
    """The same bound fails for explicit Euler: the Taylor term is what buys O(L τ²)."""
    dt = 1e-3
    L = JERK_MAX.copy()
    t = np.arange(int(12.0 / dt)) * dt
    q, qd, qdd = signals(t)
    d = LevantDifferentiator(3, L, dt, taylor=False)
    d.reset(q[0], qd[0], qdd[0])
    _, z1, _ = run(d, q)
    s = t > 6.0
    assert np.all(np.abs(z1[s] - qd[s]).max(0) > 3.0 * 10.0 * L * dt**2)


def test_finite_time_convergence_from_wrong_state():
    """From a wrong state the velocity error enters the 10 L τ² band at a time that does not depend
    on τ (finite-time convergence: an exponentially converging observer would need log(16) more time
    constants to enter a band 16 times narrower) and stays there."""
    L = 2.0 * JERK_MAX
    entry = []
    for dt in (1e-3, 2.5e-4):
        t = np.arange(int(12.0 / dt)) * dt
        q, qd, _ = signals(t)
        d = LevantDifferentiator(3, L, dt)
        d.reset(q[0] + 0.5, qd[0] + 3.0, np.zeros(3))
        _, z1, _ = run(d, q)
        bad = np.abs(z1 - qd) > 10.0 * L * dt**2
        assert not bad[-1].any()
        last_bad = np.array([t[np.nonzero(bad[:, j])[0][-1]] for j in range(3)])
        entry.append(last_bad)
    # measured entry times 1.72, 3.36, 0.79 s for both steps
    assert np.all(entry[0] < 5.0)
    np.testing.assert_allclose(entry[0], entry[1], rtol=0.03)


def test_quantised_input_beats_backward_difference():
    """Quantisation 1e-5 rad: SOED velocity error is O(L^{1/3} ε^{2/3}) and well below the backward
    difference, whose error is ~ε/τ (measured RMS 0.4e-3, 0.25e-3, 0.9e-3 vs ~4.1e-3 rad/s)."""
    dt, quant = 1e-3, 1e-5
    L = 2.0 * JERK_MAX
    t = np.arange(int(12.0 / dt)) * dt
    q, qd, _ = signals(t)
    qm = np.round(q / quant) * quant
    d = LevantDifferentiator(3, L, dt)
    d.reset(qm[0], qd[0], np.zeros(3))
    _, z1, _ = run(d, qm)
    bd = np.vstack([qd[:1], np.diff(qm, axis=0) / dt])
    s = t > 5.0
    rms_soed = np.sqrt(((z1[s] - qd[s]) ** 2).mean(0))
    rms_bd = np.sqrt(((bd[s] - qd[s]) ** 2).mean(0))
    assert np.all(rms_soed < 0.5 * rms_bd)
    assert np.all(np.abs(z1[s] - qd[s]).max(0) < 3.0 * L ** (1 / 3) * quant ** (2 / 3))  # measured ≤ 1.7


@pytest.mark.parametrize("L", [1.0, 30.0])
def test_constant_signal_residual(L):
    """No chatter beyond the homogeneous limit cycle: for q = const the residual of z1 is a fixed
    multiple of L τ² (measured 3.80) and shrinks 4x when τ halves; it does not go to zero, which
    no explicit sign-based discretisation can do (z2 keeps switching by ±τκ2)."""
    res = []
    for dt in (1e-3, 5e-4):
        d = LevantDifferentiator(2, L, dt)
        d.reset([0.0, 0.0])
        q = np.array([0.3, -1.2])
        z = [d.step(q) for _ in range(int(15.0 / dt))]
        tail = z[-int(3.0 / dt):]
        z0 = np.array([zk[0] for zk in tail])
        z1 = np.array([zk[1] for zk in tail])
        z2 = np.array([zk[2] for zk in tail])
        assert np.abs(z0 - q).max() <= 5.0 * L * dt**3
        assert np.abs(z1).max() <= 5.0 * L * dt**2
        assert np.abs(z2).max() <= 2.0 * 1.1 * L * dt * (1 + 1e-9)
        res.append(np.abs(z1).max())
    np.testing.assert_allclose(res[0] / res[1], 4.0, rtol=0.05)


def test_per_joint_lipschitz_and_reset_shapes():
    d = LevantDifferentiator(3, [1.0, 8.0, 27.0], 1e-3)
    np.testing.assert_allclose(d.k0, 2.0 * np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(d.k1, 1.5 * np.sqrt([1.0, 8.0, 27.0]))
    np.testing.assert_allclose(d.k2, 1.1 * np.array([1.0, 8.0, 27.0]))
    d.reset(1.0, v0=[0.5, 0.0, 0.0])
    z0, z1, z2 = d.step(np.full(3, 2.0))
    # the first call returns the reset state (the estimate for the instant of this sample) ...
    np.testing.assert_array_equal(z0, np.ones(3))
    np.testing.assert_array_equal(z1, [0.5, 0.0, 0.0])
    np.testing.assert_array_equal(z2, np.zeros(3))
    # ... and the sample moves the next estimate towards it, fastest where L is largest
    z0b, _, _ = d.step(np.full(3, 2.0))
    assert np.all(z0b > 1.0) and z0b[2] > z0b[1]
    with pytest.raises(ValueError):
        LevantDifferentiator(3, 0.0, 1e-3)


@pytest.mark.parametrize("taylor", [True, False])
def test_compiled_one_step_map_equals_the_numpy_formulas(taylor):
    """soed_step (numba) against the numpy expressions it replaces, over a noisy sine run."""
    from kiro_hydraulic.control.soed import soed_step

    def spow(x, p):
        return np.abs(x) ** p * np.sign(x)

    rng = np.random.default_rng(5)
    d = LevantDifferentiator(3, JERK_MAX, 1e-3, taylor=taylor)
    t = np.arange(2000) * 1e-3
    q = signals(t)[0] + 1e-4 * rng.normal(size=(t.size, 3))
    z0, z1, z2 = q[0].copy(), np.zeros(3), np.zeros(3)
    for qk in q:
        v0 = -d.k0 * spow(z0 - qk, 2.0 / 3.0) + z1
        v1 = -d.k1 * spow(z1 - v0, 0.5) + z2
        ref = (z0 + d.dt * v0 + (0.5 * d.dt * d.dt * z2 if taylor else 0.0), z1 + d.dt * v1,
               z2 - d.dt * d.k2 * np.sign(z2 - v1))
        got = soed_step(z0, z1, z2, qk, d.k0, d.k1, d.k2, d.dt, taylor)
        for a, b in zip(got, ref, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        z0, z1, z2 = ref


@pytest.mark.parametrize("missed", [4, 19])
def test_a_gap_in_the_samples_is_carried_over_by_the_taylor_prediction(missed):
    """Samples missed (a realtime estimator steps once across a stall): with ``gap`` the estimate at the next
    sample is that of its own time, within the second-order Taylor error of the skipped span, h³/6 |q⃛| for z0
    and h²/2 |q⃛| for z1, plus the steady errors carried over it; without it the estimator reads the sample as one period
    after the last and its velocity estimate jumps by the whole displacement over the gap."""
    dt = 1e-3
    L = JERK_MAX.copy()
    t = np.arange(int(8.0 / dt)) * dt
    q, qd, qdd = signals(t)
    skip = int(6.0 / dt)
    errs = {}
    for with_gap in (True, False):
        d = LevantDifferentiator(3, L, dt)
        d.reset(q[0], qd[0], qdd[0])
        for k in range(skip):
            d.step(q[k])
        k = skip + missed  # samples skip .. skip + missed - 1 never arrive
        z0, z1, _ = d.step(q[k], (missed + 1) * dt if with_gap else None)
        errs[with_gap] = (np.abs(z0 - q[k]), np.abs(z1 - qd[k]))
    h = missed * dt
    e0, e1 = errs[True]
    # the Taylor remainder over h, plus the carried estimates' own steady errors (test_sine_accuracy_orders'
    # bounds: z1 10 L τ², z2 6 L τ) propagated over h, plus the steady error of the sample's own step
    assert np.all(e0 <= JERK_MAX * h**3 / 6 + h * 10.0 * L * dt**2 + h**2 / 2 * 6.0 * L * dt + 15.0 * L * dt**3), e0
    assert np.all(e1 <= JERK_MAX * h**2 / 2 + h * 6.0 * L * dt + 10.0 * L * dt**2), e1
    assert np.all(errs[False][0] > 10 * e0 + 1e-9)  # without it: off by the motion over the gap


def test_a_gap_of_one_period_is_an_ordinary_step():
    d1, d2 = LevantDifferentiator(1, 100.0, 1e-3), LevantDifferentiator(1, 100.0, 1e-3)
    for k in range(50):
        q = np.sin(0.01 * k)
        assert np.array_equal(d1.step([q])[1], d2.step([q], 1e-3)[1])
