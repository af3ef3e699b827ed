"""A run's signals in plotting units, from a kiro bag or from a sweep point's overlay file.

Units: time t [s]; positions [mm] (base frame); force [N]; tank energy [J]; β, φ in {0, 1}.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from kiro_hydraulic import topics as T


@dataclass
class Run:
    """One run: signals on a common time base plus what the legends and markers need."""

    label: str
    controller: str
    scenario: str
    t: np.ndarray  # [s]
    x: np.ndarray  # tool position, (n, 3) [mm]; may be (n, 1) (x only) for sweep points
    x_desired: np.ndarray  # [mm], same shape as x
    wall_x: np.ndarray  # wall position along x [mm]
    force: np.ndarray  # contact force F_x [N]
    energy: np.ndarray  # tank energy [J]
    beta: np.ndarray
    phi: np.ndarray
    loss_time_s: float
    force_desired_n: float
    T_u_j: float
    T_l_j: float
    gains: tuple[float, float] = (float("nan"), float("nan"))  # (K_pf, K_if)
    summary: dict = field(default_factory=dict)
    param_changes: list[tuple[float, str]] = field(default_factory=list)  # live changes: (sim time [s], what)

    @property
    def detection_time_s(self) -> float | None:
        idx = np.flatnonzero(self.beta < 0.5)
        return float(self.t[idx[0]]) if len(idx) else None


def _params(meta: dict) -> dict:
    try:
        return yaml.safe_load(meta["config_yaml"])["/**"]["ros__parameters"]
    except (KeyError, TypeError, yaml.YAMLError):
        return {}


def run_from_bag(path: str | Path, label: str | None = None) -> Run:
    """Read a ``kiro sim`` / ``kiro run`` bag (see :func:`kiro_hydraulic.sim.recording.load_signals`)."""
    from kiro_hydraulic.sim.bag_summary import summary_of
    from kiro_hydraulic.sim.recording import load_signals

    sig, meta = load_signals(path)
    params = _params(meta)
    tank_p = params.get("tank", {})
    imp = params.get("impedance", {})
    tt = sig["t_" + T.TANK_STATE]
    tank = sig[T.TANK_STATE]
    t = sig["t_" + T.EE_POSE]

    def on_t(name, values):
        tn = sig["t_" + name]
        if len(tn) == len(t) and np.allclose(tn, t):
            return values
        values = np.asarray(values, dtype=float)
        if values.ndim == 1:
            return np.interp(t, tn, values)
        return np.column_stack([np.interp(t, tn, values[:, i]) for i in range(values.shape[1])])

    col = T.TANK_STATE_LABELS.index
    energy = on_t(T.TANK_STATE, tank[:, col("energy_J")]) if len(tt) else np.zeros_like(t)
    beta = on_t(T.TANK_STATE, tank[:, col("beta")]) if len(tt) else np.ones_like(t)
    phi = on_t(T.TANK_STATE, tank[:, col("phi")]) if len(tt) else np.ones_like(t)
    controller = meta.get("controller", "?")
    gains = (_first(imp.get("K_pf")), _first(imp.get("K_if")))
    return Run(
        label=label or f"{controller} ({Path(path).stem})",
        controller=controller,
        scenario=meta.get("scenario", "?"),
        t=t,
        x=sig[T.EE_POSE] * 1e3,
        x_desired=on_t(T.EE_POSE_DESIRED, sig[T.EE_POSE_DESIRED]) * 1e3,
        wall_x=on_t(T.WALL_POSITION, sig[T.WALL_POSITION]) * 1e3,
        force=on_t(T.WRENCH, sig[T.WRENCH][:, 0]),
        energy=energy, beta=beta, phi=phi,
        loss_time_s=float(meta["contact_loss_time_s"]),
        force_desired_n=float(json.loads(meta["force_desired_n"])[0]),
        T_u_j=float(tank_p.get("T_u_j", np.nan)),
        T_l_j=float(tank_p.get("T_l_j", np.nan)),
        gains=gains,
        summary=summary_of(path, sig, meta)[0],
        param_changes=param_changes(path),
    )


def param_changes(path: str | Path) -> list[tuple[float, str]]:
    """Live parameter changes of a graph bag: (sim time of the period it took effect [s], "name = value, ...")
    from the ``<node>: parameters`` statuses on /diagnostics (nodes/live.py)."""
    from kiro_hydraulic.bag import read_messages

    out = []
    for _, _, _, _, msg in read_messages(path, topics=[T.DIAGNOSTICS]):
        for st in msg.status:
            if st.name.endswith(": parameters") and st.message.startswith("applied at sim time"):
                out.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, st.message.split(": ", 1)[-1]))
    return out


def run_from_point(npz: str | Path, summary: dict, label: str) -> Run:
    """A sweep point from its ``<key>.npz`` overlay file and its summary."""
    d = np.load(npz)
    return Run(
        label=label, controller=summary.get("controller", "?"), scenario=summary.get("scenario", "?"),
        t=d["t"], x=d["x"] * 1e3, x_desired=d["x_desired"] * 1e3, wall_x=d["wall_x"] * 1e3,
        force=d["force_x"], energy=d["tank_energy"], beta=d["beta"], phi=d["phi"],
        loss_time_s=float(d["loss_time_s"]), force_desired_n=float(d["force_desired_n"]),
        T_u_j=float(d["T_u_j"]), T_l_j=float(d["T_l_j"]),
        gains=(float(summary["K_pf"]), float(summary["K_if"])), summary=summary,
    )


def _first(v) -> float:
    if isinstance(v, (list, tuple)) and v:
        return float(v[0])
    return float(v) if isinstance(v, (int, float)) else float("nan")
