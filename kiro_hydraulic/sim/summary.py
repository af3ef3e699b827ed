"""The run summary: the paper's behaviours as numbers, computed the same way from any bag.

Definitions (x is the tool position along the contact normal, +x; times in s, lengths in mm):

* ``detection_time_s``: first sample with β = 0 (null if none);
* ``recontact_time_s``: first sample in contact (F along F_d ≥ 5 % |F_d|) after the physical loss
  ``contact_lost_time_s`` (null if contact was never lost, or never regained);
* ``max_shift_after_detection_mm``: max |x(t) − x(t_det)| for t ≥ t_det (null without detection);
* ``force_rmse_contact_N``: RMS of F_x − F_d,x over the steady-contact window
  ``[t_loss − FORCE_WINDOW_S, t_loss)``, reported as ``force_window_s``;
* ``tracking_rmse_mm``: RMS of the y and z tool position errors against x_d over the same window.

``contact_loss_time_s`` is the scenario's scheduled wall event; the physical metrics (when contact was
really lost, the detection lag, the travel after the loss, false detection, the first-contact peak;
``recontact_time_s`` counts only after a physical loss) are defined in
:mod:`kiro_hydraulic.sim.contact_metrics`.
"""

from __future__ import annotations

import json

import numpy as np
import yaml

from kiro_hydraulic import topics as T
from kiro_hydraulic.sim.contact_metrics import KEYS as CONTACT_KEYS
from kiro_hydraulic.sim.contact_metrics import contact_metrics

FORCE_WINDOW_S = 3.0


def summarize(sig: dict[str, np.ndarray], meta: dict[str, str]) -> dict:
    """Summary dict from :func:`kiro_hydraulic.sim.recording.load_signals`-style signals."""
    t_loss = float(meta["contact_loss_time_s"])
    F_d = np.asarray(json.loads(meta["force_desired_n"]), dtype=float)
    t = sig["t_" + T.WRENCH]
    F = sig[T.WRENCH]
    tx, x = sig["t_" + T.EE_POSE], sig[T.EE_POSE] * 1e3
    td, x_d = sig["t_" + T.EE_POSE_DESIRED], sig[T.EE_POSE_DESIRED] * 1e3
    tt, tank = sig["t_" + T.TANK_STATE], sig[T.TANK_STATE]

    beta = tank[:, T.TANK_STATE_LABELS.index("beta")] if len(tank) else np.ones(0)
    det_idx = np.flatnonzero(beta < 0.5)
    t_det = float(tt[det_idx[0]]) if len(det_idx) else None
    shift = None
    if t_det is not None:
        after = tx >= t_det - 1e-9
        shift = float(np.max(np.abs(x[after, 0] - x[after, 0][0])))
    arming = _arming_rule(meta)
    armed = np.flatnonzero(tank[:, T.TANK_STATE_LABELS.index("armed")] > 0.5) if len(tank) else []
    x_on_t = np.array([np.interp(t, tx, x[:, i]) for i in range(3)]).T if len(tx) else np.zeros((len(t), 3))
    phys = contact_metrics(t, F, x_on_t, F_d[:3], detection_time_s=t_det,
                           arm_time_s=float(tt[armed[0]]) if len(armed) else None,
                           arm_band=arming[0], arm_dwell_s=arming[1], event_time_s=t_loss)
    window = (t >= t_loss - FORCE_WINDOW_S - 1e-9) & (t < t_loss - 1e-9)
    force_rmse = _rms(F[window, 0] - F_d[0]) if window.any() else None
    wx = (tx >= t_loss - FORCE_WINDOW_S - 1e-9) & (tx < t_loss - 1e-9)
    xd_on_x = np.array([np.interp(tx[wx], td, x_d[:, i]) for i in range(3)]).T if wx.any() else np.zeros((0, 3))
    return {
        "scenario": meta["scenario"],
        "controller": meta["controller"],
        "contact_loss_time_s": t_loss,
        "detection_time_s": _round(t_det, 6),
        "recontact_time_s": _round(phys["recontact_time_s"], 6),
        "max_shift_after_detection_mm": _round(shift, 3),
        "force_rmse_contact_N": _round(force_rmse, 4),
        "force_window_s": [round(t_loss - FORCE_WINDOW_S, 6), t_loss],
        "tracking_rmse_mm": {
            "y": _round(_rms(x[wx, 1] - xd_on_x[:, 1]) if wx.any() else None, 3),
            "z": _round(_rms(x[wx, 2] - xd_on_x[:, 2]) if wx.any() else None, 3),
        },
        "max_force_N": _round(float(np.max(F[:, 0])) if len(F) else None, 3),
        **{k: _round_metric(k, phys[k]) for k in CONTACT_KEYS if k != "recontact_time_s"},
    }


def _arming_rule(meta: dict[str, str]) -> tuple[tuple[float, float], float]:
    """(tank.arm_band, tank.arm_dwell_s) of the run's configuration (config/kiro.yaml's values if the bag has none)."""
    try:
        tank = yaml.safe_load(meta["config_yaml"])["/**"]["ros__parameters"]["tank"]
        return (float(tank["arm_band"][0]), float(tank["arm_band"][1])), float(tank["arm_dwell_s"])
    except (KeyError, TypeError, IndexError, ValueError, yaml.YAMLError):
        return (0.5, 1.5), 1.0


def _round_metric(key: str, v):
    """Times to the µs, fractions to 1e-4, mm / ms / N to 1e-3; bools and None unchanged."""
    if v is None or isinstance(v, bool):
        return v
    return round(float(v), 6 if key.endswith("_s") else 4 if key.endswith("_frac") else 3)


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def _round(v: float | None, nd: int) -> float | None:
    return None if v is None else round(v, nd)


def signals_from_trace(tr) -> dict[str, np.ndarray]:
    """The same signal dict as a bag gives, straight from an engine :class:`Trace`."""
    tank = np.column_stack([tr.tank_energy, tr.switches, tr.tank_flags])
    sig = {T.WRENCH: tr.wrench, T.EE_POSE: tr.x, T.EE_POSE_DESIRED: tr.x_desired,
           T.EE_POSE_COMMANDED: tr.x_ref, T.TANK_STATE: tank, T.WALL_POSITION: tr.wall_x}
    for name in list(sig):
        sig["t_" + name] = tr.t
    return sig
