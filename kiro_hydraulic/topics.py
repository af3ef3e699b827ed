"""The graph's topics: one table that the engine's bags, the nodes and the README share.

Each row (:class:`Topic`) says what a topic carries, who publishes it, which graph nodes read it, its
rate and QoS, and holds its encoder and its decoder: the engine's recording (sim/recording.py) and the
publishing node (``NodeAdapter.send``) make every message with the encoder, the reading nodes
(``InputGuard.check``) and the bag readers (``sim.recording.load_signals``) read it with the decoder;
the nodes' publishers take their QoS from the row and the join handshake waits for its readers
(docs/architecture.md, "One graph description"). :data:`PERIOD` says which system reads and writes which topic
at which period offset, in the order the engine steps them.

Names are relative (a namespace or remap moves the whole graph) except ``/clock``,
``/diagnostics`` and ``/parameter_events``, which ROS tools expect at the root. Units are SI
(REP 103); poses and wrenches are in ``base_link`` (DH frame 0 of Table A1). QoS: sensor and command streams are
reliable/volatile keep-last; ``robot_description`` and ``valves_enabled`` are transient-local so late
joiners (a restarted node, a user's tool) get the current value.

Conventions for JointState topics that carry estimates or references: ``position`` and
``velocity`` are what they say, ``effort`` carries the *acceleration* [rad/s²] (there is no
standard stamped message for a joint position/velocity/acceleration triple). ``valve_command`` is a
JointState too, with the valve voltages [V] in ``effort``: its stamp says which period a command is
for, which the lockstep plant checks (an unstamped array cannot tell a late command from a current one).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import yaml

from kiro_hydraulic.bag import cdr, msgdefs, wire
from kiro_hydraulic.model.joints import JOINT_NAMES  # the model's joints name every JointState (T.JOINT_NAMES)


@dataclass(frozen=True)
class Topic:
    """One stream of the graph: who writes it, who in the graph reads it, how its bytes are made.

    ``encode(stamp_ns, *values) -> bytes`` is the one encoder of the topic: the engine's bags
    (sim/recording.py) and the publishing node call it with the same values, so a ``kiro sim`` bag and
    a bag of the graph come from the same code per topic. ``decode(buf, finite=True)`` is its inverse,
    ``(stamp_ns, *values)`` (stamp None for an unstamped message), or :class:`~kiro_hydraulic.bag.wire.Malformed`
    with the reason when the bytes are not such a message (wrong type, lengths, joint names, stamp; with
    ``finite``, a NaN or ±Inf value). ``readers``: the graph nodes that subscribe (the start-up handshake
    waits for them; the recorder and other tools come on top)."""

    name: str
    schema: str  # pkg/msg/Type
    publisher: str  # node
    rate: str
    content: str
    qos: str = "reliable, volatile, keep_last 1000"
    readers: tuple[str, ...] = ()
    encode: Callable[..., bytes] | None = field(default=None, compare=False, repr=False)
    decode: Callable[..., tuple] | None = field(default=None, compare=False, repr=False)


JOINT_STATES = "joint_states"
CHAMBER_PRESSURES = "chamber_pressures"
WRENCH = "wrench"
EE_POSE = "ee_pose"
WALL_POSITION = "wall_position"
ESTIMATED = "joint_states_estimated"
VALVE_COMMAND = "valve_command"
JOINT_REFERENCE = "joint_reference"
EE_POSE_DESIRED = "ee_pose_desired"
EE_POSE_COMMANDED = "ee_pose_commanded"
TANK_STATE = "tank_state"
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"
PARAMETER_EVENTS = "/parameter_events"
ROBOT_DESCRIPTION = "robot_description"
VALVES_ENABLED = "valves_enabled"
LATCHED_QOS = "reliable, transient_local, keep_last 1"

TANK_STATE_LABELS = ("energy_J", "alpha", "beta", "gamma", "phi", "detected", "armed")
PRESSURE_LABELS = tuple(f"P1_joint_{i}" for i in range(1, 7)) + tuple(f"P2_joint_{i}" for i in range(1, 7))
BASE_FRAME = "base_link"
NS_PER_S = 1_000_000_000

PLANT, ESTIMATOR, CONTROLLER, IMPEDANCE = "kiro_plant", "kiro_estimator", "kiro_controller", "kiro_impedance"


# --- the encoders: (stamp [ns], values) -> CDR bytes; unstamped messages ignore the stamp -----------
def _joint_state(ns: int, position=(), velocity=(), effort=()) -> bytes:
    return cdr.encode_joint_state(ns, "", JOINT_NAMES, position, velocity, effort)


def _measured_joints(ns: int, q, actuator_force) -> bytes:
    return _joint_state(ns, q, (), actuator_force)


def _pressures(_ns: int, p1, p2) -> bytes:
    return cdr.encode_float64_multi_array(np.concatenate([p1, p2]), PRESSURE_LABELS)


def _wrench(ns: int, wrench) -> bytes:
    return cdr.encode_wrench_stamped(ns, BASE_FRAME, wrench[:3], wrench[3:])


def _pose(ns: int, position, quat_xyzw) -> bytes:
    return cdr.encode_pose_stamped(ns, BASE_FRAME, position, quat_xyzw)


def _float64(_ns: int, x: float) -> bytes:
    return cdr.encode_float64(x)


def _valve_command(ns: int, u) -> bytes:
    return _joint_state(ns, (), (), u)


def _tank_state(_ns: int, energy: float, alpha, beta, gamma, phi, detected, armed) -> bytes:
    """The row of :data:`TANK_STATE_LABELS` (flags as 0.0 / 1.0)."""
    row = np.array([energy, alpha, beta, gamma, phi, detected, armed], dtype=float)
    return cdr.encode_float64_multi_array(row, TANK_STATE_LABELS)


def _bool(_ns: int, x: bool) -> bytes:
    return cdr.encode_bool(x)


def _string(_ns: int, text: str) -> bytes:
    return cdr.encode_string(text)


def _clock(ns: int) -> bytes:
    return cdr.encode_clock(ns)


# --- the decoders: CDR bytes -> (stamp [ns] or None, values), the inverse of the encoder above --------
_NAMES = tuple(n.encode() for n in JOINT_NAMES)
_ALL = ("position", "velocity", "effort")


def _joint_state_in(buf: bytes, finite: bool = True):
    return wire.read_joint_state(buf, _NAMES, _ALL, finite)


def _measured_joints_in(buf: bytes, finite: bool = True):
    ns, q, _velocity, force = wire.read_joint_state(buf, _NAMES, ("position",), finite)  # a velocity: checked only
    return ns, q, force


def _pressures_in(buf: bytes, finite: bool = True):
    p = wire.read_float64_multi_array(buf, len(PRESSURE_LABELS), finite)
    return None, p[:6], p[6:]


def _wrench_in(buf: bytes, finite: bool = True):
    return wire.read_stamped_doubles(buf, 6, finite)


def _pose_in(buf: bytes, finite: bool = True):
    ns, v = wire.read_stamped_doubles(buf, 7, finite)
    return ns, v[:3], v[3:]


def _float64_in(buf: bytes, finite: bool = True):
    return None, wire.read_float64(buf, finite)


def _valve_command_in(buf: bytes, finite: bool = True):
    ns, _, _, u = wire.read_joint_state(buf, _NAMES, ("effort",), finite)
    return ns, u


def _tank_state_in(buf: bytes, finite: bool = True):
    row = wire.read_float64_multi_array(buf, len(TANK_STATE_LABELS), finite=False)
    if finite:  # the energy is NaN for the conventional variant (no tank)
        wire.check_finite(row[1:])
    return (None, *(float(v) for v in row))


def _bool_in(buf: bytes, _finite: bool = True):
    return None, wire.read_bool(buf)


TOPICS: tuple[Topic, ...] = (
    Topic(JOINT_STATES, msgdefs.JOINT_STATE, PLANT, "1 kHz",
          "encoder angles `position` [rad]; `effort` = actuator force A1·P1 − A2·P2 from the pressure "
          "sensors [N, joint 6: N·m]; no velocity (not measured)",
          readers=(ESTIMATOR, CONTROLLER, IMPEDANCE), encode=_measured_joints, decode=_measured_joints_in),
    Topic(CHAMBER_PRESSURES, msgdefs.FLOAT64_MULTI_ARRAY, PLANT, "1 kHz",
          "P1 (cap side) of joints 1-6 then P2 (rod side) [Pa gauge]; labels in the layout",
          readers=(CONTROLLER,), encode=_pressures, decode=_pressures_in),
    Topic(WRENCH, msgdefs.WRENCH_STAMPED, PLANT, "1 kHz",
          "F/T sensor: force [N] and torque [N·m] the tool exerts on the environment, frame base_link",
          readers=(CONTROLLER, IMPEDANCE), encode=_wrench, decode=_wrench_in),
    Topic(EE_POSE, msgdefs.POSE_STAMPED, PLANT, "1 kHz",
          "true tool pose (tool0) in base_link [m]; realtime: at graph.realtime_aux_rate_hz",
          encode=_pose, decode=_pose_in),
    Topic(WALL_POSITION, msgdefs.FLOAT64, PLANT, "1 kHz",
          "scenario wall position x_env [m] (ground truth); realtime: at graph.realtime_aux_rate_hz",
          encode=_float64, decode=_float64_in),
    Topic(ESTIMATED, msgdefs.JOINT_STATE, ESTIMATOR, "1 kHz",
          "SOED estimates: `position` z0 [rad], `velocity` z1 [rad/s], `effort` z2 = acceleration [rad/s²]",
          readers=(CONTROLLER,), encode=_joint_state, decode=_joint_state_in),
    Topic(VALVE_COMMAND, msgdefs.JOINT_STATE, CONTROLLER, "1 kHz",
          "valve voltages u of joints 1-6 in `effort` [V], saturated at ±valve_voltage_limit_v; stamped with the "
          "period t_k of the measurement it was computed from (held over [t_k, t_k+1]); no position/velocity",
          readers=(PLANT,), encode=_valve_command, decode=_valve_command_in),
    Topic(JOINT_REFERENCE, msgdefs.JOINT_STATE, IMPEDANCE, "1 kHz",
          "inner-loop reference q_d [rad], q̇_d [rad/s], `effort` = q̈_d [rad/s²]",
          readers=(CONTROLLER, PLANT), encode=_joint_state, decode=_joint_state_in),
    Topic(EE_POSE_DESIRED, msgdefs.POSE_STAMPED, IMPEDANCE, "1 kHz",
          "task trajectory x_d [m], held orientation; realtime: at graph.realtime_aux_rate_hz",
          encode=_pose, decode=_pose_in),
    Topic(EE_POSE_COMMANDED, msgdefs.POSE_STAMPED, IMPEDANCE, "1 kHz",
          "impedance output x_ref (faded after a detection) handed to IK [m]; realtime: at graph.realtime_aux_rate_hz",
          encode=_pose, decode=_pose_in),
    Topic(TANK_STATE, msgdefs.FLOAT64_MULTI_ARRAY, IMPEDANCE, "1 kHz",
          "[tank energy T (J), α, β, γ, φ, detected, armed]; NaN energy for the conventional variant",
          encode=_tank_state, decode=_tank_state_in),
    Topic(VALVES_ENABLED, msgdefs.BOOL, PLANT, "on change",
          "valve amplifier enabled (false while the valve watchdog has the valves centred for longer than a "
          "blip: the outer and inner loops hold the measured pose and re-initialise from it on resume)",
          LATCHED_QOS, readers=(CONTROLLER, IMPEDANCE), encode=_bool, decode=_bool_in),
    Topic(DIAGNOSTICS, msgdefs.DIAGNOSTIC_ARRAY, "every node", "on change + 1 Hz",
          "contact-loss fault (impedance: ERROR once β switches, armed state); valve watchdog (plant: ERROR); "
          "dropped inputs (WARN `<node>: inputs`); sensor faults (ERROR `<node>: sensor fault`); foreign "
          "writers of an input (ERROR `<node>: input integrity`; valve_command: `kiro_plant: command integrity`); "
          "loop timing (`<node>: timing`)",
          readers=(PLANT,), encode=cdr.encode_diagnostic_array),
    Topic(CLOCK, msgdefs.CLOCK, PLANT, "1 kHz (lockstep)", "sim time", "best_effort, volatile, keep_last 1",
          encode=_clock),
    Topic(PARAMETER_EVENTS, msgdefs.PARAMETER_EVENT, "every node (rclpy)", "on change",
          "parameter declarations at start-up and every accepted `ros2 param set` (live tuning; the change is "
          "applied at the next period, announced as `<node>: parameters` on /diagnostics with its sim time)"),
)
"""The streams of a run: what the engine's bags and the recorder (by default) hold."""

AUX_TOPICS = (EE_POSE, WALL_POSITION, EE_POSE_DESIRED, EE_POSE_COMMANDED)
"""Ground truth and visualisation: no node of the graph reads them. In realtime they are published every
:func:`aux_every` periods (``graph.realtime_aux_rate_hz``), in lockstep every period."""


def aux_every(mode: str, rate_hz: float, dt_s: float) -> int:
    """Periods between two messages of an :data:`AUX_TOPICS` topic (1: every period)."""
    if mode != "realtime":
        return 1
    return max(1, int(round(1.0 / (rate_hz * dt_s))))


def expected_count(n_periods: int, every: int) -> int:
    """Messages of a topic published at periods k = 0, every, 2·every, … of ``n_periods`` periods."""
    return (n_periods + every - 1) // every


ROBOT_DESCRIPTION_TOPIC = Topic(
    ROBOT_DESCRIPTION, msgdefs.STRING, PLANT, "once, at start",
    "URDF of the arm generated from the DH table (as urdf/kiro.urdf), for RViz / Foxglove / robot_state_publisher; "
    "recorded only when asked for (recorder `topics`)", LATCHED_QOS, encode=_string)

PUBLISHED: tuple[Topic, ...] = TOPICS + (ROBOT_DESCRIPTION_TOPIC,)
"""Every topic the graph publishes: the README's topic table."""
BY_NAME: dict[str, Topic] = {t.name: t for t in PUBLISHED}
ENCODE: dict[str, Callable[..., bytes]] = {t.name: t.encode for t in PUBLISHED if t.encode is not None}
"""topic -> its encoder ``(stamp_ns, *values) -> bytes`` (the engine's bags and the nodes)."""
DECODE: dict[str, Callable[..., tuple]] = {t.name: t.decode for t in PUBLISHED if t.decode is not None}
"""topic -> its decoder ``(buf, finite=True) -> (stamp_ns or None, *values)`` (the nodes' inputs, the bag readers)."""


def published_by(node: str) -> tuple[str, ...]:
    """The topics ``node`` writes (its publishers; /diagnostics, which every node writes, apart)."""
    return tuple(t.name for t in PUBLISHED if t.publisher == node)


def readers(topic: str) -> tuple[str, ...]:
    """The graph nodes that read ``topic`` (none for an unknown topic)."""
    return BY_NAME[topic].readers if topic in BY_NAME else ()


@dataclass(frozen=True)
class Step:
    """One system's work in period k (t_k = k·dt): the samples it reads and those it writes, each as ``(topic,
    offset)``: the sample stamped t_{k+offset}."""

    system: str
    reads: tuple[tuple[str, int], ...] = ()
    writes: tuple[tuple[str, int], ...] = ()


PERIOD: tuple[Step, ...] = (
    Step(PLANT, writes=((JOINT_STATES, 0), (CHAMBER_PRESSURES, 0), (WRENCH, 0), (EE_POSE, 0), (WALL_POSITION, 0))),
    Step(ESTIMATOR, reads=((JOINT_STATES, 0),), writes=((ESTIMATED, 0),)),
    Step(CONTROLLER, reads=((JOINT_STATES, 0), (CHAMBER_PRESSURES, 0), (WRENCH, 0), (ESTIMATED, 0),
                            (JOINT_REFERENCE, 0)), writes=((VALVE_COMMAND, 0),)),
    Step(IMPEDANCE, reads=((JOINT_STATES, 0), (WRENCH, 0)),
         writes=((EE_POSE_DESIRED, 0), (EE_POSE_COMMANDED, 0), (TANK_STATE, 0), (JOINT_REFERENCE, 1))),
    Step(PLANT, reads=((VALVE_COMMAND, 0), (JOINT_REFERENCE, 1))),
)
"""One period of the graph, in the order the engine (sim/engine.py) steps the systems and the lockstep graph's data
dependencies allow: the plant publishes m_k; the estimator, the inner loop (kiro_controller) and the outer loop
(kiro_impedance) compute from it; the plant holds u_k over [t_k, t_{k+1}]. The outer loop writes the reference one
period ahead (stamped t_{k+1}: it runs beside the inner loop, off its critical path), so the inner loop's u_k uses
the r_k of period k−1; the lockstep plant steps once u_k and r_{k+1} are in (the outer loop has finished period k).
Every read is of a sample written earlier: in an earlier period, or in this one by an earlier step (checked by
test_graph_period.py, with the topic table's readers). Status topics (/diagnostics, valves_enabled) are read on
change, not per period, and are not listed."""


def write_offset(system: str, topic: str) -> int:
    """The stamp offset [periods] of ``topic`` as ``system`` writes it in :data:`PERIOD` (1: t_{k+1} in period k)."""
    return next(o for s in PERIOD if s.system == system for t, o in s.writes if t == topic)


def read_offset(system: str, topic: str) -> int:
    """The stamp offset [periods] of the sample of ``topic`` that ``system`` reads in period k (:data:`PERIOD`)."""
    return next(o for s in PERIOD if s.system == system for t, o in s.reads if t == topic)


class Cadence:
    """When a status stream is due: on every change of its value, and at the first period of every second
    of sim time (t_k with t_k mod 1 s < dt), whatever dt is. The engine's bags and the publishing node
    both ask one of these, so both emit at the same stamps."""

    def __init__(self, dt_ns: int):
        self.dt_ns = int(dt_ns)
        self.last = None

    def due(self, value, stamp_ns: int) -> bool:
        """True if ``value`` at ``stamp_ns`` is to be sent; remembers it."""
        due = value != self.last or stamp_ns % NS_PER_S < self.dt_ns
        self.last = value
        return due


def contact_loss_status(detected: int, armed: int):
    """The contact-loss detector's /diagnostics status (level ERROR once a loss is detected), as a
    ``(level, name, message, hardware_id, [(key, value), ...])`` tuple for ``cdr.encode_diagnostic_array``;
    the engine's bags and the impedance node publish the same."""
    if detected:
        return (2, "kiro_impedance: contact loss", "contact loss detected: force regulation cut, set point faded",
                "kiro", [("detected", "true"), ("armed", str(bool(armed)).lower())])
    return (0, "kiro_impedance: contact loss", "armed" if armed else "not armed (no steady contact yet)",
            "kiro", [("detected", "false"), ("armed", str(bool(armed)).lower())])


# What a graph node says about itself on /diagnostics, in statuses named "<node>: graph" and "<node>: timing"
# (the nodes say it, ``kiro run`` and the plant read it)
GRAPH_READY = "graph: ready"
"""A node's "<node>: graph" message, every 0.1 s until its first input, once its writers and readers have matched."""
GRAPH_STEPPING = "stepping"
"""The plant's "kiro_plant: graph" message when every node is ready and period 0 goes out."""
GRAPH_JOINED = "taking input"
"""A node's "<node>: graph" message once it has joined (its extra readers matched and acknowledged, the
inputs queued meanwhile dropped): from here on it takes every input. Only with graph.extra_subscribers > 0."""
GRAPH_DONE = "run complete"
"""A node's "<node>: graph" message once it has published its outputs of the run's last period."""
TIMING_FINAL = "final"
"""A node's last "<node>: timing" message; its value ``summary`` is the node's whole timing summary as JSON."""


def topic_schemas() -> dict[str, str]:
    """Every documented topic and its type, robot_description included."""
    return {t.name: t.schema for t in PUBLISHED}


RUN_METADATA = "kiro_run"
"""Name of the MCAP Metadata record that says what a bag's run was (written by the engine and the recorder)."""
RUN_END_METADATA = "kiro_run_end"
"""Metadata record written when a recording is closed cleanly: ``complete`` ("true"/"false"), ``reason``,
``source`` (engine or recorder) and what the writer counted. A bag without it is from a run that crashed."""


def end_record(complete: bool, reason: str, source: str, **counts) -> dict[str, str]:
    """The ``kiro_run_end`` record (strings; non-string values as JSON text)."""
    out = {"complete": "true" if complete else "false", "reason": reason, "source": source}
    out.update({k: v if isinstance(v, str) else json.dumps(v) for k, v in counts.items()})
    return out


def run_metadata(cfg, variant: str) -> dict[str, str]:
    """The ``kiro_run`` record of a run: what a summary needs besides the messages (strings, as MCAP
    metadata requires). ``cfg``: the validated configuration (``kiro_hydraulic.config.Config``)."""
    return {
        "scenario": cfg["scenario.name"],
        "controller": variant,
        "contact_loss_time_s": repr(float(cfg["scenario.loss_time_s"])),
        "force_desired_n": json.dumps(list(cfg["task.force_desired_n"])),
        "dt_s": repr(float(cfg["plant.dt_s"])),
        "config_yaml": yaml.safe_dump(cfg.as_params_tree(), sort_keys=False),
    }
