"""The graph's topics: one table that the engine's bags, the nodes and the README share.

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

from dataclasses import dataclass

from kiro_hydraulic.bag import msgdefs


@dataclass(frozen=True)
class Topic:
    name: str
    schema: str  # pkg/msg/Type
    publisher: str  # node
    rate: str
    content: str
    qos: str = "reliable, volatile, keep_last 1000"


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

TOPICS: tuple[Topic, ...] = (
    Topic(JOINT_STATES, msgdefs.JOINT_STATE, "kiro_plant", "1 kHz",
          "encoder angles `position` [rad]; `effort` = actuator force A1·P1 − A2·P2 from the pressure "
          "sensors [N, joint 6: N·m]; no velocity (not measured)"),
    Topic(CHAMBER_PRESSURES, msgdefs.FLOAT64_MULTI_ARRAY, "kiro_plant", "1 kHz",
          "P1 (cap side) of joints 1-6 then P2 (rod side) [Pa gauge]; labels in the layout"),
    Topic(WRENCH, msgdefs.WRENCH_STAMPED, "kiro_plant", "1 kHz",
          "F/T sensor: force [N] and torque [N·m] the tool exerts on the environment, frame base_link"),
    Topic(EE_POSE, msgdefs.POSE_STAMPED, "kiro_plant", "1 kHz", "true tool pose (tool0) in base_link [m]"),
    Topic(WALL_POSITION, msgdefs.FLOAT64, "kiro_plant", "1 kHz", "scenario wall position x_env [m] (ground truth)"),
    Topic(ESTIMATED, msgdefs.JOINT_STATE, "kiro_estimator", "1 kHz",
          "SOED estimates: `position` z0 [rad], `velocity` z1 [rad/s], `effort` z2 = acceleration [rad/s²]"),
    Topic(VALVE_COMMAND, msgdefs.JOINT_STATE, "kiro_controller", "1 kHz",
          "valve voltages u of joints 1-6 in `effort` [V], saturated at ±valve_voltage_limit_v; stamped with the "
          "period t_k of the measurement it was computed from (held over [t_k, t_k+1]); no position/velocity"),
    Topic(JOINT_REFERENCE, msgdefs.JOINT_STATE, "kiro_impedance", "1 kHz",
          "inner-loop reference q_d [rad], q̇_d [rad/s], `effort` = q̈_d [rad/s²]"),
    Topic(EE_POSE_DESIRED, msgdefs.POSE_STAMPED, "kiro_impedance", "1 kHz",
          "task trajectory x_d [m], held orientation"),
    Topic(EE_POSE_COMMANDED, msgdefs.POSE_STAMPED, "kiro_impedance", "1 kHz",
          "impedance output x_ref (faded after a detection) handed to IK [m]"),
    Topic(TANK_STATE, msgdefs.FLOAT64_MULTI_ARRAY, "kiro_impedance", "1 kHz",
          "[tank energy T (J), α, β, γ, φ, detected, armed]; NaN energy for the conventional variant"),
    Topic(VALVES_ENABLED, msgdefs.BOOL, "kiro_plant", "on change",
          "valve amplifier enabled (false while the valve watchdog has the valves centred for longer than a "
          "blip: the outer and inner loops hold the measured pose and re-initialise from it on resume)",
          LATCHED_QOS),
    Topic(DIAGNOSTICS, msgdefs.DIAGNOSTIC_ARRAY, "every node", "on change + 1 Hz",
          "contact-loss fault (impedance: ERROR once β switches, armed state); valve watchdog (plant: ERROR); "
          "dropped inputs (WARN `<node>: inputs`); loop timing (`<node>: timing`)"),
    Topic(CLOCK, msgdefs.CLOCK, "kiro_plant", "1 kHz (lockstep)", "sim time", "best_effort, volatile, keep_last 1"),
    Topic(PARAMETER_EVENTS, msgdefs.PARAMETER_EVENT, "every node (rclpy)", "on change",
          "parameter declarations at start-up and every accepted `ros2 param set` (live tuning; the change is "
          "applied at the next period, announced as `<node>: parameters` on /diagnostics with its sim time)"),
)
