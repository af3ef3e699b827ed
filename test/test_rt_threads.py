"""Which threads of a node process get the real-time policy (rt.threads, kiro_hydraulic/rt.py): by kind.

The kinds come from the names Fast DDS 2.14 gives its threads (``dds.ev.0``, ``dds.udp.7411``, ...) and its
well-known ports (PB 7400 + DG 250 x domain + offset: even offsets metatraffic, odd user data).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from ros_procs import ROOT, ros_env

from kiro_hydraulic import rt
from kiro_hydraulic.config import load_config

MAIN = 100


@pytest.mark.parametrize(("name", "domain", "kind"), [
    ("python", 0, "other"),  # a thread of rmw or rclpy (the graph listener), not the loop
    ("dds.ev.0", 0, "data"),  # heartbeats, acknowledgements, repairs of the data writers
    ("dds.shm.wdog", 0, "data"),
    ("dds.udp.7400", 0, "discovery"),  # metatraffic multicast
    ("dds.udp.7410", 0, "discovery"),  # metatraffic unicast, participant 0
    ("dds.udp.7414", 0, "discovery"),  # ... participant 2
    ("dds.udp.7411", 0, "data"),  # user unicast, participant 0
    ("dds.shm.7411", 0, "data"),
    ("dds.shm.7415", 0, "data"),
    ("dds.udp.8660", 5, "discovery"),  # domain 5: 7400 + 1250 + 10
    ("dds.udp.8661", 5, "data"),
    ("dds.udp.7410", 5, "data"),  # below the domain's range: not a discovery port of it, kept on the data side
    ("dds.shm.7000", 0, "data"),
    ("dds.asyn.0.0", 0, "discovery"),  # the asynchronous builtin writers
])
def test_a_thread_is_classified_by_its_fast_dds_name(name, domain, kind):
    assert rt.thread_kind(MAIN + 1, name, domain, MAIN) == kind


def test_the_main_thread_is_the_loop_whatever_its_name():
    assert rt.thread_kind(MAIN, "python", 0, MAIN) == "loop"


def test_the_schema_asks_for_every_thread_by_default_and_the_data_path_only_on_request():
    realtime = {"graph.mode": "realtime"}
    assert rt.wanted(load_config("step_wall", overrides=realtime), ["kiro_plant"])["threads"] == "all"
    assert rt.wanted(load_config("step_wall", overrides={**realtime, "rt.threads": "data"}),
                     ["kiro_plant"])["threads"] == "data"


CHILD = r'''
import json, os, sys, threading, time
from kiro_hydraulic import rt
rt.block_guard_signal()
import rclpy
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node("rt_threads_probe")
node.create_publisher(Float64, "x", 10)
node.create_subscription(Float64, "x", lambda m: None, 10)
time.sleep(0.3)
want = {"policy": "fifo", "priority": 30, "cpus": None, "lock_memory": False, "guard_ms": 1000.0,
        "threads": sys.argv[1]}
g = rt.apply(want)
main = threading.main_thread().native_id
domain = int(os.environ["ROS_DOMAIN_ID"])
guard = rt._STATE["guard_thread"].native_id  # a Python thread: its OS name is the process's
rows = []
for t in sorted(int(x) for x in os.listdir("/proc/self/task")):
    name = "rt-guard" if t == guard else open(f"/proc/self/task/{t}/comm").read().strip()
    rows.append([name, rt.thread_kind(t, name, domain, main), os.sched_getscheduler(t),
                 os.sched_getparam(t).sched_priority])
rt.release()
print(json.dumps({"granted": g.summary(), "threads": rows}))
'''


def threads_of(which: str) -> tuple[dict, list]:
    p = subprocess.run([sys.executable, "-c", CHILD, which], capture_output=True, text=True, timeout=120,
                       env=ros_env(), cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    return out["granted"], out["threads"]


@pytest.mark.graph  # an rclpy process with Fast DDS's threads
def test_data_puts_the_loop_and_the_dds_data_path_at_the_priority_and_leaves_discovery_at_normal():
    granted, rows = threads_of("data")
    assert granted["threads"] == "data" and granted["policy"] == "fifo"
    kinds = {k for _n, k, _p, _q in rows}
    assert {"loop", "data", "discovery", "other"} <= kinds, rows  # the probe has threads of every kind
    for name, kind, policy, prio in rows:
        if name == "rt-guard":
            assert (policy, prio) == (os.SCHED_FIFO, 31), rows
        elif kind in ("loop", "data"):
            assert (policy, prio) == (os.SCHED_FIFO, 30), (name, kind, rows)
        else:
            assert (policy, prio) == (os.SCHED_OTHER, 0), (name, kind, rows)


@pytest.mark.graph
def test_all_puts_every_thread_at_the_priority():
    granted, rows = threads_of("all")
    assert granted["threads"] == "all"
    assert all(policy == os.SCHED_FIFO for _n, _k, policy, _q in rows), rows
