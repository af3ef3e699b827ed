"""Writer trust (nodes/writers.py), without rclpy: which writers' samples a node takes, on a faked discovery.

A GID here is 16 bytes: the first 12 are the writer's participant (its process), the last 4 the writer.
"""

from __future__ import annotations

import pytest

from kiro_hydraulic.config import ConfigError, load_config, trusted_writers
from kiro_hydraulic.nodes import writers
from kiro_hydraulic.nodes.writers import WriterTrust


def gid(process: int, writer: int) -> bytes:
    return bytes([process]) * 12 + bytes([writer]) * 4


class Discovery:
    """What the graph cache lists per topic: (GID, fully qualified node name); a test edits it as it goes."""

    def __init__(self):
        self.writers: dict[str, list[tuple[bytes, str]]] = {}
        self.lookups = 0

    def __call__(self, topic: str):
        self.lookups += 1
        return list(self.writers.get(topic, ()))


def make(allowed: str = "", namespace: str = "/"):
    disc, counts, statuses = Discovery(), {}, []

    def note(topic, what):
        counts[f"{topic}: {what}"] = counts.get(f"{topic}: {what}", 0) + 1

    trust = WriterTrust("kiro_controller", namespace, disc, trusted_writers(allowed), note,
                        lambda level, name, msg, values: statuses.append((level, name, msg, dict(values))))
    return trust, disc, counts, statuses


@pytest.fixture
def now(monkeypatch) -> list[float]:
    """writers.py's monotonic clock [s], set by the test: ``now[0] += dt``."""
    t = [100.0]
    monkeypatch.setattr(writers.time, "monotonic", lambda: t[0])
    return t


def sample(g: bytes, n: int = 0):
    return (f"payload {n}".encode(), {"publisher_gid": g})


def test_the_topic_tables_publisher_is_trusted_and_any_other_writer_is_refused_counted_and_reported_once():
    trust, disc, counts, statuses = make()
    plant, tool = gid(1, 1), gid(2, 1)
    disc.writers["wrench"] = [(plant, "/kiro_plant"), (tool, "/my_tool")]
    assert trust.admit("wrench", sample(plant), None)
    for n in range(5):
        assert not trust.admit("wrench", sample(tool, n), None)
    assert counts == {"wrench: foreign publisher": 5}
    assert len(statuses) == 1
    level, name, msg, values = statuses[0]
    assert (level, name, values["node"], values["topic"]) == (2, "kiro_controller: input integrity", "/my_tool",
                                                              "wrench")
    assert "/my_tool" in msg and "never used" in msg
    assert disc.lookups == 1  # one look-up decided both: afterwards the verdicts are remembered


def test_a_second_instance_of_the_publisher_node_is_refused_while_the_first_is_alive(now):
    """Trust by name is not enough: a second `ros2 run kiro_plant` is another participant with the same name."""
    trust, disc, counts, statuses = make()
    first, second = gid(1, 1), gid(7, 1)
    disc.writers["joint_states"] = [(first, "/kiro_plant"), (second, "/kiro_plant")]
    assert trust.admit("joint_states", sample(first), None)
    now[0] += writers.REFRESH_S  # (within it, the second's first sample would wait for the next look-up)
    assert not trust.admit("joint_states", sample(second), None)
    assert counts == {"joint_states: foreign publisher": 1}
    assert "a second /kiro_plant (another process)" in statuses[0][2]
    assert trust.admit("joint_states", sample(first), None)  # the first goes on being taken


def test_another_writer_of_the_adopted_instance_is_trusted_on_its_own_topic():
    trust, disc, _counts, _statuses = make()
    js, wrench = gid(1, 1), gid(1, 2)
    disc.writers = {"joint_states": [(js, "/kiro_plant")], "wrench": [(wrench, "/kiro_plant")]}
    assert trust.admit("joint_states", sample(js), None)
    assert trust.admit("wrench", sample(wrench), None)


def test_a_restarted_publisher_is_adopted_once_the_old_instance_has_been_silent(now):
    trust, disc, counts, statuses = make()
    old, new = gid(1, 1), gid(2, 1)
    disc.writers["joint_reference"] = [(old, "/kiro_impedance"), (new, "/kiro_impedance")]
    assert trust.admit("joint_reference", sample(old), None)
    now[0] += writers.SILENT_S * 0.5
    assert not trust.admit("joint_reference", sample(new), None)  # the old one is alive: a second instance
    trust.known.pop(new)  # (as if it had never been seen: its verdict is remembered otherwise)
    now[0] += writers.SILENT_S * 1.01
    assert trust.admit("joint_reference", sample(new), None)  # the old one fell silent: a restart
    assert statuses[-1][0] == 1 and "restarted" in statuses[-1][2]
    assert not trust.admit("joint_reference", sample(old), None)  # and the old one is never taken again
    assert counts == {"joint_reference: foreign publisher": 2}


def test_a_restart_whose_first_samples_came_while_the_old_instance_still_sent_is_adopted_once_it_is_silent(
        now):
    """A quick restart: the new instance sends before the old one's last samples are SILENT_S old. Refused at first
    (it cannot be told from a second process yet), it is asked again and adopted once the old one is silent."""
    trust, disc, counts, _statuses = make()
    old, new = gid(1, 1), gid(2, 1)
    disc.writers["valve_command"] = [(old, "/kiro_controller"), (new, "/kiro_controller")]
    assert trust.admit("valve_command", sample(old), None)
    now[0] += writers.REFRESH_S
    assert not trust.admit("valve_command", sample(new), None)
    steps = 0
    while not trust.admit("valve_command", sample(new), None):
        now[0] += 0.01
        steps += 1
        assert steps < 200, "never adopted"
    assert writers.SILENT_S <= now[0] - 100.0 <= writers.SILENT_S * 1.3
    assert counts["valve_command: foreign publisher"] == steps + 1


def test_a_writer_discovery_has_not_named_yet_is_parked_then_delivered_in_order(now):
    trust, disc, counts, _statuses = make()
    g = gid(3, 1)
    disc.writers["valve_command"] = [(g, "/_NODE_NAME_UNKNOWN_")]
    got = []
    for n in range(3):
        assert not trust.admit("valve_command", sample(g, n), got.append)
    assert len(trust.parked) == 3 and trust.retry_in() == writers.REFRESH_S
    trust.retry()
    assert not got  # still unnamed
    disc.writers["valve_command"] = [(g, "/kiro_controller")]
    now[0] += writers.REFRESH_S
    trust.retry()
    assert [p[0] for p in got] == [b"payload 0", b"payload 1", b"payload 2"] and not trust.parked
    assert counts == {} and trust.retry_in() == float("inf")


def test_in_lockstep_a_parked_sample_keeps_the_arrival_order_of_the_trusted_ones_behind_it(now):
    """An unnamed writer's sample parks; a trusted writer's samples that come after it wait behind it (within
    hold_s), so the node takes one period's inputs in the order they came, whichever writer discovery names
    first. Past hold_s the trusted ones go on."""
    disc, got = Discovery(), []
    trust = WriterTrust("kiro_controller", "/", disc, trusted_writers(""), lambda t, w: None,
                        lambda *a: None, hold_s=writers.LOCKSTEP_HOLD_S)
    plant, estimator = gid(1, 1), gid(2, 1)
    disc.writers = {"joint_states_estimated": [(estimator, "/kiro_estimator")]}
    assert trust.admit("joint_states_estimated", sample(estimator, 0), got.append)  # named: taken at once
    assert not trust.admit("joint_states", sample(plant, 1), got.append)  # not named yet: parked
    assert not trust.admit("joint_states_estimated", sample(estimator, 2), got.append)  # behind it: waits
    assert got == []
    disc.writers["joint_states"] = [(plant, "/kiro_plant")]
    now[0] += writers.REFRESH_S
    trust.retry()
    assert [p[0] for p in got] == [b"payload 1", b"payload 2"]
    assert not trust.admit("joint_states", sample(gid(3, 1), 3), got.append)  # another unnamed writer
    now[0] += writers.LOCKSTEP_HOLD_S
    assert trust.admit("joint_states_estimated", sample(estimator, 4), got.append)  # its hold is over


def test_in_realtime_a_parked_sample_holds_nothing_behind_it():
    trust, disc, _counts, _statuses = make()
    plant, estimator = gid(1, 1), gid(2, 1)
    disc.writers = {"joint_states_estimated": [(estimator, "/kiro_estimator")]}
    assert not trust.admit("joint_states", sample(plant, 1), None)
    assert trust.admit("joint_states_estimated", sample(estimator, 2), None)


def test_parked_samples_of_a_writer_never_named_are_dropped_as_unverified_after_the_park_time(now):
    trust, disc, counts, _statuses = make()
    g = gid(3, 1)
    got = []
    assert not trust.admit("wrench", sample(g), got.append)
    now[0] += writers.PARK_S
    trust.retry()
    assert not got and not trust.parked and counts == {"wrench: unverified publisher": 1}


def test_a_parked_sample_whose_writer_turns_out_foreign_is_counted_and_never_delivered(now):
    trust, disc, counts, statuses = make()
    g = gid(3, 1)
    got = []
    assert not trust.admit("wrench", sample(g), got.append)
    disc.writers["wrench"] = [(g, "/rogue")]
    now[0] += writers.REFRESH_S
    trust.retry()
    assert not got and counts == {"wrench: foreign publisher": 1} and statuses[0][0] == 2


def test_a_flood_of_unnamed_samples_is_bounded():
    trust, disc, counts, _statuses = make()
    g = gid(3, 1)
    for n in range(writers.PARK_MAX + 10):
        trust.admit("wrench", sample(g, n), None)
    assert len(trust.parked) == writers.PARK_MAX and counts == {"wrench: unverified publisher": 10}


def test_graph_trusted_writers_allows_a_named_node_on_one_topic_or_on_every_input():
    trust, disc, counts, _statuses = make("wrench:my_ft_driver, /replay/bag_player")
    ft, player = gid(4, 1), gid(5, 1)
    for topic in ("wrench", "joint_states"):
        disc.writers[topic] = [(ft, "/my_ft_driver"), (player, "/replay/bag_player")]
    assert trust.admit("wrench", sample(ft), None)
    assert trust.admit("wrench", sample(player), None)
    ft2 = gid(4, 2)
    disc.writers["joint_states"].append((ft2, "/my_ft_driver"))
    assert not trust.admit("joint_states", sample(ft2), None)  # trusted on the wrench only
    assert trust.admit("joint_states", sample(player), None)  # trusted on every input
    assert counts == {"joint_states: foreign publisher": 1}


def test_the_publisher_is_looked_for_in_the_nodes_namespace():
    trust, disc, counts, _statuses = make(namespace="/robot1")
    here, there = gid(1, 1), gid(2, 1)
    disc.writers["wrench"] = [(here, "/robot1/kiro_plant"), (there, "/kiro_plant")]
    assert trust.admit("wrench", sample(here), None)
    assert not trust.admit("wrench", sample(there), None)


@pytest.mark.parametrize(("text", "word"), [("foo:bar", "'foo' is not an input topic"), ("9x", "'9x' is not a ROS"),
                                            ("wrench:", "'' is not a ROS")])
def test_a_bad_trusted_writers_entry_is_refused_at_start_up_with_the_parameters_name(text, word):
    with pytest.raises(ConfigError, match="graph.trusted_writers") as err:
        load_config("step_wall", overrides={"graph.trusted_writers": text})
    assert word in str(err.value)


def test_closed_by_default():
    assert all(not names for names in trusted_writers(load_config("step_wall")["graph.trusted_writers"]).values())


def test_a_parked_sample_refused_later_goes_to_the_refuse_callback_whether_named_foreign_expired_or_evicted(now):
    """What the recorder relies on to keep every sample: a parked one ends in exactly one of deliver or refuse."""
    trust, disc, counts, _statuses = make()
    rogue, unnamed, flood = gid(3, 1), gid(4, 1), gid(5, 1)
    got, refused = [], []
    assert trust.admit("wrench", sample(rogue, 1), got.append, refused.append) is None
    assert trust.admit("wrench", sample(unnamed, 2), got.append, refused.append) is None
    disc.writers["wrench"] = [(rogue, "/rogue")]
    now[0] += writers.REFRESH_S
    trust.retry()
    assert [p[0] for p in refused] == [b"payload 1"] and len(trust.parked) == 1  # named foreign: refused now
    now[0] += writers.PARK_S
    trust.retry()
    assert [p[0] for p in refused] == [b"payload 1", b"payload 2"] and not trust.parked  # expired unnamed
    for n in range(writers.PARK_MAX + 3):
        trust.admit("chamber_pressures", sample(flood, n), got.append, refused.append)
    assert [p[0] for p in refused[2:]] == [b"payload 0", b"payload 1", b"payload 2"]  # evicted: the oldest first
    assert not got and counts["wrench: unverified publisher"] == 1
