"""Live tuning: `ros2 param set` on the outer loop's gains, applied at a period boundary, reproducible.

In-process: OuterLoop.retune carries the state (a retune to the same values changes nothing, up to
round-off: the re-armed tank's budget T_u + margin − ½ΔxᵀK_mΔx equals the running level because
T + ½ΔxᵀK_mΔx is the tank's invariant), a change alters the run from its period on and not before, an
infeasible change is refused with nothing changed. On a lockstep graph: the SetParameters service
refuses an out-of-range value, a broken relation and a read-only parameter with the schema's reason,
accepts a change in range (and an integer for a float, as `ros2 param set` sends "32"), and the bag
holds /parameter_events, the /diagnostics announcements with their sim times and a force response
equal to `kiro sim --param-at` at those times (and to the unchanged run before the change).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, SetParameters
from rclpy.node import Node
from ros_procs import call_service

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import read_messages
from kiro_hydraulic.bag.msgdefs import message_class
from kiro_hydraulic.cli.main import simulate
from kiro_hydraulic.config import BY_NAME, ConfigError, live_names, load_config, parse_param_at, read_only_reason
from kiro_hydraulic.launcher.domain import claim_domain
from kiro_hydraulic.launcher.run import graph_overrides, run_graph
from kiro_hydraulic.nodes.qos import CLOCK_QOS
from kiro_hydraulic.report.data import run_from_bag
from kiro_hydraulic.report.figures import mark_loss, plt, run_styles
from kiro_hydraulic.sim.engine import Engine
from kiro_hydraulic.sim.recording import load_signals

CHANGE_AT_S = 3.0  # in steady contact, the tank armed (engine: contact from ~0.9 s, armed ~1 s later)
K_M_NEW = [0.4, 0.4, 0.4]
T_U_NOW = 32  # tank.T_u_j of config/kiro.yaml, sent as an integer


def _engine(duration: float, param_at=()):
    cfg = load_config("step_wall", overrides={"scenario.duration_s": duration})
    eng = Engine(cfg)
    tr, _ = eng.run(param_at=param_at)
    return tr


@pytest.fixture(scope="module")
def plain():
    """The unchanged 4 s run both comparisons below hold a retuned run against."""
    return _engine(4.0)


def test_retune_to_the_same_values_changes_nothing(plain):
    cfg = load_config("step_wall")
    same = {n: cfg[n] for n in live_names("kiro_impedance")}
    retuned = _engine(4.0, [(CHANGE_AT_S, same)])
    assert retuned.tank_flags[int(CHANGE_AT_S * 1000), 1] == 1  # the tank was armed at the change
    np.testing.assert_allclose(retuned.wrench, plain.wrench, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(retuned.tank_energy, plain.tank_energy, rtol=1e-9, atol=1e-9)


def test_a_change_acts_from_its_period_on_and_not_before(plain):
    changed = _engine(4.0, [(CHANGE_AT_S, {"impedance.K_m": K_M_NEW})])
    k = int(CHANGE_AT_S * 1000)
    np.testing.assert_array_equal(changed.wrench[:k + 1], plain.wrench[:k + 1])  # r_k acts on the plant at k+1
    assert np.abs(changed.wrench[k + 2:, 0] - plain.wrench[k + 2:, 0]).max() > 1.0  # a force response [N]
    assert changed.tank_flags[k + 1:, 1].all() and not changed.tank_flags[:, 0].any()  # re-armed, no false trip


def test_a_stiff_spring_change_keeps_the_detector_armed_and_raises_nothing():
    """K_m = 1000 N/mm: the x_d-referenced budget of decision 0003 refused it (the spring energy exceeded the
    tank); the contact-anchored tank of decision 0008 always fits, so the change is taken and stays armed."""
    cfg = load_config("step_wall", overrides={"scenario.duration_s": 2.5})
    eng = Engine(cfg)
    eng.run()
    outer = eng.outer
    assert outer.tank.armed
    outer.retune(cfg.with_overrides({"impedance.K_m": [1e3, 1e3, 1e3]}), 2.5)
    assert outer.tank.armed and not outer.tank.detected
    assert outer.tank.T_l < outer.tank.T < outer.tank.T_u


def test_read_only_parameters_say_why_and_param_at_accepts_only_live_ones():
    assert "y3d" in read_only_reason("inner.K1", "kiro_controller")
    assert "live on kiro_impedance" in read_only_reason("impedance.K_pf", "kiro_controller")
    assert "structural" in read_only_reason("hydraulics.bulk_modulus_pa", "kiro_impedance")
    assert {"impedance.K_pf", "tank.T_u_j", "shaping.fade_time_s"} <= live_names("kiro_impedance")
    assert not live_names("kiro_controller") and "impedance.workspace_min_mm" not in live_names("kiro_impedance")
    assert parse_param_at("2.5:impedance.K_pf=[1,1,1]") == (2.5, "impedance.K_pf", [1, 1, 1])
    with pytest.raises(ConfigError, match="not live-tunable"):
        parse_param_at("1:plant.dt_s=0.002")
    with pytest.raises(ConfigError, match="T:name=value"):
        parse_param_at("soon:impedance.K_pf=[1,1,1]")


# --- on a running lockstep graph --------------------------------------------------------------------------
def _array(name: str, values) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                                     double_array_value=[float(v) for v in values]))


def _double(name: str, value: float) -> Parameter:
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))


class _Client:
    """SetParameters / DescribeParameters calls and the sim time of one domain, from the test process."""

    def __init__(self, domain: int):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = Node("live_tuning_test", context=self.ctx, start_parameter_services=False)
        self.ex = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.sim_s = -1.0
        self.node.create_subscription(message_class("rosgraph_msgs/msg/Clock"), T.CLOCK, self._clock, CLOCK_QOS)

    def _clock(self, m) -> None:
        self.sim_s = m.clock.sec + m.clock.nanosec * 1e-9

    def wait_sim(self, t_s: float, timeout_s: float, alive) -> None:
        deadline = time.monotonic() + timeout_s
        while self.sim_s < t_s:
            assert time.monotonic() < deadline and alive(), f"sim time {self.sim_s:.3f} s < {t_s} s"
            self.ex.spin_once(timeout_sec=0.05)

    def call(self, node: str, srv, request):
        name = f"/{node}/{'set' if srv is SetParameters else 'describe'}_parameters"
        return call_service(self.node, self.ex, srv, name, request)

    def set(self, node: str, *params: Parameter):
        return self.call(node, SetParameters, SetParameters.Request(parameters=list(params))).results[0]

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.mark.graph
@pytest.mark.timeout(300)
def test_set_parameters_on_a_running_lockstep_graph(tmp_path):
    duration = CHANGE_AT_S + 1.5
    cfg = load_config("step_wall", overrides=graph_overrides({"scenario.duration_s": duration}, "tank", "lockstep",
                                                             recorded=True))
    bag = tmp_path / "live.mcap"
    out: dict = {}
    with claim_domain() as domain:
        runner = threading.Thread(target=lambda: out.setdefault("r", run_graph(cfg, str(bag), tmp_path,
                                                                               domain=domain)), daemon=True)
        client = _Client(domain)
        runner.start()
        try:
            client.wait_sim(CHANGE_AT_S - 0.5, 240, runner.is_alive)
            bad = client.set("kiro_impedance", _array("impedance.K_pf", [-1.0, 2.0, 2.0]))
            relation = client.set("kiro_impedance", _double("tank.T_l_j", 40.0))
            read_only = client.set("kiro_controller", _array("inner.K1", [1.0] * 6))
            desc = client.call("kiro_controller", DescribeParameters,
                               DescribeParameters.Request(names=["inner.K1"])).descriptors[0]
            as_int = client.set("kiro_impedance", Parameter(name="tank.T_u_j", value=ParameterValue(
                type=ParameterType.PARAMETER_INTEGER, integer_value=T_U_NOW)))  # an int for a float: taken as 32.0
            client.wait_sim(CHANGE_AT_S, 240, runner.is_alive)
            good = client.set("kiro_impedance", _array("impedance.K_m", K_M_NEW))
        finally:
            client.close()
            runner.join(timeout=240)
    assert "r" in out and out["r"]["returncodes"]["kiro_plant"] == 0
    assert not bad.successful and "'impedance.K_pf'[0] = -1 is out of range: allowed [0, inf)" in bad.reason
    assert not relation.successful and "must be < tank.T_u_j" in relation.reason
    assert not read_only.successful and desc.read_only and "y3d" in desc.description
    assert good.successful, good.reason
    assert as_int.successful, as_int.reason

    applied = []
    events = []
    for topic, _, _, _, msg in read_messages(bag, topics=[T.DIAGNOSTICS, T.PARAMETER_EVENTS]):
        if topic == T.DIAGNOSTICS:
            applied += [(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, st.message) for st in msg.status
                        if st.name == "kiro_impedance: parameters"]
        else:
            events += [(msg.node, p.name, list(p.value.double_array_value) or p.value.double_value)
                       for p in msg.changed_parameters
                       if p.name in BY_NAME]  # not rclpy's own (use_sim_time, set by each node at start-up)
    assert events == [("/kiro_impedance", "tank.T_u_j", float(T_U_NOW)), ("/kiro_impedance", "impedance.K_m", K_M_NEW)]
    assert len(applied) == 2 and all("applied at sim time" in a[1] for a in applied), applied
    assert "tank.T_u_j = 32.0" in applied[0][1] and "impedance.K_m" in applied[1][1]
    t_same, t_applied = applied[0][0], applied[1][0]
    assert CHANGE_AT_S <= t_applied < duration - 0.5
    print(f"K_m change requested at sim >= {CHANGE_AT_S} s, applied at {t_applied:.3f} s")

    graph, _ = load_signals(bag)
    plain = simulate("step_wall", "tank", {"scenario.duration_s": duration}, out=str(tmp_path / "plain.mcap"))
    replay = simulate("step_wall", "tank", {"scenario.duration_s": duration}, out=str(tmp_path / "replay.mcap"),
                      param_at=[(t_same, "tank.T_u_j", float(T_U_NOW)), (t_applied, "impedance.K_m", K_M_NEW)])
    assert plain and replay
    sig_plain, _ = load_signals(tmp_path / "plain.mcap")
    sig_replay, _ = load_signals(tmp_path / "replay.mcap")
    t = graph["t_" + T.WRENCH]
    np.testing.assert_array_equal(t, sig_replay["t_" + T.WRENCH])
    fx, fx_plain, fx_replay = (s[T.WRENCH][:, 0] for s in (graph, sig_plain, sig_replay))
    before = t <= t_applied + 1.5e-3
    np.testing.assert_array_equal(fx[before], fx_plain[before])  # unchanged up to the period it applies
    assert np.abs(fx[~before] - fx_plain[~before]).max() > 1.0  # a force response from that period [N]
    np.testing.assert_allclose(fx, fx_replay, rtol=1e-9, atol=1e-9)  # reproduced by kiro sim --param-at

    run = run_from_bag(bag)  # kiro report marks the change on every figure
    assert run.param_changes == [(t_same, "tank.T_u_j = 32.0"), (t_applied, "impedance.K_m = [0.4, 0.4, 0.4]")]
    fig, axs = plt.subplots(1, 2)
    mark_loss(axs, [run], run_styles([run]))
    assert [ln for ln in axs[0].lines if list(ln.get_xdata()) == [t_applied, t_applied]]
    assert any("impedance.K_m" in a.get_text() for a in axs[0].texts)
    plt.close(fig)
