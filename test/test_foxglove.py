"""kiro_foxglove: a Foxglove WebSocket client subscribes to a running lockstep graph and decodes live messages.

The client speaks the Foxglove WebSocket protocol itself (``websockets``): it reads serverInfo and
advertise (JSON), subscribes to channels by id, and decodes the binary messageData frames (opcode 1,
uint32 subscription id, uint64 log time, payload) with rclpy's deserializer against the advertised
schema names. Also: the layout file in the package is the generator's output and names only graph
topics and fields.
"""

from __future__ import annotations

import asyncio
import json
import re
import struct
import threading
import time
from pathlib import Path

import pytest
import websockets
from rclpy.serialization import deserialize_message

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.config import load_config, package_config_dir
from kiro_hydraulic.launcher.domain import claim_domain
from kiro_hydraulic.launcher.observer import GraphObserver
from kiro_hydraulic.launcher.run import graph_overrides, run_graph
from kiro_hydraulic.nodes.foxglove_layout import FORCE_SCRIPT_TOPIC, layout_json
from kiro_hydraulic.nodes.foxglove_node import BRIDGE_STATUS

ROOT = Path(__file__).resolve().parents[1]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
WANTED = (T.WRENCH, T.TANK_STATE, T.JOINT_STATES, T.ROBOT_DESCRIPTION)
N_EACH = 20


def test_layout_file_is_the_generators_output_and_names_graph_topics():
    text = (ROOT / "config" / "foxglove" / "kiro_layout.json").read_text()
    assert text == layout_json(), "regenerate: python -m kiro_hydraulic.nodes.foxglove_layout > config/foxglove/..."
    installed = package_config_dir() / "foxglove" / "kiro_layout.json"
    assert installed.is_file() or (ROOT / "config" / "kiro.yaml").is_file()
    layout = json.loads(text)
    values = re.findall(r'"value": "([^"]+)"', text)
    assert len(values) >= 11
    schemas = T.topic_schemas()
    for v in values:
        topic = v.split(".")[0].lstrip("/")
        assert topic in schemas or "/" + topic == FORCE_SCRIPT_TOPIC, v
        if topic in schemas:  # the first field exists in the message type
            field = v.split(".")[1].split("[")[0]
            assert field in message_class(schemas[topic]).get_fields_and_field_types(), v
    script = layout["userScripts"]["force"]["sourceCode"]
    assert f'output = "{FORCE_SCRIPT_TOPIC}"' in script and "F_d: 100.0" in script
    assert f'"/{T.ROBOT_DESCRIPTION}"' in text and '"controlMode": "jointStates"' in text


async def _client(port: int, n_each: int, timeout_s: float) -> dict:
    """Connect, subscribe to WANTED as advertised, collect until n_each of each arrived (robot_description: 1)."""
    got: dict[str, list] = {t: [] for t in WANTED}
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        info = json.loads(await ws.recv())
        assert info["op"] == "serverInfo", info
        channels: dict[int, dict] = {}
        subs: dict[int, dict] = {}
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not all(len(v) >= (1 if t == T.ROBOT_DESCRIPTION else n_each)
                                                          for t, v in got.items()):
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=deadline - time.monotonic())
            except websockets.ConnectionClosed:  # the run ended: what came is checked below
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    new = [c for c in msg["channels"] if c["topic"].lstrip("/") in WANTED]
                    for c in new:
                        channels[c["id"]] = c
                        subs[len(subs) + 1] = c
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": sid, "channelId": c["id"]} for sid, c in subs.items() if c in new]}))
                continue
            if frame[0] != 1:  # 2 = time
                continue
            sid, log_ns = struct.unpack_from("<IQ", frame, 1)
            c = subs[sid]
            assert c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg"
            msg = deserialize_message(frame[13:], message_class(c["schemaName"]))
            got[c["topic"].lstrip("/")].append((log_ns, msg))
    return got


@pytest.mark.graph
@pytest.mark.timeout(300)
def test_websocket_client_subscribes_and_decodes_live_messages(tmp_path):
    duration = 4.0
    cfg = load_config("step_wall", overrides=graph_overrides(
        {"scenario.duration_s": duration, "graph.extra_subscribers": 1}, "tank", "lockstep", recorded=False))
    out: dict = {}
    with claim_domain() as domain:
        runner = threading.Thread(target=lambda: out.setdefault("r", run_graph(
            cfg, None, tmp_path, domain=domain, foxglove=["-p", "port:=0", "-p", "rate_hz:=100.0"])), daemon=True)
        watcher = GraphObserver(domain, "kiro_foxglove_test")  # the bridge says its port on /diagnostics
        try:
            runner.start()
            watcher.wait(lambda: BRIDGE_STATUS in watcher.statuses or not runner.is_alive(), 120)
            assert BRIDGE_STATUS in watcher.statuses, "kiro_foxglove did not say it serves"
            message, values = watcher.statuses[BRIDGE_STATUS]
        finally:
            watcher.close()
        port = int(values["port"])
        assert message == f"serving ws://127.0.0.1:{port}" and port > 0
        got = asyncio.run(_client(port, N_EACH, 120))
        print({t: len(v) for t, v in got.items()})
        runner.join(timeout=240)
    assert out["r"]["returncodes"]["kiro_plant"] == 0
    for topic in WANTED:
        assert len(got[topic]) >= (1 if topic == T.ROBOT_DESCRIPTION else N_EACH), (topic, len(got[topic]))
    urdf = got[T.ROBOT_DESCRIPTION][0][1].data
    assert "<robot" in urdf and "joint_6" in urdf
    for log_ns, w in got[T.WRENCH]:
        assert w.header.frame_id == T.BASE_FRAME
        assert log_ns == w.header.stamp.sec * 1_000_000_000 + w.header.stamp.nanosec  # log time = sim time
    stamps = [w.header.stamp.sec + w.header.stamp.nanosec * 1e-9 for _, w in got[T.WRENCH]]
    assert stamps == sorted(stamps) and 0 <= stamps[0] < stamps[-1] <= duration
    assert len(got[T.TANK_STATE][-1][1].data) == len(T.TANK_STATE_LABELS)
    assert len(got[T.JOINT_STATES][-1][1].position) == 6
    fox = out["r"]["timing"]["kiro_foxglove"]
    print(f"kiro_foxglove: {fox['sweeps']} sweeps, {fox['busy_s']} s busy, forwarded {fox['forwarded']}")
    assert fox["forwarded"]["/wrench"] >= len(got[T.WRENCH]) and fox["port"] == port


@pytest.mark.graph
@pytest.mark.parametrize("arg, says", [("rate_hz:=0.0", "'rate_hz' = 0 is out of range"),
                                       ("topics:=[wrench, no_such_topic]", "unknown topic 'no_such_topic'")])
def test_bad_bridge_parameter_is_one_line_and_exit_2(arg, says):
    import subprocess
    import sys

    from kiro_hydraulic.launcher.domain import graph_env

    with claim_domain() as domain:
        proc = subprocess.run([sys.executable, "-m", "kiro_hydraulic.nodes.foxglove_node", "--ros-args", "-p", arg,
                               "-p", "port:=0"], env=graph_env(domain), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and says in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
