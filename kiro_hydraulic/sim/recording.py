"""Write an engine run as a rosbag2-layout MCAP file, and read the signals back from any bag.

Topics, types and frames are those of :mod:`kiro_hydraulic.topics`, so a ``kiro sim`` bag and a
``kiro run`` bag hold the same channels. Each message's log time is its sim time (as rosbag2
records with ``--use-sim-time``); stamped messages carry the same time in their header. The
run's scenario, variant and effective configuration are in a ``kiro_run`` Metadata record.
"""

from __future__ import annotations

import json
import multiprocessing as mp
from pathlib import Path

import numpy as np

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import BagWriter, qos_yaml_from_text, read_metadata, read_raw
from kiro_hydraulic.bag.wire import Malformed

METADATA_NAME = T.RUN_METADATA
END_NAME = T.RUN_END_METADATA
run_metadata = T.run_metadata
end_record = T.end_record


class BagSink:
    """Streams every engine period to an MCAP bag (``record`` is called once per period).

    Each topic's bytes come from its encoder in the topic table (``topics.ENCODE``), called with the values
    the publishing node sends, in the order the nodes publish them."""

    def __init__(self, path: str | Path, metadata: dict[str, str], window: tuple[float, float] | None = None):
        """``window`` = (t0, t1) [s]: record only periods with t0 <= t <= t1 (golden bags); None = all."""
        self.window = window
        self.writer = BagWriter(path)
        self.writer.add_metadata(METADATA_NAME, metadata)
        self.ch = {t.name: self.writer.add_topic(t.name, t.schema, qos_yaml_from_text(t.qos)) for t in T.TOPICS}
        self.contact_loss = T.Cadence(int(round(float(metadata["dt_s"]) * 1e9)))

    def record(self, k: int, tr) -> None:
        if self.window is not None and not (self.window[0] - 1e-9 <= tr.t[k] <= self.window[1] + 1e-9):
            return
        ns = int(round(tr.t[k] * 1e9))
        ch, enc = self.ch, T.ENCODE

        def w(topic, *values):
            self.writer.write(ch[topic], ns, enc[topic](ns, *values))

        w(T.CLOCK)
        if self.contact_loss.last is None:  # the first period recorded: the engine has no valve watchdog
            w(T.VALVES_ENABLED, True)
        w(T.JOINT_STATES, tr.q[k], tr.actuator_force[k])
        w(T.CHAMBER_PRESSURES, tr.p1[k], tr.p2[k])
        w(T.WRENCH, tr.wrench[k])
        w(T.EE_POSE, tr.x[k], tr.quat[k])
        w(T.WALL_POSITION, tr.wall_x[k])
        w(T.ESTIMATED, tr.q_est[k], tr.qd_est[k], tr.qdd_est[k])
        w(T.VALVE_COMMAND, tr.valve[k])
        w(T.JOINT_REFERENCE, tr.q_ref[k], tr.qd_ref[k], tr.qdd_ref[k])
        w(T.EE_POSE_DESIRED, tr.x_desired[k], tr.held_quat[k])
        w(T.EE_POSE_COMMANDED, tr.x_ref[k], tr.held_quat[k])
        w(T.TANK_STATE, tr.tank_energy[k], *tr.switches[k], *tr.tank_flags[k])
        diag = (int(tr.tank_flags[k, 0]), int(tr.tank_flags[k, 1]))
        if self.contact_loss.due(diag, ns):
            w(T.DIAGNOSTICS, [T.contact_loss_status(*diag)])

    def close(self, end: dict[str, str] | None = None) -> None:
        """Close the bag; ``end``: the :data:`END_NAME` record to write first (None: none, a crashed run)."""
        try:
            if end is not None:
                self.writer.add_metadata(END_NAME, end)
        finally:
            self.writer.close()


class BackgroundBagSink:
    """Same bag as :class:`BagSink`, encoded and written by a separate process.

    On a 2-core machine the MCAP writer (pure Python, ~5 µs per message, 12 messages per period)
    would cost the engine about a third of its time; here the engine only hands slices of its
    trace to a pipe every ``batch`` periods and the writer process does the rest on the other
    core. If the engine dies, the writer sees the pipe close and still finishes the bag.
    """

    def __init__(self, path: str | Path, metadata: dict[str, str], batch: int = 250,
                 window: tuple[float, float] | None = None):
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_writer_process, args=(child, str(path), metadata, window), daemon=True)
        self._proc.start()
        child.close()
        self.batch = batch
        self._k0 = 0

    def record(self, k: int, tr) -> None:
        if k + 1 - self._k0 >= self.batch:
            self._send(tr, k + 1)

    def close(self, tr=None, n: int | None = None, end: dict[str, str] | None = None) -> None:
        """Send the rest of ``tr`` (rows up to ``n``), then wait for the writer to finish the bag.

        ``end``: the :data:`END_NAME` record the writer adds before closing (None: the run did not finish)."""
        if tr is not None and n is not None and n > self._k0:
            self._send(tr, n)
        if end is not None:
            self._conn.send({"end": end})
        self._conn.send(None)
        self._conn.close()
        self._proc.join(timeout=60)

    def _send(self, tr, k1: int) -> None:
        # every per-period array of the trace (engine.Trace: one row per period), rows k0..k1-1
        self._conn.send({name: a[self._k0:k1] for name, a in vars(tr).items() if isinstance(a, np.ndarray)})
        self._k0 = k1


class _Rows:
    def __init__(self, fields: dict):
        self.__dict__.update(fields)


def _writer_process(conn, path: str, metadata: dict[str, str], window=None) -> None:
    sink = BagSink(path, metadata, window)
    end = None  # the engine died (pipe closed without the end record): the bag says so by lacking it
    try:
        while True:
            try:
                batch = conn.recv()
            except EOFError:
                break
            if batch is None:
                break
            if "end" in batch:
                end = batch["end"]
                continue
            rows = _Rows(batch)
            for k in range(len(rows.t)):
                sink.record(k, rows)
    finally:
        sink.close(end)



# --- reading ------------------------------------------------------------------------------------
SIGNAL_TOPICS = (T.WRENCH, T.EE_POSE, T.EE_POSE_DESIRED, T.EE_POSE_COMMANDED, T.TANK_STATE, T.WALL_POSITION)
"""The topics the summary and the reports read; a kiro bag has at least one message on each."""


def load_signals(path: str | Path, verify: bool = True) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Arrays needed by the summary and the reports, from any kiro bag (sim or node graph).

    Returns ``(signals, metadata)``; signals: t_* time vectors [s] and values per topic. The bag is
    first verified (:func:`kiro_hydraulic.bag.verify.verify`: chunk CRCs, counts against the
    statistics) unless ``verify`` is False; then the ``kiro_run`` record and every signal topic
    are checked (present, of its type, each message decoded by its decoder in the topic table:
    ``topics.Topic.decode``, the nodes' too, non-finite values let through).

    Raises:
        ValueError: one line naming what is wrong (damaged chunk, missing key or topic, short array).
    """
    from kiro_hydraulic.bag.check import BagError

    if verify:
        from kiro_hydraulic.bag.verify import verify as verify_bag

        try:
            verify_bag(path)
        except BagError as err:
            raise ValueError(str(err)) from None
    meta = read_metadata(path, METADATA_NAME)
    if meta is None:
        raise ValueError(f"{path}: no '{METADATA_NAME}' metadata record; not a kiro run bag")
    check_run_metadata(meta, path)
    wanted = set(SIGNAL_TOPICS)
    rows: dict[str, list] = {name: [] for name in wanted}
    times: dict[str, list] = {name: [] for name in wanted}
    # a kiro_recorder bag names topics fully qualified ("/wrench", as rosbag2 does), a kiro sim bag relative
    for topic, schema, log_ns, data in read_raw(path, topics=sorted(wanted | {"/" + n for n in wanted})):
        topic = topic.lstrip("/")
        row = T.BY_NAME[topic]
        if schema != row.schema:
            raise ValueError(f"{path}: topic '{topic}' has type {schema or 'none'}, expected {row.schema}")
        try:
            ns, *values = row.decode(data, finite=False)  # NaN is the summary's to report, not a damaged bag
        except Malformed as err:
            if err.reason == "wrong length":
                labels = f" ({', '.join(T.TANK_STATE_LABELS)})" if topic == T.TANK_STATE else ""
                raise ValueError(f"{path}: {topic} message {len(rows[topic])} {err.detail}{labels}") from None
            raise ValueError(f"{path}: a {topic} message does not decode ({err.reason}); not a readable kiro bag") \
                from None
        if ns is None:
            times[topic].append(log_ns * 1e-9)
        else:
            sec, nanosec = divmod(ns, 1_000_000_000)
            times[topic].append(sec + nanosec * 1e-9)
        rows[topic].append(values if topic == T.TANK_STATE else values[0])  # poses: the position
    sig = {}
    for name in SIGNAL_TOPICS:
        if not rows[name]:
            raise ValueError(f"{path}: no messages on topic '{name}'; the summary needs {', '.join(SIGNAL_TOPICS)}")
        sig["t_" + name] = np.asarray(times[name], dtype=float)
        sig[name] = np.asarray(rows[name], dtype=float)
    return sig, meta


def check_run_metadata(meta: dict[str, str], path="bag") -> None:
    """The ``kiro_run`` keys the summary reads are present and parse; ValueError naming the key."""
    for key in ("scenario", "controller", "contact_loss_time_s", "force_desired_n"):
        if key not in meta:
            raise ValueError(f"{path}: '{METADATA_NAME}' metadata has no key '{key}'")
    try:
        t_loss = float(meta["contact_loss_time_s"])
    except ValueError:
        t_loss = float("nan")
    if not np.isfinite(t_loss):
        raise ValueError(f"{path}: '{METADATA_NAME}' metadata 'contact_loss_time_s' = "
                         f"{meta['contact_loss_time_s'][:40]!r} is not a finite number")
    try:
        force = json.loads(meta["force_desired_n"])
        ok = isinstance(force, list) and force and all(isinstance(v, int | float) and np.isfinite(v) for v in force)
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(f"{path}: '{METADATA_NAME}' metadata 'force_desired_n' = {meta['force_desired_n'][:40]!r} "
                         "is not a JSON list of finite numbers")
