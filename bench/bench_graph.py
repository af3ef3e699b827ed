"""Node-graph benchmarks (real processes, as `kiro run` starts them).

    python bench/bench_graph.py [--duration 12] [--runs 3] [--layouts per-node,split,single] [--busy 2] [--skip-ring]
                                [--transport shm|udp]

1. executor choice: a 4-process ring passing one Float64MultiArray around (trivial work), cycles/s with
   rclpy's SingleThreadedExecutor vs the nodes' WaitLoop (hand-rolled wait-set/take loop);
2. per process layout (kiro run --layout), case 1, recording on, medians of --runs: lockstep real-time
   factor and CPU of all the graph's processes (getrusage of the children, start-up included) per
   simulated second; realtime (with the rt.* settings kiro run --mode realtime applies): controller
   rate, p99 period, commands older than 2 ms at the plant, watchdog trips, recorder losses, case-1
   acceptance;
3. realtime again in the first layout with --busy busy-loop processes at normal priority beside it;
4. ``--disturb join,sub1k,param,busy2,none``: the headroom table, one realtime run per disturbance in the first
   layout, the disturbance started 2 s of wall time after the plant began stepping: ``join`` a node joins the
   domain (rclpy, no subscription) for 3 s, as ``ros2 node list`` does; ``sub1k`` a Python tool on rclpy's default
   executor subscribes to joint_states and wrench for 4 s (as ``ros2 topic hz``); ``param`` five
   ``ros2 param set`` calls on /kiro_impedance (the value it has); ``busy2`` two busy loops at normal priority;
   ``none`` nothing. Each row: the plant's real-time factor, controller cycles per second of the plant's wall
   time, the largest period of any node, valve watchdog trips, commands older than 2 ms, samples lost, demoted
   processes, detection lag; then the engine's RTF (case 1 with its bag) measured in the same run;
5. ``--modes steady``: the steady CPU of the realtime graph and of the engine (kiro sim, case 1 with its bag), each
   the slope of its processes' CPU (kiro run's own included) between a 3 s and a 13 s run, in alternating pairs,
   and their ratio; with ``--unrecorded`` each pair also runs the graph without the recorder (what recording costs);
6. ``--slowdown F`` (with any of the above): every node's loop thread spends F times its own CPU again after each
   pass (``KIRO_BENCH_SLOWDOWN``, nodes/waitloop.py): F = 1 emulates a slow hour of this machine (half the speed)
   when none comes.
Figures are printed with the load average (other jobs share the 2 cores): compare within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kiro_hydraulic.config import load_config  # noqa: E402
from kiro_hydraulic.launcher.domain import TRANSPORTS, claim_domain, graph_env  # noqa: E402
from kiro_hydraulic.launcher.processes import LAYOUTS, recorder_available  # noqa: E402
from kiro_hydraulic.launcher.run import graph_overrides, run_graph  # noqa: E402
from kiro_hydraulic.sim.bag_summary import summary_from_bag  # noqa: E402

RING_CHILD = r'''
import sys, time, rclpy
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from kiro_hydraulic.nodes.qos import RELIABLE
from kiro_hydraulic.nodes.waitloop import WaitLoop
from kiro_hydraulic.bag import cdr
i, n, kind, cycles = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
rclpy.init()
node = Node(f"ring{i}")
pub = node.create_publisher(Float64MultiArray, f"ring{(i + 1) % n}", RELIABLE)
count = [0]
payload = cdr.encode_float64_multi_array([0.0] * 12)
def on(_m, _info=None):
    count[0] += 1
    pub.publish(payload)
if kind == "executor":
    node.create_subscription(Float64MultiArray, f"ring{i}", lambda m: on(m), RELIABLE, raw=True)
else:
    loop = WaitLoop(node); loop.subscribe(f"ring{i}", "std_msgs/msg/Float64MultiArray", on)
while pub.get_subscription_count() < 1 or node.count_publishers(f"ring{i}") < 1:
    time.sleep(0.05)
time.sleep(1.0)
t0 = time.perf_counter()
if i == 0:
    pub.publish(payload)
while count[0] < cycles and time.perf_counter() - t0 < 60:
    if kind == "executor":
        rclpy.spin_once(node, timeout_sec=0.1)
    else:
        loop.spin_once(0.1)
if i == 0:
    print(f"{cycles / (time.perf_counter() - t0):.0f}")
'''


def ring(kind: str, n: int = 4, cycles: int = 3000) -> float:
    with claim_domain() as domain:
        env = graph_env(domain)
        procs = [subprocess.Popen([sys.executable, "-c", RING_CHILD, str(i), str(n), kind, str(cycles)], env=env,
                                  stdout=subprocess.PIPE, text=True) for i in range(n)]
        out = procs[0].communicate(timeout=120)[0]
        for p in procs[1:]:
            p.kill()
            p.wait()
    return float(out.strip().splitlines()[-1])


def graph(mode: str, duration: float, tmp: Path, tag: str, layout: str, rt_enabled: bool = True,
          extra: dict | None = None, transport: str = "shm", record: bool = True) -> dict:
    """One run as `kiro run` does it (recording on unless ``record`` is false); adds the CPU of all its processes
    [core-s per sim s]."""
    recorder = record and recorder_available()
    overrides = graph_overrides({"scenario.duration_s": duration}, "tank", mode, recorder)
    overrides["rt.enabled"] = rt_enabled and mode == "realtime"
    overrides.update(extra or {})
    cfg = load_config("step_wall", overrides=overrides)
    bag = tmp / f"{tag}.mcap"
    logs = tmp / tag
    logs.mkdir()
    before = cpu_s()
    res = run_graph(cfg, str(bag) if recorder else None, logs, layout=layout, transport=transport)
    cpu = cpu_s() - before
    res["cpu_per_sim_s"] = cpu / duration
    res["summary"] = summary_from_bag(bag, cfg) if recorder and bag.is_file() else {}
    # samples sent but not recorded: the publishers' sequence gaps the recorder saw per 1 kHz topic (in realtime a
    # period a node skipped is no loss of the recorder's)
    res["lost"] = sum(v["publisher_gaps"] for v in res["summary"].get("recorded_samples", {}).values())
    return res


def case1(summary: dict) -> tuple[bool, str]:
    """Case-1 acceptance: detection within 40 ms after the loss (not before: a false one), shift <= 15 mm, force
    RMS <= 5 N."""
    det, loss = summary.get("detection_time_s"), summary.get("contact_loss_time_s")
    shift, rms = summary.get("max_shift_after_detection_mm"), summary.get("force_rmse_contact_N")
    ok = det is not None and loss is not None and 0 <= det - loss <= 0.04 and shift is not None and shift <= 15 \
        and rms is not None and rms <= 5
    delay = f"{(det - loss) * 1e3:.0f} ms" if det is not None and loss is not None else "none"
    return ok, f"detection +{delay}, shift {shift} mm, F RMS {rms} N"


def busy_loops(n: int) -> list[subprocess.Popen]:
    """``n`` CPU hogs at normal priority (a compile, another job)."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def med(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else float("nan")


def cpu_s() -> float:
    """[core-s] CPU used so far by this process (kiro run's orchestration runs in it) and its waited-for children
    (the graph's processes)."""
    return sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))


def engine_cpu(tmp: Path, duration: float) -> tuple[float, float]:
    """(CPU [core-s], real-time factor) of ``kiro sim`` on case 1 with its bag, start-up included."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run([sys.executable, "-m", "kiro_hydraulic.cli.main", "sim", "--json", "--duration", str(duration),
                        "--quiet", "--out", str(tmp / "engine.mcap")], cwd=ROOT, check=True, capture_output=True,
                       text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, float(json.loads(p.stdout)["realtime_factor"])


def steady(a, tmp: Path, layout: str) -> None:
    """Steady CPU [core-s per simulated second] of the realtime graph and of the engine on case 1, recording on:
    the slope of all their processes' CPU between a short and a long run, so that start-up and shutdown cancel.
    Graph and engine alternate in pairs; the ratio is taken pair by pair."""
    short, long_ = STEADY_S
    graph_slope, engine_slope, ratios, rtfs, hz, bare_slope = [], [], [], [], [], []

    def slope(runs: dict) -> float:
        return (runs[long_]["cpu_per_sim_s"] * long_ - runs[short]["cpu_per_sim_s"] * short) / (long_ - short)

    for i in range(a.runs):
        g = {d: graph("realtime", d, tmp, f"steady_{layout}_{i}_{d:g}", layout, transport=a.transport)
             for d in (short, long_)}
        if a.unrecorded:  # the same graph without the recorder, in the same pair
            bare = {d: graph("realtime", d, tmp, f"steady_bare_{layout}_{i}_{d:g}", layout, transport=a.transport,
                             record=False) for d in (short, long_)}
            bare_slope.append(slope(bare))
            print(f"  steady {layout} pair {i}: graph without recording {bare_slope[-1]:.3f} core-s/sim-s", flush=True)
        e = {d: engine_cpu(tmp, d) for d in (short, long_)}
        gs = slope(g)
        es = (e[long_][0] - e[short][0]) / (long_ - short)
        c = g[long_]["timing"]["kiro_controller"]
        graph_slope.append(gs)
        engine_slope.append(es)
        ratios.append(gs / es)
        rtfs.append(e[long_][1])
        hz.append(c["cycles"] / long_)
        print(f"  steady {layout} pair {i}: graph {gs:.3f}, engine {es:.3f} core-s/sim-s, ratio {gs / es:.2f}; "
              f"engine RTF {e[long_][1]:.2f}; controller {hz[-1]:.0f} Hz in the {long_:g} s run; "
              f"load {os.getloadavg()[0]:.2f}", flush=True)
    print(f"steady CPU {layout} (realtime, recording on, slope {short:g} -> {long_:g} s): graph median "
          f"{med(graph_slope):.3f}, engine median {med(engine_slope):.3f} core-s per sim s, ratio median "
          f"{med(ratios):.2f} (pairs: {', '.join(f'{r:.2f}' for r in ratios)}); engine RTF median {med(rtfs):.2f}; "
          f"controller median {med(hz):.0f} Hz", flush=True)
    if bare_slope:
        print(f"steady CPU {layout} without recording: median {med(bare_slope):.3f} core-s per sim s (pairs: "
              f"{', '.join(f'{b:.3f}' for b in bare_slope)}); recording costs {med(graph_slope) - med(bare_slope):.3f}",
              flush=True)


STEADY_S = (3.0, 13.0)
"""[s] The short and the long run of :func:`steady`."""


def startup(a, tmp: Path, layout: str) -> float:
    """CPU [core-s] of a run of one period: start-up and shutdown of every process (imports, model
    compilation, discovery, the handshake), to take out of the per-simulated-second figures."""
    cpu = []
    for i in range(a.runs):
        r = graph("lockstep", 0.001, tmp, f"startup_{layout}_{i}", layout, transport=a.transport)
        cpu.append(r["cpu_per_sim_s"] * 0.001)
    print(f"start-up + shutdown {layout}: CPU median {med(cpu):.2f} core-s ({', '.join(f'{c:.2f}' for c in cpu)}), "
          f"load {os.getloadavg()[0]:.2f}", flush=True)
    return med(cpu)


def lockstep(a, tmp: Path, layout: str) -> None:
    rtf, cpu, lost = [], [], []
    for i in range(a.runs):
        r = graph("lockstep", a.duration, tmp, f"lockstep_{layout}_{i}", layout, transport=a.transport)
        p = r["timing"]["kiro_plant"]
        rtf.append(p["realtime_factor"])
        cpu.append(r["cpu_per_sim_s"])
        lost.append(r["lost"])
        print(f"  lockstep {layout} run {i}: RTF {p['realtime_factor']:.3f} (period p50 {p['period_p50_ms']:.3f} ms), "
              f"CPU {r['cpu_per_sim_s']:.2f} core-s/sim-s, recorder lost {r['lost']}, load {os.getloadavg()[0]:.2f}",
              flush=True)
    print(f"lockstep {layout}: RTF median {med(rtf):.3f}, CPU median {med(cpu):.2f} core-s per sim s, lost "
          f"{max(lost)} max, over {a.runs} runs of {a.duration:g} s (recording on)", flush=True)


def realtime(a, tmp: Path, layout: str, tag: str, rt_enabled: bool = True, extra: dict | None = None) -> None:
    hz, p99, old, trips, cpu, lost, ok = [], [], [], [], [], [], []
    for i in range(a.runs):
        r = graph("realtime", a.duration, tmp, f"realtime_{tag}_{i}", layout, rt_enabled, extra, a.transport)
        c, p = r["timing"]["kiro_controller"], r["timing"]["kiro_plant"]
        hz.append(c["cycles"] / a.duration)
        p99.append(c["period_p99_ms"])
        old.append(100 * p.get("cmd_older_than_2ms_fraction", float("nan")))
        trips.append(p.get("watchdog_trips"))
        cpu.append(r["cpu_per_sim_s"])
        lost.append(r["lost"])
        good, text = case1(r["summary"])
        ok.append(good)
        print(f"  realtime {tag} run {i}: controller {hz[-1]:.0f} Hz, p99 {p99[-1]:.3f} ms, max "
              f"{c['period_max_ms']:.2f} ms, commands > 2 ms {old[-1]:.2f} %, watchdog trips {trips[-1]}, CPU "
              f"{cpu[-1]:.2f} core-s/sim-s, recorder lost {lost[-1]}, case 1 {'met' if good else 'FAILED'} ({text}), "
              f"rt {json.dumps(p.get('rt'))}, load {os.getloadavg()[0]:.2f}", flush=True)
    print(f"realtime {tag}: controller median {med(hz):.0f} Hz, p99 median {med(p99):.3f} ms, commands > 2 ms median "
          f"{med(old):.2f} %, watchdog trips median {med(trips):.0f}, CPU median {med(cpu):.2f} core-s/sim-s, lost "
          f"{max(lost)} max, case 1 met in {sum(ok)}/{len(ok)}", flush=True)


DISTURBANCES = {
    "join": "import time, rclpy; rclpy.init(); n = rclpy.create_node('bench_join'); time.sleep(3.0)",
    "sub1k": ("import time, rclpy\n"
              "from sensor_msgs.msg import JointState\nfrom geometry_msgs.msg import WrenchStamped\n"
              "rclpy.init(); n = rclpy.create_node('bench_hz'); got = [0]\n"
              "n.create_subscription(JointState, 'joint_states', lambda m: got.__setitem__(0, got[0] + 1), 10)\n"
              "n.create_subscription(WrenchStamped, 'wrench', lambda m: got.__setitem__(0, got[0] + 1), 10)\n"
              "ex = rclpy.executors.SingleThreadedExecutor(); ex.add_node(n); t0 = time.monotonic()\n"
              "while time.monotonic() - t0 < 4.0: ex.spin_once(timeout_sec=0.1)\n"
              "print('bench_hz', got[0] / 4.0, 'msgs/s', flush=True)"),
    "param": ("import time, rclpy\nfrom rcl_interfaces.srv import SetParameters, GetParameters\n"
              "rclpy.init(); n = rclpy.create_node('bench_param')\n"
              "get = n.create_client(GetParameters, '/kiro_impedance/get_parameters')\n"
              "put = n.create_client(SetParameters, '/kiro_impedance/set_parameters')\n"
              "get.wait_for_service(10.0); put.wait_for_service(10.0)\n"
              "f = get.call_async(GetParameters.Request(names=['impedance.K_pf']))\n"
              "rclpy.spin_until_future_complete(n, f, timeout_sec=10.0)\n"
              "from rcl_interfaces.msg import Parameter\n"
              "for _ in range(5):\n"
              "    v = f.result().values[0]\n"
              "    r = SetParameters.Request(parameters=[Parameter(name='impedance.K_pf', value=v)])\n"
              "    g = put.call_async(r); rclpy.spin_until_future_complete(n, g, timeout_sec=10.0); time.sleep(0.2)"),
}
"""The disturbances of the headroom table (python -c programs on the graph's domain); busyN: N busy loops."""


def _after_stepping(logs: Path, delay_s: float, start) -> None:
    """Run ``start()`` ``delay_s`` after the plant's log says it began stepping (polled: start-up times vary)."""
    import threading

    def wait():
        deadline = time.monotonic() + 120
        log = logs / "kiro_plant.log"
        while time.monotonic() < deadline:
            if log.is_file() and "graph ready" in log.read_text(errors="replace"):
                time.sleep(delay_s)
                start()
                return
            time.sleep(0.05)

    threading.Thread(target=wait, daemon=True).start()


def engine_rtf(tmp: Path, duration: float) -> float:
    """The engine's real-time factor on case 1 with its bag (kiro sim's ``realtime_factor``: its loop, start-up
    apart), the machine's speed in the same run."""
    return engine_cpu(tmp, duration)[1]


def disturbed(a, tmp: Path, layout: str, kind: str, variant: dict | None = None) -> dict:
    """One realtime run of case 1 with the disturbance ``kind`` (module docstring, 4.) and the parameters
    ``variant``."""
    recorder = recorder_available()
    overrides = graph_overrides({"scenario.duration_s": a.duration, **(variant or {})}, "tank", "realtime", recorder)
    cfg = load_config("step_wall", overrides=overrides)
    tag = f"disturb_{kind}_{int(time.time() * 1e3)}"
    bag, logs = tmp / f"{tag}.mcap", tmp / tag
    logs.mkdir()
    procs: list[subprocess.Popen] = []
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with claim_domain() as domain:
        env = graph_env(domain)
        if kind.startswith("busy"):
            _after_stepping(logs, 2.0, lambda: procs.extend(busy_loops(int(kind[4:] or 2))))
        elif kind in DISTURBANCES:
            _after_stepping(logs, 2.0, lambda: procs.append(subprocess.Popen([sys.executable, "-c", DISTURBANCES[kind]],
                                                                             env=env, stdout=subprocess.DEVNULL)))
        try:
            res = run_graph(cfg, str(bag) if recorder else None, logs, domain=domain, layout=layout,
                            transport=a.transport)
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                p.wait()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    summary = summary_from_bag(bag, cfg) if recorder and bag.is_file() else {}
    t = res["timing"]
    p, c = t["kiro_plant"], t["kiro_controller"]
    demoted = sorted(n for n, v in t.items() if (v.get("rt") or {}).get("demoted"))
    row = {"disturbance": kind, "variant": ",".join(f"{k}={v}" for k, v in (variant or {}).items()),
           "plant_rtf": p.get("realtime_factor"),
           "controller_hz": round(c["cycles"] / p["wall_time_s"], 1) if p.get("wall_time_s") else None,
           "period_max_ms": max(v.get("period_max_ms", 0.0) for v in t.values()),
           "controller_p99_ms": c.get("period_p99_ms"), "watchdog_trips": p.get("watchdog_trips"),
           "skipped_periods": p.get("skipped_periods"),
           "cmd_older_than_2ms_pct": round(100 * (p.get("cmd_older_than_2ms_fraction") or 0.0), 3),
           "lost_samples": summary.get("lost_samples"),  # expected periods not in the bag (skipped ones too)
           "recorder_gaps": sum(v["publisher_gaps"] for v in (summary.get("recorded_samples") or {}).values())
           if summary.get("recorded_samples") else None,  # published but not recorded
           "demoted": demoted,
           "detection_lag_ms": summary.get("detection_lag_ms"),
           "cpu_core_s_per_sim_s": round(((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime))
                                         / a.duration, 3)}
    print("  " + json.dumps(row), f"load {os.getloadavg()[0]:.2f}", flush=True)
    return row


def headroom(a, tmp: Path, layout: str) -> None:
    """The headroom table: a realtime run per disturbance, the engine's RTF in the same run (module docstring)."""
    print(f"headroom ({layout}, {a.duration:g} s, slowdown {a.slowdown:g}); uptime load {os.getloadavg()}", flush=True)
    rows = []
    import yaml

    variants = [{k: yaml.safe_load(x) for k, x in (kv.split("=", 1) for kv in v.split(",") if kv)}
                for v in a.variants.split(";")]
    for _rep in range(a.runs):
        for kind in [k for k in a.disturb.split(",") if k]:
            for variant in variants:  # A/B pairs alternate inside the run
                rows.append(disturbed(a, tmp, layout, kind, variant))
        print(f"  engine RTF (case 1 with its bag): {engine_rtf(tmp, a.duration):.2f}, load {os.getloadavg()[0]:.2f}",
              flush=True)
    print("| disturbance | variant | plant RTF | controller Hz | period max ms | p99 ms | trips | > 2 ms % "
          "| not in bag | published, not recorded | demoted | detection lag ms | CPU core-s/sim-s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for kind, var in dict.fromkeys((r["disturbance"], r["variant"]) for r in rows):
        rs = [r for r in rows if (r["disturbance"], r["variant"]) == (kind, var)]
        print(f"| {kind} | {var or 'default'} | {med([r['plant_rtf'] for r in rs]):.4f} | "
              f"{med([r['controller_hz'] for r in rs]):.0f} | "
              f"{med([r['period_max_ms'] for r in rs]):.1f} | {med([r['controller_p99_ms'] for r in rs]):.2f} | "
              f"{med([r['watchdog_trips'] for r in rs]):.0f} | {med([r['cmd_older_than_2ms_pct'] for r in rs]):.2f} | "
              f"{med([r['lost_samples'] for r in rs]):.0f} | {med([r['recorder_gaps'] for r in rs]):.0f} | "
              f"{sum(bool(r['demoted']) for r in rs)}/{len(rs)} | "
              f"{med([r['detection_lag_ms'] for r in rs]):.0f} | {med([r['cpu_core_s_per_sim_s'] for r in rs]):.2f} |",
              flush=True)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--layouts", default=",".join(LAYOUTS), help="comma-separated, of " + ", ".join(LAYOUTS))
    ap.add_argument("--modes", default="lockstep,realtime", help="of startup, steady, lockstep, realtime")
    ap.add_argument("--busy", type=int, default=2, help="busy-loop processes beside the last realtime runs (0: none)")
    ap.add_argument("--no-rt", action="store_true", help="also run realtime without the real-time settings")
    ap.add_argument("--clock-readers", action="store_true", help="also run realtime with a /clock reader per node")
    ap.add_argument("--skip-ring", action="store_true")
    ap.add_argument("--transport", choices=TRANSPORTS, default="shm", help="the graph's DDS transport (kiro run "
                    "--transport); A/B: alternate invocations")
    ap.add_argument("--disturb", default="", help="the headroom table instead: comma-separated of join, sub1k, "
                    "param, busyN, none (module docstring)")
    ap.add_argument("--variants", default="", help="headroom A/B: ';'-separated sets of NAME=VALUE[,NAME=VALUE] "
                    "schema overrides, alternated run by run (e.g. 'rt.threads=all;rt.threads=data')")
    ap.add_argument("--unrecorded", action="store_true", help="steady: each pair also runs the graph without "
                    "the recorder (what recording costs the graph)")
    ap.add_argument("--slowdown", type=float, default=0.0, help="every node's loop spends F x its CPU again (an "
                    "emulated slow hour: 1)")
    a = ap.parse_args()
    if a.slowdown:
        os.environ["KIRO_BENCH_SLOWDOWN"] = repr(a.slowdown)
    if a.disturb:
        with tempfile.TemporaryDirectory() as t:
            headroom(a, Path(t), [x for x in a.layouts.split(",") if x][0])
        return 0
    layouts = [x for x in a.layouts.split(",") if x]
    modes = a.modes.split(",")
    print(f"load average at start: {os.getloadavg()}  (2 cores shared with other jobs); transport {a.transport}",
          flush=True)
    if not a.skip_ring:
        for kind in ("executor", "waitloop"):
            print(f"4-process ring, {kind:9s}: {ring(kind):6.0f} cycles/s")
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        for layout in layouts:
            if "startup" in modes:
                startup(a, tmp, layout)
            if "steady" in modes:
                steady(a, tmp, layout)
            if "lockstep" in modes:
                lockstep(a, tmp, layout)
            if "realtime" in modes:
                realtime(a, tmp, layout, layout)
                if a.no_rt:
                    realtime(a, tmp, layout, f"{layout}-no-rt", rt_enabled=False)
                if a.clock_readers:
                    realtime(a, tmp, layout, f"{layout}-clock-readers", extra={"graph.realtime_clock_readers": True})
        if a.busy and "realtime" in modes:
            hogs = busy_loops(a.busy)
            try:
                realtime(a, tmp, layouts[0], f"{layouts[0]}+{a.busy}-busy")
            finally:
                for h in hogs:
                    h.kill()
                    h.wait()
    print(f"load average at end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
