"""Run summaries as tables: Markdown for people, CSV for tools.

Columns (units in the headers): detection time and its delay after the contact loss, re-contact
time, position shift after detection, force RMSE in steady contact, y/z tracking RMSE, peak force;
then the physical contact metrics: when contact was really lost (F/T), the detection lag after it, the
tool's forward travel after it, false detection, the first-contact peak force and the arming time.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

# (header, summary key or callable) — a None value prints as "-" (Markdown) or "" (CSV)
METRIC_COLUMNS = [
    ("detection_time_s", lambda s: s.get("detection_time_s")),
    ("detection_delay_ms", lambda s: None if s.get("detection_time_s") is None
     else round(1e3 * (s["detection_time_s"] - s["contact_loss_time_s"]), 3)),
    ("recontact_time_s", lambda s: s.get("recontact_time_s")),
    ("max_shift_after_detection_mm", lambda s: s.get("max_shift_after_detection_mm")),
    ("force_rmse_contact_N", lambda s: s.get("force_rmse_contact_N")),
    ("tracking_rmse_y_mm", lambda s: (s.get("tracking_rmse_mm") or {}).get("y")),
    ("tracking_rmse_z_mm", lambda s: (s.get("tracking_rmse_mm") or {}).get("z")),
    ("max_force_N", lambda s: s.get("max_force_N")),
    # physical contact metrics (kiro_hydraulic.sim.contact_metrics)
    ("contact_lost_time_s", lambda s: s.get("contact_lost_time_s")),
    ("detection_lag_ms", lambda s: s.get("detection_lag_ms")),
    ("forward_travel_after_loss_mm", lambda s: s.get("forward_travel_after_loss_mm")),
    ("false_detection", lambda s: s.get("false_detection")),
    ("first_contact_peak_force_N", lambda s: s.get("first_contact_peak_force_N")),
    ("arm_time_s", lambda s: s.get("arm_time_s")),
]


def rows(summaries: list[dict], lead: list[tuple[str, object]]) -> tuple[list[str], list[list]]:
    """Header and rows: the ``lead`` columns (header, key or callable) then the metric columns."""
    cols = lead + METRIC_COLUMNS
    header = [h for h, _ in cols]
    body = [[(get(s) if callable(get) else s.get(get)) for _, get in cols] for s in summaries]
    return header, body


def markdown(header: list[str], body: list[list]) -> str:
    """A GitHub-flavoured Markdown table."""
    def cell(v):
        if v is None:
            return "-"
        return f"{v:g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in body]
    return "\n".join(lines) + "\n"


def csv_text(header: list[str], body: list[list]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows([["" if v is None else v for v in row] for row in body])
    return buf.getvalue()


def write_atomic(path: Path, text: str) -> Path:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path
