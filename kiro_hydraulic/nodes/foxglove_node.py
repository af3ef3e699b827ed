"""kiro_foxglove: the graph's topics, live, over the Foxglove WebSocket protocol (``foxglove-sdk``).

    kiro run --foxglove [PORT]                                  # starts it with the graph (default 8765)
    ros2 run kiro_hydraulic kiro_foxglove --ros-args -p port:=8765 -p rate_hz:=50.0

Open Foxglove, "Open connection" → ``ws://localhost:8765``, and import the layout
``share/kiro_hydraulic/config/foxglove/kiro_layout.json`` (x/y/z vs desired and wall, F_x vs F_d,
tank energy with β and φ, the URDF driven by joint_states, /diagnostics).

Raw CDR passthrough: every topic is forwarded as the bytes the graph sent (message encoding ``cdr``,
schema ``ros2msg`` = the same complete definition the recorder writes into a bag), so nothing is
deserialised here; Foxglove decodes it. Log time = sim time (the header stamp, else the newest
/clock); the server's time follows /clock (Capability.Time).

Cost on the 1 kHz graph (bench/bench_foxglove.py): the data topics are read best effort with a
history of 1 and swept ``rate_hz`` times a second, so the Python work scales with ``rate_hz``, not with
the graph's rate, and a slow bridge never holds back a writer (no acknowledgements, no repairs).
Low-rate topics (/diagnostics, /parameter_events, robot_description, valves_enabled) are read
reliably and forwarded in full; a client subscribing to a latched one (robot_description,
valves_enabled) gets its newest message again. ``kiro run --foxglove`` counts the bridge as one of
``graph.extra_subscribers``, so the run starts only once it has matched (it sees period 0).

Reports on /diagnostics: once a second ``kiro_foxglove: bridge`` with the message ``serving ws://HOST:PORT``
and the key-values ``host``, ``port`` (the port taken, also with ``port`` 0), ``rate_hz``, ``sweeps``; when
it stops, ``kiro_foxglove: timing`` with the message ``topics.TIMING_FINAL`` and its figures (sweeps,
busy and CPU seconds, messages forwarded per topic) as JSON under ``summary``, what ``kiro run``
reports as ``timing.kiro_foxglove``. The log has the same, for a reader.

Parameters: ``port`` (int, 8765; 0 = any free port, printed and in the status), ``host`` ("127.0.0.1"), ``rate_hz``
(double, 50.0: sweeps per second, ≤ 1000), ``topics`` (string array; empty = every documented topic).
It serves no ROS parameter services (parameters come from the command line).
"""

from __future__ import annotations

import json
import signal
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import msgdefs
from kiro_hydraulic.nodes.qos import LATCHED, LATCHED_TOPICS, publisher_qos

NAME = "kiro_foxglove"
DEFAULT_PORT = 8765
NEWEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
"""Data topics: only the newest sample is kept between two sweeps; the rest is dropped by DDS, not by Python."""
EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
LOW_RATE = (T.DIAGNOSTICS, T.PARAMETER_EVENTS)
STAMPED = (msgdefs.JOINT_STATE, msgdefs.WRENCH_STAMPED, msgdefs.POSE_STAMPED, msgdefs.DIAGNOSTIC_ARRAY,
           msgdefs.CLOCK)
READY_LINE = "kiro_foxglove: serving ws://"
BRIDGE_STATUS = f"{NAME}: bridge"
"""The bridge's 1 Hz status; its key ``port`` is the port the server took."""
REPORT_PERIOD_S = 1.0
FINAL_ACK_S = 2.0
"""[s] The longest the bridge waits at exit for its readers to acknowledge its final status."""


def _stamp_ns(buf: bytes) -> int:
    sec, nsec = int.from_bytes(buf[4:8], "little", signed=True), int.from_bytes(buf[8:12], "little")
    return sec * 1_000_000_000 + nsec


class FoxgloveBridge:
    """Raw subscriptions to the graph's topics and one Foxglove WebSocket server (see the module docstring)."""

    def __init__(self, args: list[str] | None = None):
        import foxglove
        from foxglove.websocket import Capability

        self.node = Node(NAME, cli_args=args, start_parameter_services=False)
        port = self.node.declare_parameter("port", DEFAULT_PORT).value
        host = self.node.declare_parameter("host", "127.0.0.1").value
        rate = float(self.node.declare_parameter("rate_hz", 50.0).value)
        wanted = list(self.node.declare_parameter("topics", [""]).value or [])
        if not 0 < rate <= 1000:
            raise ValueError(f"parameter 'rate_hz' = {rate:g} is out of range: allowed (0, 1000]")
        if not 0 <= int(port) <= 65535:
            raise ValueError(f"parameter 'port' = {port} is out of range: allowed [0, 65535]")
        schemas = T.topic_schemas()
        wanted = [t for t in wanted if t] or list(schemas)
        unknown = [t for t in wanted if t not in schemas]
        if unknown:
            raise ValueError(f"parameter 'topics': unknown topic '{unknown[0]}': allowed {', '.join(schemas)}")
        self.period = 1.0 / rate
        self.latest: dict[str, tuple[bytes, int]] = {}  # latched topics: the newest message and its log time
        self.resend: set[str] = set()  # latched topics a client subscribed to since the last sweep
        self.server = foxglove.start_server(name="kiro_hydraulic", host=host, port=int(port),
                                            capabilities=[Capability.Time], supported_encodings=["cdr"],
                                            server_listener=self)
        self.host, self.port = host, self.server.port
        self.subs = []
        for topic in wanted:
            schema = schemas[topic]
            qos = LATCHED if topic in LATCHED_TOPICS else EVENTS if topic in LOW_RATE else NEWEST
            sub = self.node.create_subscription(msgdefs.message_class(schema), topic, lambda _m: None, qos, raw=True)
            channel = foxglove.Channel(sub.topic_name, message_encoding="cdr", schema=foxglove.Schema(
                name=schema, encoding="ros2msg", data=msgdefs.definition(schema).encode()))
            self.subs.append((sub, channel, schema in STAMPED, topic == T.CLOCK, topic in LATCHED_TOPICS))
        self.forwarded = dict.fromkeys((s.topic_name for s, *_ in self.subs), 0)
        self.diag_pub = self.node.create_publisher(msgdefs.message_class(msgdefs.DIAGNOSTIC_ARRAY), T.DIAGNOSTICS,
                                                   publisher_qos(T.DIAGNOSTICS))
        self.sim_ns = 0
        self.sweeps = 0
        self.busy_s = 0.0
        self.t0 = time.monotonic()
        self.running = True

    def sweep(self) -> None:
        """Forward what arrived since the last sweep (the newest sample of each data topic)."""
        resend, self.resend = self.resend, set()
        for sub, channel, stamped, is_clock, latched in self.subs:
            take = sub.handle.take_message
            if latched and sub.topic_name in resend and sub.topic_name in self.latest:
                buf, ns = self.latest[sub.topic_name]
                channel.log(buf, log_time=ns)
            while (got := take(sub.msg_type, True)) is not None:
                buf = got[0]
                ns = _stamp_ns(buf) if stamped else self.sim_ns
                if is_clock:
                    self.sim_ns = max(self.sim_ns, ns)
                elif latched:
                    self.latest[sub.topic_name] = (buf, ns)
                channel.log(buf, log_time=ns)
                self.forwarded[sub.topic_name] += 1
        self.server.broadcast_time(self.sim_ns)

    def on_subscribe(self, _client, channel) -> None:
        """A client subscribed (a server thread): latched topics are sent again at the next sweep, as
        a transient-local reader would get them (the URDF is published once, at start-up)."""
        self.resend.add(channel.topic)

    def publish_diag(self, status) -> None:
        self.diag_pub.publish(T.ENCODE[T.DIAGNOSTICS](self.sim_ns, [status]))

    def bridge_status(self):
        """The 1 Hz ``kiro_foxglove: bridge`` status: where it serves, and how many sweeps so far."""
        values = [("host", self.host), ("port", str(self.port)), ("rate_hz", f"{1 / self.period:g}"),
                  ("sweeps", str(self.sweeps))]
        return (0, BRIDGE_STATUS, f"serving ws://{self.host}:{self.port}", "kiro", values)

    def spin(self) -> int:
        print(f"{READY_LINE}{self.host}:{self.port} ({1 / self.period:g} sweeps/s)", flush=True)
        next_t = next_report = time.monotonic()
        while self.running:
            now = time.monotonic()
            if now >= next_report:
                next_report = now + REPORT_PERIOD_S
                self.publish_diag(self.bridge_status())
            if now < next_t:
                time.sleep(min(next_t - now, 0.1))
                continue
            next_t = max(next_t + self.period, now)  # a late sweep is not caught up
            t0 = time.perf_counter()
            self.sweep()
            self.busy_s += time.perf_counter() - t0
            self.sweeps += 1
        return 0

    def finish(self) -> None:
        """The final figures on /diagnostics (what ``kiro run`` collects) and in the log; stop the server."""
        wall = time.monotonic() - self.t0
        summary = {"node": NAME, "host": self.host, "port": self.port, "sweeps": self.sweeps,
                   "busy_s": round(self.busy_s, 3), "wall_s": round(wall, 3),
                   "cpu_s": round(time.process_time(), 3),  # every thread of the process: DDS, the server, the sweeps
                   "forwarded": self.forwarded}
        print("KIRO_FOXGLOVE " + json.dumps(summary), flush=True)
        self.server.stop()
        try:
            self.publish_diag((0, f"{NAME}: timing", T.TIMING_FINAL, "kiro", [("summary", json.dumps(summary))]))
            self.diag_pub.wait_for_all_acked(Duration(seconds=FINAL_ACK_S))
        except Exception:  # noqa: BLE001 - the context may already be gone
            pass


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    if any(a in ("-h", "--help") for a in rclpy.utilities.remove_ros_args(argv)[1:]):
        print(f"usage: {NAME} [--ros-args -p port:=8765 -p rate_hz:=50.0 -p host:=127.0.0.1 -p topics:=[...]]\n\n"
              f"{__doc__}")
        return 0
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    holder: dict = {}

    def stop(_signum, _frame):
        if "bridge" in holder:
            holder["bridge"].running = False
        else:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    try:
        try:
            bridge = holder["bridge"] = FoxgloveBridge(None)
        except (ValueError, RuntimeError, OSError) as err:  # a bad parameter, the port taken
            print(f"{NAME}: {str(err).splitlines()[0]}", file=sys.stderr, flush=True)
            return 2
        try:
            return bridge.spin()
        finally:
            bridge.finish()
    except KeyboardInterrupt:
        return 0
    finally:
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
