"""Kill/restart robustness of the graph's DDS transports (``launcher.domain.TRANSPORTS``): does a SIGKILLed
node's replacement receive, and do the live nodes beside it keep receiving?

    python bench/bench_restart_transport.py [--transports shm,udp] [--cycles 40] [--stables 2] [--busy 2]
                                            [--stop {none,stable0,pub,alt}] [--rate 500] [--budget 240] [--keep DIR]

Why: on Fast DDS shared memory a SIGKILLed node's replacement can leave a live node deaf. A replacement
that opens a live node's port while that node is too starved to pass the 1 s health check removes the
port and creates it anew; the live node keeps listening on the old segment, which nobody writes to any
more (docs/decisions/0017). The ``udp`` transport exists for deployments that restart crashed nodes;
this measures whether it (and, after a Fast DDS fix, ``shm``) carries restarts.

Per transport (an arm; the arms run one after the other, each on a ROS domain of its own): a publisher
(``--rate`` Hz on a RELIABLE and a BEST_EFFORT topic, depth 10), ``--stables`` subscribers that are never
restarted on purpose, ``--busy`` busy loops at normal priority, and a victim: a subscriber of both topics
that also publishes to the publisher at 100 Hz. Each cycle starts a victim, waits until it receives
and is received, lets it run 0.5-1 s and SIGKILLs it; ``--cycles`` times or until ``--budget`` s are
spent. ``--stop`` SIGSTOPs a live process from each victim's spawn until 0.2-1.5 s after its node is
up (mostly longer than the 1 s health check: a CPU-starved listener): ``stable0``, ``pub``, ``alt`` (the two
in turn; the default, the variation that reproduces the deafness), or ``none``.

Counted per arm:

* failures (a): a victim that 10 s after its node is up has not received on both topics, or whose
  messages the publisher has not received;
* permanent stalls (b): a stable subscriber that receives nothing on a topic for 12 s while it and the
  publisher run (SIGSTOP windows do not count, nor time in which either does not spin); that stable
  is then restarted (a stall still open at the end counts too);
* temporary stalls: such a silence longer than 3 s that ended by itself;
* first-message latency [s]: from a victim's node up to its first message on both topics (a SIGSTOPped
  publisher delays it); median, max;
* stable-subscriber latency [ms]: publish to callback, both topics, every stable; p50, p99, max (the
  messages queued during a SIGSTOP are in the tail).

It takes up to about 2 x ``--budget`` s with the default two arms (plus some 20 s of start-up and
shutdown per arm; fewer if the cycles finish first). The figures depend on the load (2 cores shared
with other jobs): compare the arms of one run. Processes' logs, status files and events: ``--keep DIR``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from array import array
from functools import partial
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kiro_hydraulic.launcher.domain import TRANSPORTS, claim_domain, fastdds_shm_files, transport_env  # noqa: E402

TOPICS = {
    "rel": QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      durability=DurabilityPolicy.VOLATILE),
    "be": QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST),
}
"""The publisher's topics (bench_restart_<key>) and their QoS."""
VICTIM_TOPIC = "bench_restart_victim"
VICTIM_HZ = 100.0
REPORT_S = 0.2
"""How often a node writes its status file [s]."""

RUN_S = (0.5, 1.0)
"""A victim's life after it receives and is received [s], uniform."""
STOP_AFTER_UP_S = (0.2, 1.5)
"""A SIGSTOP lasts until the victim's node is up plus this [s], uniform."""
STOP_MAX_S = 8.0
"""... and at most this long after the victim's spawn [s]."""
FAIL_A_S = 10.0
"""Failure (a): the victim not yet receiving / received this long after its node is up [s]."""
GIVE_UP_S = 30.0
"""How long a cycle waits for the victim after its node is up [s] (40 s after spawn if it never is)."""
STALL_S = 3.0
"""A stable subscriber's silence while it and the publisher run, beyond which it is a stall [s]."""
PERMANENT_S = 12.0
"""... beyond which it is permanent and the stable is restarted [s]."""
FRESH_S = 1.0
"""A status file older than this [s] (or a publisher sequence unchanged this long): that process does not spin."""
BASELINE_S = 40.0
"""How long the graph may take to connect before the first cycle [s]."""
POLL_S = 0.05
"""The monitor's period [s]."""
MAX_TICK_S = 1.0
"""The most silence one monitor tick adds [s] (the driver itself may be starved)."""
GRACE_S = 10.0
"""How long a SIGINTed node may take to exit before SIGKILL [s]."""


# ---------------------------------------------------------------------------------------------- the child roles

def write_status(path: str, **fields) -> None:
    """``fields`` as JSON in ``path``, atomically (the driver reads it at any time)."""
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(fields, f)
    os.replace(tmp, path)


class Publisher(Node):
    """Both TOPICS at ``rate_hz`` ("seq send-time [s]"); notes the first message of each victim pid.
    Status: t [s], t_up [s], seq, victim_pid, victim_first [s, 0: none yet]."""

    def __init__(self, status: str, rate_hz: float):
        super().__init__("bench_restart_pub")
        self.status, self.t_up = status, time.time()
        self.pubs = [self.create_publisher(String, f"bench_restart_{k}", q) for k, q in TOPICS.items()]
        self.create_subscription(String, VICTIM_TOPIC, self.on_victim, TOPICS["rel"])
        self.seq, self.victim_pid, self.victim_first = 0, 0, 0.0
        self.msg = String()
        self.create_timer(1.0 / rate_hz, self.tick)
        self.create_timer(REPORT_S, self.report)

    def tick(self) -> None:
        self.seq += 1
        self.msg.data = f"{self.seq} {time.time()!r}"
        for p in self.pubs:
            p.publish(self.msg)

    def on_victim(self, msg: String) -> None:
        pid = int(msg.data)
        if pid != self.victim_pid:
            self.victim_pid, self.victim_first = pid, time.time()

    def report(self) -> None:
        write_status(self.status, t=time.time(), t_up=self.t_up, seq=self.seq, victim_pid=self.victim_pid,
                     victim_first=self.victim_first)

    def save(self) -> None:
        pass


class Subscriber(Node):
    """A stable subscriber, or with ``victim`` the victim (which also publishes its pid at VICTIM_HZ).
    Status: t [s], t_up [s, node created], count and first [s, 0: none yet] per topic. At a clean exit
    the latencies [s] go to <status>.lat (float64)."""

    def __init__(self, status: str, victim: bool):
        super().__init__(f"bench_restart_{'victim' if victim else 'stable'}_{os.getpid()}")
        self.status, self.t_up = status, time.time()
        self.count = dict.fromkeys(TOPICS, 0)
        self.first = dict.fromkeys(TOPICS, 0.0)
        self.latency = array("d")
        for k, qos in TOPICS.items():
            self.create_subscription(String, f"bench_restart_{k}", partial(self.on_msg, k), qos)
        if victim:
            self.out = self.create_publisher(String, VICTIM_TOPIC, TOPICS["rel"])
            self.create_timer(1.0 / VICTIM_HZ, self.tick)
        self.create_timer(REPORT_S, self.report)
        self.report()

    def tick(self) -> None:
        self.out.publish(String(data=str(os.getpid())))

    def on_msg(self, topic: str, msg: String) -> None:
        now = time.time()
        self.count[topic] += 1
        self.latency.append(now - float(msg.data.split()[1]))
        if self.count[topic] == 1:
            self.first[topic] = now
            self.report()

    def report(self) -> None:
        write_status(self.status, t=time.time(), t_up=self.t_up, count=self.count, first=self.first)

    def save(self) -> None:
        with open(self.status + ".lat", "wb") as f:
            self.latency.tofile(f)


def exit_if_orphaned(parent: int) -> None:
    """Exit at once if the driver (pid ``parent``) is gone."""
    if os.getppid() != parent:
        raise SystemExit(1)  # out of rclpy.spin: run_node saves and exits


def run_node(role: str, status: str, args: list[str]) -> None:
    """Spin the ``role`` node until SIGINT (or until the driver is gone), save, exit."""
    parent = os.getppid()
    rclpy.init()
    node = Publisher(status, float(args[0])) if role == "pub" else Subscriber(status, role == "victim")
    node.create_timer(1.0, partial(exit_if_orphaned, parent))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.save()


def run_busy() -> None:
    """Burn a core until the driver is gone (or the process is killed)."""
    parent = os.getppid()
    while os.getppid() == parent:
        for _ in range(100_000):
            pass


# --------------------------------------------------------------------------------------------------- the driver

def read_status(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def quantile(xs: list[float], q: float) -> float:
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


class Arm:
    """One transport's run: its processes, what the monitor saw, the verdicts. Times are wall clock [s]."""

    def __init__(self, transport: str, a: argparse.Namespace, env: dict[str, str], domain: int, out: Path):
        self.transport, self.a, self.env, self.domain, self.out = transport, a, env, domain, out
        for sub in ("logs", "st"):
            (out / sub).mkdir(parents=True, exist_ok=True)
        self.events = open(out / "events.log", "w")  # noqa: SIM115 - closed at the end of run()
        self.stables = [f"stable{i}" for i in range(a.stables)]
        self.procs: dict[str, subprocess.Popen] = {}
        self.status: dict[str, Path] = {}
        self.logs: dict[str, Path] = {}
        self.instances: dict[str, int] = {}
        self.rx: dict[tuple[str, str], list] = {}  # (stable, topic) -> [count, silence while both run [s]]
        self.open_stalls: dict[str, dict] = {}
        self.stalls: list[dict] = []
        self.failures: list[dict] = []
        self.first_latency: list[float] = []
        self.stopped: str | None = None
        self.stop_t = 0.0
        self.pub_seq, self.pub_seq_t = -1, 0.0
        self.cycle = 0
        self.t0 = self.last_tick = time.time()

    # -- processes

    def event(self, text: str, echo: bool = True) -> None:
        line = f"{self.transport} {time.time() - self.t0:7.1f} s  {text}"
        self.events.write(line + "\n")
        self.events.flush()
        if echo:
            print(line, flush=True)

    def spawn(self, name: str, role: str, *args: str) -> subprocess.Popen:
        """Start this script as ``role`` in a process group of its own; its status and log are per instance."""
        k = self.instances[name] = self.instances.get(name, 0) + 1
        self.status[name] = self.out / "st" / f"{name}-{k}.json"
        self.logs[name] = self.out / "logs" / f"{name}-{k}.log"
        with open(self.logs[name], "w") as log:
            p = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--role", role,
                                  str(self.status[name]), *args], env=self.env, cwd=self.out, stdout=log,
                                 stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, process_group=0)
        self.procs[name] = p
        return p

    def send(self, name: str, sig: int) -> None:
        """``sig`` to ``name``'s process group, if its leader is not yet reaped (so the id is still its own)."""
        if self.procs[name].poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.procs[name].pid, sig)

    def terminate(self, names: list[str]) -> None:
        """SIGINT ``names`` (they save their latencies), SIGKILL what is left after GRACE_S; reap."""
        for n in names:
            self.send(n, signal.SIGINT)
        deadline = time.time() + GRACE_S
        for n in names:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.procs[n].wait(timeout=max(0.0, deadline - time.time()))
            self.kill(n)

    def kill(self, name: str) -> None:
        """SIGKILL ``name``'s process group, reap it, forget it."""
        self.send(name, signal.SIGKILL)
        self.procs.pop(name).wait()

    def kill_all(self) -> None:
        for name in list(self.procs):
            self.kill(name)

    def pause(self, name: str) -> None:
        self.send(name, signal.SIGSTOP)
        self.stopped = name
        self.stop_t = time.time()

    def resume(self) -> None:
        self.send(self.stopped, signal.SIGCONT)
        self.event(f"cycle {self.cycle}: {self.stopped} stopped {time.time() - self.stop_t:.2f} s", echo=False)
        self.stopped = None

    # -- the monitor

    def monitor(self) -> None:
        """One tick: the publisher's progress, every stable's silence; raises if the publisher or a stable died."""
        now = time.time()
        dt, self.last_tick = min(now - self.last_tick, MAX_TICK_S), now
        for name in ["pub", *self.stables]:
            if self.procs[name].poll() is not None:
                raise RuntimeError(f"{name} exited ({self.procs[name].returncode}): see {self.logs[name]}")
        pub = read_status(self.status["pub"])
        if pub and pub["seq"] != self.pub_seq:
            self.pub_seq, self.pub_seq_t = pub["seq"], now
        pub_runs = now - self.pub_seq_t < FRESH_S and self.stopped != "pub"
        for name in self.stables:
            runs = pub_runs and self.stopped != name
            self.check_stable(name, now, dt if runs else 0.0)

    def check_stable(self, name: str, now: float, dt: float) -> None:
        """Add ``dt`` [s] of silence to each topic of ``name`` that has received before but not since the
        last tick (none if its status is stale: it does not spin); open, end or escalate its stall."""
        st = read_status(self.status[name])
        if st is None:
            return
        if now - st["t"] > FRESH_S:
            dt = 0.0
        for topic, n in st["count"].items():
            rx = self.rx.get((name, topic))
            if rx is None or rx[0] != n:
                self.rx[(name, topic)] = [n, 0.0]
            elif n > 0:
                rx[1] += dt
        silent = {t: self.rx[(name, t)][1] for t in TOPICS}
        worst = max(silent.values())
        stall = self.open_stalls.get(name)
        if stall is None and worst > STALL_S:
            self.open_stall(name, silent)
        elif stall is not None and worst <= STALL_S:
            self.end_stall(name)
        elif stall is not None:
            stall["silent_s"] = max(stall["silent_s"], worst)
            stall["topics"] = sorted(set(stall["topics"]) | {t for t, s in silent.items() if s > STALL_S})
            if worst > PERMANENT_S:
                self.restart_stable(name)

    def open_stall(self, name: str, silent: dict[str, float]) -> None:
        stall = dict(stable=name, cycle=self.cycle, topics=[t for t, s in silent.items() if s > STALL_S],
                     silent_s=max(silent.values()), permanent=False)
        self.open_stalls[name] = stall
        self.stalls.append(stall)
        self.event(f"cycle {self.cycle}: STALL {name} {'+'.join(stall['topics'])} silent > {STALL_S:g} s")

    def end_stall(self, name: str) -> None:
        stall = self.open_stalls.pop(name)
        self.event(f"cycle {self.cycle}: stall of {name} ended after {stall['silent_s']:.1f} s")

    def restart_stable(self, name: str) -> None:
        """The stall of ``name`` is permanent: note it, start the stable anew."""
        stall = self.open_stalls.pop(name)
        stall["permanent"] = True
        self.event(f"cycle {self.cycle}: PERMANENT stall of {name} ({'+'.join(stall['topics'])} silent "
                   f"{stall['silent_s']:.1f} s): restarting it")
        self.terminate([name])
        for t in TOPICS:
            self.rx.pop((name, t), None)
        self.spawn(name, "stable")

    def observe(self, seconds: float) -> None:
        """Run the monitor for ``seconds`` [s]."""
        end = time.time() + seconds
        while time.time() < end:
            self.monitor()
            time.sleep(POLL_S)

    # -- the run

    def start(self) -> None:
        """Busy loops, publisher, stables; wait until every stable receives both topics."""
        for i in range(self.a.busy):
            self.spawn(f"busy{i}", "busy")
        self.spawn("pub", "pub", str(self.a.rate))
        for name in self.stables:
            self.spawn(name, "stable")
        t = time.time()
        while not all(self.rx.get((n, k), [0])[0] > 0 for n in self.stables for k in TOPICS):
            if time.time() - t > BASELINE_S:
                raise RuntimeError(f"the stables did not receive within {BASELINE_S:g} s: see {self.out}/logs")
            self.observe(0.1)
        self.event(f"domain {self.domain}: graph connected after {time.time() - t:.1f} s; the publisher maps "
                   f"{len(fastdds_shm_files(self.procs['pub'].pid))} Fast DDS shared-memory files")

    def stop_target(self) -> str | None:
        if self.a.stop == "alt":
            return "stable0" if self.cycle % 2 else "pub"
        return None if self.a.stop == "none" else self.a.stop

    def run_cycle(self) -> None:
        """Spawn a victim (SIGSTOPping the --stop target meanwhile), judge it, let it run, SIGKILL it."""
        self.cycle += 1
        target = self.stop_target()
        if target:
            self.pause(target)
        try:
            victim = self.spawn("victim", "victim")
            up, first, pub_first = self.wait_for_victim(victim)
        finally:
            if self.stopped:
                self.resume()
        self.judge(up, first, pub_first)
        self.observe(random.uniform(*RUN_S))
        self.kill("victim")

    def wait_for_victim(self, victim: subprocess.Popen) -> tuple[float | None, dict, float]:
        """Until the victim has received both topics and the publisher has heard it (or GIVE_UP_S): its
        node-up time, its first message per topic and the publisher's first of it [s; 0: none]. Ends the
        SIGSTOP STOP_AFTER_UP_S after node-up."""
        spawned, up, resume_at = time.time(), None, None
        first, pub_first = dict.fromkeys(TOPICS, 0.0), 0.0
        while True:
            self.monitor()
            now = time.time()
            st = read_status(self.status["victim"])
            if st and up is None:
                up = st["t_up"]
                resume_at = up + random.uniform(*STOP_AFTER_UP_S)
            if self.stopped and ((resume_at and now >= resume_at) or now - spawned > STOP_MAX_S):
                self.resume()
            if st:
                first = st["first"]
            pub = read_status(self.status["pub"])
            if pub and pub["victim_pid"] == victim.pid:
                pub_first = pub["victim_first"]
            if up is not None and all(first.values()) and pub_first:
                return up, first, pub_first
            if victim.poll() is not None:
                self.event(f"cycle {self.cycle}: the victim exited ({victim.returncode})")
                return up, first, pub_first
            if (up is not None and now - up > GIVE_UP_S) or (up is None and now - spawned > BASELINE_S):
                return up, first, pub_first
            time.sleep(POLL_S)

    def judge(self, up: float | None, first: dict, pub_first: float) -> None:
        """Failure (a) or not; the first-message latency."""
        if up is None:
            self.failures.append(dict(cycle=self.cycle, kind="node never up"))
            self.event(f"cycle {self.cycle}: FAIL (a) the victim's node never came up")
            return
        delays = {t: (f - up if f else None) for t, f in first.items()}
        pub_delay = pub_first - up if pub_first else None
        deaf = any(d is None or d > FAIL_A_S for d in delays.values())
        unheard = pub_delay is None or pub_delay > FAIL_A_S
        if all(d is not None for d in delays.values()):
            self.first_latency.append(max(delays.values()))
        text = ", ".join(f"{t} {'never' if d is None else f'{d:.2f} s'}" for t, d in delays.items())
        text += f", pub heard it {'never' if pub_delay is None else f'{pub_delay:.2f} s'}"
        if deaf or unheard:
            kind = "+".join(k for k, bad in (("victim deaf", deaf), ("pub deaf", unheard)) if bad)
            self.failures.append(dict(cycle=self.cycle, kind=kind, delays=delays, pub_delay=pub_delay))
            self.event(f"cycle {self.cycle}: FAIL (a) {kind}: first messages after node up: {text}")
        else:
            self.event(f"cycle {self.cycle}: first messages after node up: {text}",
                       echo=self.cycle % 10 == 0 or self.cycle == self.a.cycles)

    def settle(self) -> None:
        """After the last cycle: observe until every stall has ended or turned permanent (one still open
        after PERMANENT_S more seconds counts as permanent)."""
        self.observe(4.0)
        end = time.time() + PERMANENT_S + 2.0
        while self.open_stalls and time.time() < end:
            self.observe(0.5)
        for name, stall in self.open_stalls.items():
            stall["permanent"] = True
            self.event(f"PERMANENT stall of {name}: still silent at the end ({stall['silent_s']:.1f} s)")
        self.open_stalls.clear()

    def run(self) -> dict:
        """The whole arm; its summary."""
        try:
            self.start()
            t = time.time()
            while self.cycle < self.a.cycles and time.time() - t < self.a.budget:
                self.run_cycle()
            self.settle()
            elapsed, pub_rate = time.time() - t, self.pub_rate()
            self.terminate([n for n in self.procs if not n.startswith("busy")])
        finally:
            self.kill_all()
            self.events.close()
        return self.summary(elapsed, pub_rate)

    # -- results

    def pub_rate(self) -> float:
        """The publisher's achieved rate [Hz]."""
        st = read_status(self.status["pub"])
        return st["seq"] / max(1e-9, st["t"] - st["t_up"]) if st else float("nan")

    def stable_latency(self) -> list[float]:
        """Every stable instance's latencies [ms], sorted."""
        xs = array("d")
        for f in (self.out / "st").glob("stable*.lat"):
            xs.frombytes(f.read_bytes())
        return sorted(x * 1e3 for x in xs)

    def summary(self, elapsed: float, pub_rate: float) -> dict:
        lat, first = self.stable_latency(), self.first_latency
        s = dict(transport=self.transport, domain=self.domain, cycles=self.cycle, elapsed_s=round(elapsed, 1),
                 stop=self.a.stop, stables=self.a.stables, busy=self.a.busy, rate_hz=self.a.rate,
                 pub_rate_hz=round(pub_rate, 1), fail_a=len(self.failures),
                 fail_a_victim_deaf=sum("victim deaf" in f["kind"] for f in self.failures),
                 fail_a_pub_deaf=sum("pub deaf" in f["kind"] for f in self.failures),
                 fail_a_never_up=sum(f["kind"] == "node never up" for f in self.failures),
                 permanent_b=sum(x["permanent"] for x in self.stalls),
                 temporary=sum(not x["permanent"] for x in self.stalls),
                 first_s=dict(n=len(first), median=statistics.median(first) if first else float("nan"),
                              max=max(first, default=float("nan"))),
                 stable_latency_ms=dict(n=len(lat), p50=quantile(lat, 0.5), p99=quantile(lat, 0.99),
                                        max=lat[-1] if lat else float("nan")),
                 stalls=self.stalls, failures=self.failures)
        (self.out / "result.json").write_text(json.dumps(s, indent=1))
        return s


def summary_line(s: dict) -> str:
    never_up = s["fail_a_never_up"]
    first, lat = s["first_s"], s["stable_latency_ms"]
    return (f"{s['transport']}: {s['cycles']} cycles in {s['elapsed_s']:.0f} s (stop {s['stop']}, stables "
            f"{s['stables']}, busy {s['busy']}, pub {s['pub_rate_hz']:.0f} of {s['rate_hz']:g} Hz): failures (a) "
            f"{s['fail_a']} (victim deaf {s['fail_a_victim_deaf']}, pub deaf to it {s['fail_a_pub_deaf']}"
            f"{f', never up {never_up}' if never_up > 0 else ''}), permanent stalls (b) {s['permanent_b']}, "
            f"temporary stalls {s['temporary']}; first message median {first['median']:.2f} s, max "
            f"{first['max']:.2f} s; stable latency p50 {lat['p50']:.2f} ms, p99 {lat['p99']:.2f} ms, max "
            f"{lat['max']:.0f} ms ({lat['n']} messages)")


def comparison_line(results: list[dict]) -> str:
    arms = " | ".join(f"{s['transport']} (a) {s['fail_a']}/{s['cycles']}, (b) {s['permanent_b']}, temporary "
                      f"{s['temporary']}, p99 {s['stable_latency_ms']['p99']:.1f} ms" for s in results)
    return f"comparison (stop {results[0]['stop']}, stables {results[0]['stables']}): {arms}"


def arm_env(transport: str, domain: int) -> dict[str, str]:
    """The children's environment for ``transport`` on ``domain``; raises ConfigError if it cannot take effect."""
    env = dict(os.environ)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    env.pop("ROS_LOCALHOST_ONLY", None)  # it would override ROS_AUTOMATIC_DISCOVERY_RANGE
    env.update(ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1",
               **transport_env(transport, env))
    return env


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--transports", default=",".join(TRANSPORTS), help="arms, one after the other, of "
                    + ", ".join(TRANSPORTS))
    ap.add_argument("--cycles", type=int, default=40, help="kill/restart cycles per arm")
    ap.add_argument("--stables", type=int, default=2, help="subscribers that are never restarted on purpose")
    ap.add_argument("--busy", type=int, default=2, help="busy-loop processes at normal priority (0: none)")
    ap.add_argument("--stop", choices=["none", "stable0", "pub", "alt"], default="alt",
                    help="SIGSTOP this process while each victim joins (alt: stable0 and pub in turn)")
    ap.add_argument("--rate", type=float, default=500.0, help="the publisher's rate [Hz]")
    ap.add_argument("--budget", type=float, default=240.0, help="the most time for one arm's cycles [s]")
    ap.add_argument("--keep", type=Path, help="write logs, status files and events here (default: a temporary "
                    "directory, removed)")
    a = ap.parse_args()
    a.transports = [t for t in a.transports.split(",") if t]
    for t in a.transports:
        if t not in TRANSPORTS:
            ap.error(f"transport '{t}': allowed {', '.join(TRANSPORTS)}")
    if a.stables < 1:
        ap.error("--stables must be at least 1")
    if a.keep and any((a.keep / t).exists() for t in a.transports):
        ap.error(f"--keep {a.keep}: it already has a run's {'/'.join(a.transports)} directory: choose another")
    return a


def main() -> int:
    a = parse_args()
    for t in a.transports:
        arm_env(t, 0)  # a transport that cannot take effect fails now, not after the first arm
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # so that the finally clauses kill the children
    print(f"load average at start: {os.getloadavg()}", flush=True)
    results = []
    with tempfile.TemporaryDirectory(prefix="bench_restart_") as tmp:
        out = a.keep or Path(tmp)
        for t in a.transports:
            with claim_domain() as domain:
                results.append(Arm(t, a, arm_env(t, domain), domain, out / t).run())
            print(summary_line(results[-1]), flush=True)
    print(comparison_line(results))
    print(f"load average at end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["--role"]:  # a child: --role {pub,stable,victim,busy} STATUS [RATE_HZ]
        if sys.argv[2] == "busy":
            run_busy()
        else:
            run_node(sys.argv[2], sys.argv[3], sys.argv[4:])
        sys.exit(0)
    sys.exit(main())
