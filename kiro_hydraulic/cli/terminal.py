"""What a person reads at the terminal: ``kiro run``'s progress on stderr, the summary table of ``kiro run``
and ``kiro sim`` on stdout (docs/decisions/0012, its addendum).

The whole summary stays one flag away (``--json`` on stdout, ``--summary-json FILE``); the table shows the
figures a reader looks at first, in the plain aligned style of ``kiro demo``'s table (``-`` for a figure the
run has none of, e.g. no detection with the conventional controller).

The progress follows what ``kiro run``'s own node (launcher/observer.py) reads on /diagnostics: the nodes
joining, the plant's "stepping", the plant's 1 Hz timing status (its sim time, its valve watchdog's trips),
each node's input-event counts and every ERROR status. On a terminal it is one line rewritten in place
(carriage return); otherwise (a pipe, a log file) plain lines, at most one a second (:data:`EVERY_S`), so a
log stays readable. Events (the nodes are starting, they are up, the plant is done) are lines of their own.
"""

from __future__ import annotations

import math
import shutil
import sys
import time

from kiro_hydraulic import graph

PEERS = tuple(s.name for s in graph.GRAPH if s.name != "kiro_plant")
"""The graph nodes the plant waits for before it steps (nodes/join.py's PEERS)."""
EVERY_S = 1.0
"""[s] The least time between two progress lines when stderr is not a terminal."""
PREFIX = "kiro run: "


# --- the table --------------------------------------------------------------------------------------------------

def fmt(value, nd: int = 3) -> str:
    """``value`` with ``nd`` decimals; ``-`` for None; anything else that is not a finite number as it is."""
    if value is None:
        return "-"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if not math.isfinite(value):
        return str(value)
    return f"{value:.{nd}f}"


def _tracking(value) -> str:
    if isinstance(value, dict):
        return ", ".join(f"{axis} {fmt(v)}" for axis, v in value.items()) or "-"
    return fmt(value)


def _lost(summary: dict) -> str:
    lost = summary.get("lost_samples")
    per_topic = summary.get("recorded_samples")
    if lost is None:
        return "-"
    expected = sum(v.get("expected", 0) for v in per_topic.values() if isinstance(v, dict)) \
        if isinstance(per_topic, dict) else 0
    return f"{lost} of {expected} expected" if expected else str(lost)


def _bag(summary: dict) -> str:
    if "bag" not in summary:
        return "none"
    text = str(summary["bag"]) if summary["bag"] is not None else "none"
    if summary.get("complete") is False:
        text += f" (incomplete: {summary.get('incomplete_reason', 'no reason given')})"
    if summary.get("summary_error"):
        text += f" ({summary['summary_error']})"
    return text


def table_rows(summary: dict, command: str) -> list[tuple[str, str]]:
    """The (figure, value) rows of ``summary`` (kiro ``command``'s: "run" or "sim")."""
    s = summary
    lag = s.get("detection_lag_ms")
    detect = fmt(s.get("detection_time_s")) + (f"   (lag {fmt(lag, 1)} ms)" if lag is not None else "")
    window = s.get("force_window_s")
    rmse = fmt(s.get("force_rmse_contact_N"))
    if isinstance(window, (list, tuple)) and len(window) == 2:
        rmse += f"   (over {fmt(window[0], 2)}-{fmt(window[1], 2)} s)"
    rows = [("contact lost [s]", fmt(s.get("contact_loss_time_s"))),
            ("detection [s]", detect),
            ("re-contact [s]", fmt(s.get("recontact_time_s"))),
            ("shift after detection [mm]", fmt(s.get("max_shift_after_detection_mm"))),
            ("force RMSE in contact [N]", rmse),
            ("max force [N]", fmt(s.get("max_force_N"))),
            ("tracking RMSE [mm]", _tracking(s.get("tracking_rmse_mm")))]
    if command == "run":
        plant = (s.get("timing") or {}).get("kiro_plant") or {}
        rows += [("watchdog trips", fmt(plant.get("watchdog_trips"), 0)),
                 ("samples lost", _lost(s))]
    if s.get("injections"):
        rows.append(("injections", str(len(s["injections"]))))
    if "sensor_faults" in s:  # kiro sim --inject
        rows.append(("sensor faults", str(sum(1 for st in s["sensor_faults"] if st[1] == 2))))
    rtf = fmt(s.get("realtime_factor"), 2)
    if s.get("sim_time_s") is not None and s.get("wall_time_s") is not None:
        rtf += f"   ({fmt(s['sim_time_s'])} s sim in {fmt(s['wall_time_s'], 2)} s)"
    rows += [("real-time factor", rtf), ("bag", _bag(s))]
    return rows


def summary_table(summary: dict, command: str, scenario: str | None = None, controller: str | None = None) -> str:
    """The short table ``kiro run`` / ``kiro sim`` prints on stdout at the end (``--json``: the summary).
    ``scenario``, ``controller``: the heading's, when the summary has none (a run without a bag)."""
    given = {"scenario": scenario, "controller": controller}
    what = [str(v) for k in given if (v := summary.get(k, given[k])) is not None]
    head = f"kiro {command}: {' / '.join(what) or 'run'}"
    if summary.get("mode"):
        head += f", {summary['mode']}"
    if summary.get("layout") and command == "run":
        head += f", layout {summary['layout']}"
    rows = table_rows(summary, command)
    width = max(len(k) for k, _ in rows)
    body = [f"  {k:{width}s}  {v}" for k, v in rows]
    return "\n".join([head, *body, "(the whole summary: --json, or --summary-json FILE)"])


# --- kiro run's progress ------------------------------------------------------------------------------------------

def run_state(observer) -> dict:
    """What the progress line shows, from a :class:`~kiro_hydraulic.launcher.observer.GraphObserver` (or anything
    with its ``stepping_at``, ``statuses``, ``waiting`` and ``errors``)."""
    statuses = getattr(observer, "statuses", {}) or {}
    plant = (statuses.get("kiro_plant: timing") or ("", {}))[1]
    events = 0
    ready = []  # the PEERS whose newest graph status is not "waiting for ..." (ready, joined, ...)
    for name, (msg, values) in statuses.items():
        node, _, what = name.partition(": ")
        if what == "inputs":
            events += sum(_int(v) for k, v in values.items() if k != "dropped")
        if what == "graph" and node in PEERS and not msg.startswith("waiting for "):
            ready.append(node)
    waiting = {n: m for n, m in (getattr(observer, "waiting", {}) or {}).items() if n not in ready}
    return {"stepping": getattr(observer, "stepping_at", None) is not None,
            "ready": sorted(ready), "waiting": waiting,
            "sim_time_s": _float(plant.get("sim_time_s")),
            "watchdog_trips": _int(plant.get("watchdog_trips")),
            "input_events": events,
            "errors": int(getattr(observer, "errors", 0) or 0)}


def _int(text) -> int:
    try:
        return int(text)
    except (TypeError, ValueError):
        return 0


def _float(text) -> float | None:
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def running_text(state: dict, duration_s: float, rtf: float | None) -> str:
    """The progress while the plant steps: sim time, real-time factor (RTF, since the plant's first step), faults so
    far (the plant's valve watchdog trips, the nodes' input events, the ERROR statuses on /diagnostics)."""
    sim = state["sim_time_s"] or 0.0
    share = f" ({100 * sim / duration_s:.0f} %)" if duration_s > 0 else ""
    return (f"{PREFIX}sim {sim:.2f}/{duration_s:.2f} s{share}, RTF {fmt(rtf, 2)}; "
            f"watchdog trips {state['watchdog_trips']}, input events {state['input_events']}, "
            f"errors {state['errors']}")


def starting_text(state: dict, nodes: int, elapsed_s: float) -> str:
    """The progress while the nodes start: which of the ``nodes`` the plant waits for are ready, what the first
    that is not still waits for."""
    ready = ", ".join(n.removeprefix("kiro_") for n in state["ready"])
    text = (f"{PREFIX}starting the nodes ({elapsed_s:.0f} s): {len(state['ready'])} of {nodes} ready"
            f"{f' ({ready})' if ready else ''}, the plant steps when all are")
    if state["waiting"]:
        node, what = next(iter(state["waiting"].items()))
        text += f"; {node} {what}"
    return text


class RunProgress:
    """kiro run's progress on ``stream`` (stderr); call it with the observer on every pass of the run's loop.

    ``tty``: rewrite one line in place (default: whether ``stream`` is a terminal); else plain lines, at most one
    every ``every_s``. ``clock``: ``time.perf_counter`` (the clock of the observer's ``stepping_at``)."""

    def __init__(self, duration_s: float, nodes: int = len(PEERS), stream=None, tty: bool | None = None,
                 clock=time.perf_counter, every_s: float = EVERY_S):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.duration_s = float(duration_s)
        self.nodes = nodes
        self.clock = clock
        self.every_s = every_s
        self.t0 = clock()
        self.up_at: float | None = None
        self.finished = False
        self._last_line = -math.inf  # clock() of the last progress line (not a TTY)
        self._last_key = None
        self._shown = 0  # length of the line in place (TTY)
        self._shown_text = ""
        self._sim = (0.0, None)  # (sim time, clock() when it was first seen)

    # -- output
    def event(self, text: str) -> None:
        """A line of its own (the in-place line, if any, is ended first)."""
        self._end_line()
        print(text, file=self.stream, flush=True)

    def _update(self, text: str, now: float, key=None) -> None:
        """``text`` in place (TTY), or as a line if ``every_s`` has passed and ``key`` (default: the text) changed."""
        if self.tty:
            width = max(20, shutil.get_terminal_size((100, 24)).columns - 1)
            text = text[:width]
            if self._shown and text == self._shown_text:
                return
            self._shown_text = text
            pad = max(0, self._shown - len(text))
            self.stream.write("\r" + text + " " * pad)
            self.stream.flush()
            self._shown = len(text)
        elif now - self._last_line >= self.every_s and (text if key is None else key) != self._last_key:
            print(text, file=self.stream, flush=True)
            self._last_line = now
            self._last_key = text if key is None else key

    def _end_line(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = 0

    def close(self) -> None:
        """End the in-place line (before kiro run's last words on stderr)."""
        self._end_line()

    # -- the run
    def starting(self, processes: int) -> None:
        self.t0 = self.clock()
        self.event(f"{PREFIX}starting {processes} processes; the nodes join, then the plant steps")

    def __call__(self, observer, finished: bool = False) -> None:
        now = self.clock()
        state = run_state(observer)
        if state["stepping"] and self.up_at is None:
            self.up_at = getattr(observer, "stepping_at", None) or now
            self.event(f"{PREFIX}nodes up after {self.up_at - self.t0:.1f} s: the plant steps "
                       f"{self.duration_s:.3f} s of sim time")
        if finished:
            if not self.finished:
                self.finished = True
                self.event(f"{PREFIX}the plant is done after {now - self.t0:.1f} s; stopping the nodes")
            return
        if self.up_at is None:
            self._update(starting_text(state, self.nodes, now - self.t0), now,
                         key=(tuple(state["ready"]), tuple(state["waiting"].items())))
        else:
            self._update(self._running(state, now), now)

    def _running(self, state: dict, now: float) -> str:
        sim = state["sim_time_s"]
        if sim is not None and sim != self._sim[0]:
            self._sim = (sim, now)
        rtf = None
        seen_sim, seen_at = self._sim
        if seen_at is not None and self.up_at is not None and seen_at > self.up_at:
            rtf = seen_sim / (seen_at - self.up_at)
        return running_text(state, self.duration_s, rtf)


class SimProgress:
    """``kiro sim``'s progress (the engine calls it with periods done and periods in all): the share done, in place
    on a terminal, else a plain line at most every ``every_s``."""

    def __init__(self, label: str, stream=None, tty: bool | None = None, clock=time.monotonic,
                 every_s: float = EVERY_S):
        self.line = RunProgress(0.0, 0, stream=stream, tty=tty, clock=clock, every_s=every_s)
        self.label = label

    def __call__(self, k: int, n: int) -> None:
        self.line._update(f"  {self.label}: {100 * k / max(n, 1):5.1f} %", self.line.clock())

    def close(self) -> None:
        self.line.close()
