"""The inner loop's interface: what the engine and kiro_controller call, whichever law ``controller.inner`` names.

Per period t_k the law gets the measured joint angles q [rad], the estimator's velocity q̇ [rad/s], the
chamber pressures P1, P2 [Pa], the tool wrench [N, N·m] (base frame) and the outer loop's reference
(q_d [rad], q̇_d [rad/s], q̈_d [rad/s²]) and returns the six valve voltages [V], saturated. ``reset``
restarts its internal state (adaptive estimates, filters): at the start of a run, and whenever the valves
do not act (disabled, faulty encoders, a stale input), so nothing winds up.

A second law is a class with this interface, its name in ``config.INNER_LAWS`` and in :data:`LAWS`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from kiro_hydraulic.control.backstepping import BacksteppingController
from kiro_hydraulic.model.arm import KiroArm
from kiro_hydraulic.model.hydraulics import HydraulicParams


class InnerLaw(Protocol):
    """An inner control law (see the module docstring)."""

    def reset(self) -> None:
        """Restart the internal state."""

    def step(self, q, qd, p1, p2, wrench, q_d, qd_d, qdd_d) -> np.ndarray:
        """Valve voltages u_k [V] for one period."""


LAWS: dict[str, type] = {"backstepping": BacksteppingController}
"""``controller.inner`` -> the class, built as ``cls(cfg, arm, hp)``."""


def inner_law(cfg, arm: KiroArm, hp: HydraulicParams | None = None) -> InnerLaw:
    """The law ``controller.inner`` names, for ``arm`` and the hydraulics ``hp`` (None: from ``cfg``)."""
    return LAWS[cfg["controller.inner"]](cfg, arm, hp)
