"""A second writer forging the wrench at about 6 kHz in realtime: what it costs the graph's safety.

    python bench/bench_forged_writer.py [--pairs 3] [--duration 6.5] [--forge-at 5.0] [--forge-s 1.0]

Each pair runs case 1 in realtime (the default layout, recording on) twice, alternating: once beside a second
process whose node is also named kiro_plant and writes a 1e9 N wrench at about 6 kHz from ``--forge-at`` for
``--forge-s`` (test/publish_hostile.py, at the graph's real-time priority, as the test starts it), and once
without it. The trust rule (nodes/writers.py) refuses every forged sample; what is left to see is the flood's
load. From each run's bag:

* ``centred``: periods the plant's valve watchdog ran with the valves centred (its ``kiro_plant: valve watchdog``
  statuses, which carry the trip count and step at every change), in the forge window plus 0.3 s, and in the
  window of the same length before it (steady contact, nothing injected);
* sensor-fault statuses (none may come from the forged wrench), the foreign wrench samples the nodes counted and
  the recorder kept apart, the forger's rate;
* the plant's real-time factor and the controller's rate.

Printed with ``uptime`` and the engine's real-time factor of the same case (the machine's speed in this run).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

import numpy as np  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from ros_procs import finish, ros_env, start  # noqa: E402

from kiro_hydraulic import rt  # noqa: E402
from kiro_hydraulic import topics as T  # noqa: E402
from kiro_hydraulic.bag.msgdefs import message_class  # noqa: E402
from kiro_hydraulic.cli.main import simulate  # noqa: E402
from kiro_hydraulic.config import load_config  # noqa: E402
from kiro_hydraulic.launcher.domain import claim_domain  # noqa: E402
from kiro_hydraulic.launcher.run import run_graph  # noqa: E402

DT = 0.001


def statuses(bag: Path) -> list[tuple[int, str, str, dict]]:
    """(level, name, message, values) of every /diagnostics status in the bag, in the order recorded."""
    cls = message_class("diagnostic_msgs/msg/DiagnosticArray")
    out = []
    with open(bag, "rb") as f:
        for _s, channel, message in make_reader(f).iter_messages(topics=[T.DIAGNOSTICS], log_time_order=False):
            if channel.topic != T.DIAGNOSTICS:
                continue
            for st in deserialize_message(message.data, cls).status:
                level = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) else int(st.level)
                out.append((level, st.name, st.message, {kv.key: kv.value for kv in st.values}))
    return out


def centred(sts, a_s: float, b_s: float) -> int:
    """Periods with the valves centred in [a_s, b_s) [s of sim time], from the watchdog's change statuses: the trip
    count is exact at each change and rises by one a period while tripped."""
    changes = sorted({(int(v["step"]), int(v["trips"]), lv == 2) for lv, name, _m, v in sts
                      if name == "kiro_plant: valve watchdog" and "step" in v})

    def trips_at(k: int) -> int:
        before = [c for c in changes if c[0] <= k]
        if not before:
            return 0
        step, trips, tripped = before[-1]
        return trips + (k - step if tripped else 0)

    return trips_at(int(round(b_s / DT))) - trips_at(int(round(a_s / DT)))


def one_run(args, forge: bool, work: Path) -> dict:
    cfg = load_config("step_wall", overrides={"scenario.duration_s": args.duration, "graph.mode": "realtime",
                                              "graph.extra_subscribers": 1})
    bag = work / f"{'forge' if forge else 'clean'}.mcap"
    result: dict = {}
    report: dict = {}
    with claim_domain() as domain:
        th = threading.Thread(target=lambda: result.update(run_graph(cfg, str(bag), work, domain=domain)),
                              daemon=True)
        th.start()
        if forge:
            prio = min(int(cfg[f"rt.priority_{r}"]) for r in ("io", "inner", "outer", "recorder"))
            plan = {"forge_at": args.forge_at, "forge_s": args.forge_s, "forge_node": "kiro_plant", "seed": 3,
                    "rt_priority": prio, "realtime": True}
            fifo = rt.enter_before_exec({"policy": cfg["rt.policy"], "priority": prio}, rt.STARTUP_GUARD_S)
            pub = start([str(ROOT / "test" / "publish_hostile.py"), json.dumps(plan)], ros_env(domain),
                        preexec_fn=fifo)
            out, err = finish(pub, 300)
            if pub.returncode != 0 or '"sent"' not in out:
                raise SystemExit(f"the forger failed: {err[-2000:]}")
            report = json.loads(out.strip().splitlines()[-1])
        th.join(timeout=300)
    sts = statuses(bag)
    a, b = args.forge_at, args.forge_at + args.forge_s + 0.3
    plant, ctl = result["timing"]["kiro_plant"], result["timing"]["kiro_controller"]
    faults = [(m, v.get("topic")) for lv, name, m, v in sts if lv == 2 and name.endswith(": sensor fault")]
    foreign: dict[str, int] = {}  # node -> its count (the inputs statuses are cumulative)
    for _lv, name, _m, v in sts:
        if name.endswith(": inputs"):
            foreign[name] = max(foreign.get(name, 0), int(v.get("wrench: foreign publisher", 0)))
    return {"forge": forge, "centred_in_window": centred(sts, a, b), "centred_before": centred(sts, 2 * a - b, a),
            "sensor_faults": len(faults), "foreign_wrench_counted": foreign,
            "forge_hz": report.get("forge_hz"), "plant_rtf": plant.get("realtime_factor"),
            "controller_hz": round(ctl["cycles"] / plant["wall_time_s"], 1) if plant.get("wall_time_s") else None,
            "watchdog_trips": plant.get("watchdog_trips")}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--duration", type=float, default=6.5)
    p.add_argument("--forge-at", type=float, default=5.0)
    p.add_argument("--forge-s", type=float, default=1.0)
    args = p.parse_args()
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip(), flush=True)
    rows = []
    for i in range(args.pairs):
        for forge in (True, False):
            with tempfile.TemporaryDirectory() as d:
                row = one_run(args, forge, Path(d))
            eng = simulate("step_wall", "tank", {"scenario.duration_s": 4.0})["realtime_factor"]
            row["engine_rtf"] = eng
            rows.append(row)
            print(json.dumps({"pair": i, **row}), flush=True)
    for forge in (True, False):
        mine = [r for r in rows if r["forge"] is forge]
        med = {k: float(np.median([r[k] for r in mine if r[k] is not None]))
               for k in ("centred_in_window", "centred_before", "sensor_faults", "plant_rtf", "controller_hz")
               if any(r[k] is not None for r in mine)}
        print(("with the forger:   " if forge else "without it:        ") + json.dumps(med))
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
