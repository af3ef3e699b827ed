"""Timing statistics of a node's loop: periods and latencies in bounded memory, summarised as percentiles."""

from __future__ import annotations

import numpy as np


class Samples:
    """Appended floats in bounded memory: every value up to ``cap``, then a uniform reservoir of ``cap``.

    Count, sum (``total``) and maximum stay exact; percentiles of a longer run are estimated from the
    reservoir (a soak at 1 kHz would otherwise keep every period: ~32 MB per 10 minutes and node, and
    a 1 Hz percentile over all of them that costs more every second: bench/bench_soak.py).
    """

    def __init__(self, cap: int = 1 << 16, seed: int = 0):
        self.cap = cap
        self.n = 0
        self.total = 0.0
        self.max = -np.inf
        self._a = np.empty(min(cap, 1024))
        self._rng = np.random.default_rng(seed)
        self._draws = np.empty(0, dtype=np.int64)

    def append(self, x: float) -> None:
        self.n += 1
        self.total += x
        if x > self.max:
            self.max = x
        if self.n <= self.cap:
            if self.n > len(self._a):
                self._a = np.concatenate([self._a, np.empty(min(len(self._a), self.cap - len(self._a)))])
            self._a[self.n - 1] = x
            return
        if not len(self._draws):
            self._draws = self._rng.random(4096)
        j = int(self._draws[-1] * self.n)
        self._draws = self._draws[:-1]
        if j < self.cap:
            self._a[j] = x

    def values(self) -> np.ndarray:
        return self._a[:min(self.n, self.cap)]

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        return iter(self.values().tolist())


class TimingStats:
    """Loop periods [s] (start to start, wall clock) and optional latencies [s] of one node."""

    def __init__(self, period_s: float):
        self.period = period_s
        self.periods = Samples()
        self.latencies = Samples(seed=1)
        self.missed = 0
        self._last: float | None = None

    def tick(self, now: float) -> None:
        if self._last is not None:
            self.periods.append(now - self._last)
        self._last = now

    def summary(self) -> dict:
        out = {"cycles": len(self.periods) + (self._last is not None), "missed_deadlines": self.missed}
        out.update(percentiles("period", self.periods))
        if self.latencies:
            out.update(percentiles("latency", self.latencies))
        return out


def percentiles(prefix: str, values) -> dict:
    if not len(values):
        return {}
    a = (values.values() if isinstance(values, Samples) else np.asarray(values)) * 1e3
    top = values.max * 1e3 if isinstance(values, Samples) else a.max()
    p50, p99 = np.percentile(a, (50, 99))
    return {f"{prefix}_p50_ms": round(float(p50), 4), f"{prefix}_p99_ms": round(float(p99), 4),
            f"{prefix}_max_ms": round(float(top), 4)}

