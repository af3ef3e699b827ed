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
3. realtime again in the first layout with --busy busy-loop processes at normal priority beside it.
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
          extra: dict | None = None, transport: str = "shm") -> dict:
    """One run as `kiro run` does it (recording on); adds the CPU of all its processes [core-s per sim s]."""
    recorder = recorder_available()
    overrides = graph_overrides({"scenario.duration_s": duration}, "tank", mode, recorder)
    overrides["rt.enabled"] = rt_enabled and mode == "realtime"
    overrides.update(extra or {})
    cfg = load_config("step_wall", overrides=overrides)
    bag = tmp / f"{tag}.mcap"
    logs = tmp / tag
    logs.mkdir()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    res = run_graph(cfg, str(bag) if recorder else None, logs, layout=layout, transport=transport)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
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


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--layouts", default=",".join(LAYOUTS), help="comma-separated, of " + ", ".join(LAYOUTS))
    ap.add_argument("--modes", default="lockstep,realtime", help="of startup, lockstep, realtime")
    ap.add_argument("--busy", type=int, default=2, help="busy-loop processes beside the last realtime runs (0: none)")
    ap.add_argument("--no-rt", action="store_true", help="also run realtime without the real-time settings")
    ap.add_argument("--clock-readers", action="store_true", help="also run realtime with a /clock reader per node")
    ap.add_argument("--skip-ring", action="store_true")
    ap.add_argument("--transport", choices=TRANSPORTS, default="shm", help="the graph's DDS transport (kiro run "
                    "--transport); A/B: alternate invocations")
    a = ap.parse_args()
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
