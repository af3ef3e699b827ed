"""A bag's summary with what the bag says about itself: complete or not, samples lost on the way.

:func:`summarize_bag` = verify and read the bag (:func:`~kiro_hydraulic.sim.recording.load_signals`),
:func:`~kiro_hydraulic.sim.summary.summarize`, then

* ``complete`` (bool) and, when false, ``incomplete_reason``: a bag is complete when its writer
  closed it with a ``kiro_run_end`` record saying so (the engine's writer: every period of the run
  written; the recorder: closed cleanly) and, for a recorder bag, its signals reach the end of the
  run (``scenario.duration_s`` of the recorded configuration, within two periods);
* ``warnings``: one line per 1 kHz signal topic with gaps in its stamps (samples missing).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import read_metadata

KHZ_TOPICS = frozenset(t.name for t in T.TOPICS if t.rate == "1 kHz")
"""The data topics published every period (not /clock: only in lockstep)."""


def summarize_bag(path: str | Path) -> tuple[dict, list[str]]:
    """``(summary, warnings)`` of the kiro bag ``path``; ValueError (one line) for a bag that cannot be used."""
    from kiro_hydraulic.sim.recording import load_signals

    sig, meta = load_signals(path)
    return summary_of(path, sig, meta)


def summary_from_bag(bag: Path, cfg=None) -> dict:
    """The bag's summary (complete or not), with the recorder's lost samples per 1 kHz topic given ``cfg``."""
    summary, warnings = summarize_bag(bag)
    if warnings:
        summary["warnings"] = warnings
    if cfg is not None:
        expected = int(round(float(cfg["scenario.duration_s"]) / float(cfg["plant.dt_s"]))) + 1
        every = T.aux_every(cfg["graph.mode"], float(cfg["graph.realtime_aux_rate_hz"]), float(cfg["plant.dt_s"]))
        losses = recorder_losses(bag, expected, every)
        if losses is not None:
            summary["recorded_samples"] = losses
            summary["lost_samples"] = sum(v["lost"] for v in losses.values())
    return summary


def summary_of(path: str | Path, sig: dict, meta: dict) -> tuple[dict, list[str]]:
    """:func:`summarize_bag` for signals already read from ``path``."""
    from kiro_hydraulic.sim.recording import END_NAME
    from kiro_hydraulic.sim.summary import summarize

    summary = summarize(sig, meta)
    end = read_metadata(path, END_NAME)
    complete, reason = completion(end, sig, meta)
    summary["complete"] = complete
    if not complete:
        summary["incomplete_reason"] = reason
    warnings = [f"{path}: 1 kHz topic '{topic}' has {n} gap(s), {missing} sample(s) missing"
                for topic, (n, missing) in stamp_gaps(sig, _dt(meta)).items()]
    return summary, warnings


def _dt(meta: dict) -> float:
    try:
        dt = float(meta.get("dt_s", "0.001"))
    except ValueError:
        return 1e-3
    return dt if np.isfinite(dt) and dt > 0 else 1e-3


def run_params(meta: dict) -> dict:
    """The recorded configuration's ``ros__parameters`` (empty if missing or unreadable)."""
    try:
        tree = yaml.safe_load(meta["config_yaml"])["/**"]["ros__parameters"]
    except (KeyError, TypeError, yaml.YAMLError):
        return {}
    return tree if isinstance(tree, dict) else {}


def completion(end: dict | None, sig: dict, meta: dict) -> tuple[bool, str | None]:
    """``(complete, reason)`` from the ``kiro_run_end`` record and the signals' time span."""
    if end is None:
        return False, ("no 'kiro_run_end' record: the recording was not closed cleanly "
                       "(the run or its recorder crashed or was killed)")
    if end.get("complete") != "true":
        return False, end.get("reason") or "the run did not finish"
    if end.get("source") == "recorder":
        try:
            duration = float(run_params(meta)["scenario"]["duration_s"])
        except (KeyError, TypeError, ValueError):
            return True, None
        t = sig.get("t_" + T.WRENCH, np.zeros(0))
        t_end = float(t.max()) if len(t) else 0.0
        if t_end < duration - 2 * _dt(meta):
            return False, (f"the signals end at {t_end:.3f} s of the run's {duration:g} s "
                           "(the graph was stopped before the end)")
    return True, None


def stamp_gaps(sig: dict, dt: float) -> dict[str, tuple[int, int]]:
    """``{topic: (gaps, missing samples)}`` for the 1 kHz signal topics whose stamps skip periods."""
    out = {}
    for name in sorted(KHZ_TOPICS):
        t = sig.get("t_" + name)
        if t is None or len(t) < 2:
            continue
        steps = np.round(np.diff(np.sort(t)) / dt)
        if name in T.AUX_TOPICS:  # published every n periods in realtime (graph.realtime_aux_rate_hz)
            steps = np.round(steps / max(1.0, float(np.median(steps))))
        missing = steps[steps > 1] - 1
        if len(missing):
            out[name] = (int(len(missing)), int(missing.sum()))
    return out


def recorder_losses(path: str | Path, n_expected: int, aux_every: int = 1) -> dict | None:
    """Per 1 kHz topic of a recorder bag: ``{"recorded", "expected", "lost", "publisher_gaps"}`` from the
    recorder's ``kiro_run_end`` counts (None if the bag has no such record); ``n_expected`` periods, the
    :data:`topics.AUX_TOPICS` published every ``aux_every`` of them."""
    from kiro_hydraulic.sim.recording import END_NAME

    end = read_metadata(path, END_NAME)
    if end is None or "counts" not in end:
        return None
    try:
        counts, gaps = json.loads(end["counts"]), json.loads(end.get("gaps", "{}"))
    except ValueError:
        return None
    out = {}
    for topic, n in counts.items():
        if topic.lstrip("/") in KHZ_TOPICS:
            want = T.expected_count(n_expected, aux_every) if topic.lstrip("/") in T.AUX_TOPICS else n_expected
            out[topic] = {"recorded": int(n), "expected": want, "lost": max(0, want - int(n)),
                          "publisher_gaps": int(gaps.get(topic, 0))}
    return out
