"""What the kiro_foxglove bridge costs the 1 kHz graph (real processes, as `kiro run --foxglove` starts them).

    python bench/bench_foxglove.py [--duration 5] [--runs 3] [--rates 50,1000] [--modes realtime,lockstep]
                                   [--param rt.enabled=true ...]

Runs of case 1 without and with the bridge alternate (so a change of the machine's load hits both
alike); with it, a Foxglove WebSocket client (websockets) is connected and subscribed to every channel,
as the Foxglove app would be. Printed per mode: medians over --runs of the lockstep real-time factor, or
the realtime controller rate, its period p99, the plant's missed deadlines, the share of plant steps
whose newest command was older than 2 ms and the watchdog trips; and the bridge's own CPU (every thread
of its process) as a share of one core. ``--rates``: the bridge's sweeps per second (``rate_hz``; 1000 =
every sample of each 1 kHz topic). ``--param NAME=VALUE`` overrides a parameter of every run (e.g.
``rt.enabled=true``: the graph's nodes at real-time priority, the bridge, a tool, at normal priority). The
recorder is off (it is measured in bench_recorder.py).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import websockets  # noqa: E402

from kiro_hydraulic.config import load_config, parse_override  # noqa: E402
from kiro_hydraulic.launcher.domain import claim_domain  # noqa: E402
from kiro_hydraulic.launcher.run import run_graph  # noqa: E402
from kiro_hydraulic.nodes.foxglove_node import READY_LINE  # noqa: E402


async def _subscribe_all(port: int, stop: threading.Event, counts: dict) -> None:
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        sid = 0
        while not stop.is_set():
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.2)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:
                return
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    subs = []
                    for c in msg["channels"]:
                        sid += 1
                        subs.append({"id": sid, "channelId": c["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            elif frame[0] == 1:
                counts["messages"] = counts.get("messages", 0) + 1


def _client(log: Path, stop: threading.Event, counts: dict) -> None:
    while not stop.is_set():
        text = log.read_text() if log.is_file() else ""
        m = re.search(READY_LINE + r"[\d.]+:(\d+)", text)
        if m:
            asyncio.run(_subscribe_all(int(m.group(1)), stop, counts))
            return
        time.sleep(0.05)


def run(mode: str, duration: float, tmp: Path, tag: str, rate: float | None, params: dict) -> dict:
    extra = 0 if rate is None else 1
    cfg = load_config("step_wall", overrides={**params, "scenario.duration_s": duration, "graph.mode": mode,
                                              "graph.extra_subscribers": extra})
    logs = tmp / tag
    logs.mkdir()
    stop, counts = threading.Event(), {}
    client = None
    if rate is not None:
        client = threading.Thread(target=_client, args=(logs / "kiro_foxglove.log", stop, counts), daemon=True)
        client.start()
    with claim_domain() as domain:
        fox = None if rate is None else ["-p", "port:=0", "-p", f"rate_hz:={rate}"]
        res = run_graph(cfg, None, logs, domain=domain, foxglove=fox)
    stop.set()
    if client is not None:
        client.join(timeout=10)
    res["client_messages"] = counts.get("messages", 0)
    return res


def figures(mode: str, r: dict, duration: float) -> dict:
    p, c = r["timing"]["kiro_plant"], r["timing"]["kiro_controller"]
    out = {"load": os.getloadavg()[0]}
    if mode == "lockstep":
        out["rtf"] = p["realtime_factor"]
    else:
        out.update(rate_hz=c["cycles"] / duration, p99_ms=c["period_p99_ms"], plant_missed=p["missed_deadlines"],
                   old_cmd_pct=100 * p.get("cmd_older_than_2ms_fraction", float("nan")),
                   trips=p.get("watchdog_trips"))
    fox = r["timing"].get("kiro_foxglove")
    if fox:
        out["bridge_cpu_pct"] = 100 * fox["cpu_s"] / fox["wall_s"]
        out["client_messages"] = r["client_messages"]
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--rates", default="50,1000")
    ap.add_argument("--modes", default="realtime,lockstep")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="override a parameter of every run (repeatable)")
    a = ap.parse_args()
    params = dict(parse_override(p) for p in a.param)
    rates = [float(x) for x in a.rates.split(",")]
    print(f"load average at start: {os.getloadavg()}  (2 cores shared with other jobs), params {params}")
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        for mode in a.modes.split(","):
            rows: dict[str, list[dict]] = {}
            for i in range(a.runs):
                for rate in [None, *rates]:
                    name = "no bridge" if rate is None else f"bridge {rate:g}/s"
                    f = figures(mode, run(mode, a.duration, tmp, f"{mode}{i}_{rate}", rate, params), a.duration)
                    rows.setdefault(name, []).append(f)
                    print(f"{mode} run {i}, {name}: " + ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else
                                                                f"{k} {v}" for k, v in f.items()), flush=True)
            for name, fs in rows.items():
                med = {k: statistics.median(f[k] for f in fs) for k in fs[0] if fs[0][k] is not None}
                print(f"{mode}, {name}: median of {len(fs)}: " + ", ".join(f"{k} {v:.3f}" for k, v in med.items()))
    print(f"load average at end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
