"""The one parameter schema: loads ROS 2 params-files and validates every value.

``config/kiro.yaml`` holds robot, hydraulics and gains; a scenario file from
``config/scenarios/`` is layered on top; ``overrides`` (``name=value`` from the command line or
``-p name:=value`` in a node) come last. Every parameter is declared once in :data:`SCHEMA` with its
type, array length, allowed range and a one-line description; the engine and the ROS nodes (which
declare their parameters with descriptors built from the same entries) therefore refuse exactly
the same bad values, with the same message::

    parameter 'hydraulics.bulk_modulus_pa' = -1.5e9 is out of range: allowed (0, inf)
"""

from __future__ import annotations

import copy
import difflib
import functools
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

INF = math.inf


class ParamsLoader(yaml.SafeLoader):
    """YAML 1.1 loader that also reads ``1.5e9`` as a float, as ROS 2's params parser does."""


ParamsLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)
SCENARIOS = ("step_wall", "rippled_wall", "friction")
VARIANTS = ("tank", "conventional")
INNER_LAWS = ("backstepping",)
"""The inner control laws ``controller.inner`` may name (``control.inner.LAWS`` maps each to its class)."""


class ConfigError(ValueError):
    """A parameter is missing, unknown, of the wrong type or length, or out of range."""


@dataclass(frozen=True)
class Param:
    """One parameter: ``kind`` in (float, int, bool, str); ``length`` None for a scalar.

    Range ``lo``/``hi`` applies to every element; ``open_lo``/``open_hi`` exclude the bound.
    """

    name: str
    kind: type
    description: str
    length: int | None = None
    lo: float = -INF
    hi: float = INF
    open_lo: bool = False
    open_hi: bool = False
    choices: tuple[str, ...] | None = None

    def range_text(self) -> str:
        if self.name == "graph.inject":
            return "fault specs, see description"
        if self.name == "graph.status_readers":
            return "ROS node names, comma-separated"
        if self.name == "graph.trusted_writers":
            return "NODE or TOPIC:NODE entries, comma-separated"
        if self.choices:
            return "one of " + ", ".join(self.choices)
        if self.kind is bool:
            return "true or false"
        left = "(" if self.open_lo or self.lo == -INF else "["
        right = ")" if self.open_hi or self.hi == INF else "]"
        return f"{left}{_fmt(self.lo)}, {_fmt(self.hi)}{right}"


def _fmt(x: float) -> str:
    return "inf" if x == INF else "-inf" if x == -INF else f"{x:g}"


def _p(name, kind, description, length=None, lo=-INF, hi=INF, open_lo=False, open_hi=False, choices=None):
    return Param(name, kind, description, length, lo, hi, open_lo, open_hi, choices)


def _pos(name, description, length=None):
    """A strictly positive float (scalar or array)."""
    return _p(name, float, description, length, lo=0.0, open_lo=True)


def _nonneg(name, description, length=None):
    return _p(name, float, description, length, lo=0.0)


F = float
SCHEMA: tuple[Param, ...] = (
    # robot (paper Table A1 + assumed inertia)
    _p("robot.dh_alpha_deg", F, "modified-DH alpha_{i-1} [deg]", 6, -180, 180),
    _nonneg("robot.dh_a_mm", "modified-DH a_{i-1} [mm]", 6),
    _p("robot.dh_d_mm", F, "modified-DH d_i [mm]", 6, -5000, 5000),
    _p("robot.dh_theta_offset_deg", F, "constant offset added to q_i in theta_i [deg]", 6, -180, 180),
    _nonneg("robot.tool_d_mm", "tool offset along z6 [mm]"),
    _p("robot.gravity_m_s2", F, "gravity in the base frame [m/s^2]", 3, -20, 20),
    _pos("robot.link_mass_kg", "link masses [kg]", 6),
    _p("robot.link_com_m", F, "link COM in link frame, xyz per link [m]", 18, -3, 3),
    _p("robot.link_inertia_kgm2", F, "inertia about COM, Ixx Iyy Izz Ixy Ixz Iyz per link [kg m^2]", 36, -100, 100),
    _nonneg("robot.armature_kgm2", "reflected actuator inertia per joint [kg m^2]", 6),
    _p("robot.joint_lower_deg", F, "lower joint limit = actuator retracted [deg]", 6, -180, 180),
    _p("robot.joint_upper_deg", F, "upper joint limit = actuator extended [deg]", 6, -180, 180),
    _p("robot.q_initial_guess_deg", F, "IK seed for the initial configuration [deg]", 6, -180, 180),
    # hydraulics (paper Tables 1-2 + assumed)
    _pos("hydraulics.bulk_modulus_pa", "effective bulk modulus beta [Pa]"),
    _p("hydraulics.discharge_coefficient", F, "orifice discharge coefficient C_d", None, 0, 1, open_lo=True),
    _pos("hydraulics.oil_density_kg_m3", "oil density rho [kg/m^3]"),
    _pos("hydraulics.supply_pressure_pa", "supply pressure P_s [Pa]"),
    _pos("hydraulics.relief_pressure_pa", "port relief valves: no chamber pressure rises above this [Pa], "
         "> supply, < 1.5 x supply (the plausibility bound of the pressure transducers)"),
    _nonneg("hydraulics.tank_pressure_pa", "tank (return) pressure P_t [Pa], < P_s"),
    _pos("hydraulics.orifice_area_gradient_m", "valve orifice area gradient omega [m]"),
    _pos("hydraulics.valve_gain_m_per_v", "spool displacement per volt K_v [m/V]", 6),
    _pos("hydraulics.valve_voltage_limit_v", "valve command saturation [V]"),
    _pos("hydraulics.cylinder_bore_mm", "cylinder bore diameters [mm]", 5),
    _pos("hydraulics.cylinder_rod_mm", "cylinder rod diameters [mm], < bore", 5),
    _pos("hydraulics.cylinder_stroke_mm", "cylinder strokes [mm]", 5),
    _pos("hydraulics.rotary_displacement_m3_per_rad", "rotary actuator displacement A_r [m^3/rad]"),
    _pos("hydraulics.mount_a_mm", "cylinder mount: pivot distance a from the joint axis [mm]", 5),
    _pos("hydraulics.mount_b_mm", "cylinder mount: pivot distance b from the joint axis [mm]", 5),
    _p("hydraulics.mount_phi_deg", F, "cylinder mount angle offset phi, L = f(q + phi) [deg]", 5, -360, 360),
    _pos("hydraulics.dead_volume_a_m3", "dead volume of chamber 1 (cap side) [m^3]", 6),
    _pos("hydraulics.dead_volume_b_m3", "dead volume of chamber 2 (rod side) [m^3]", 6),
    _nonneg("hydraulics.leakage_m3_per_s_pa", "internal leakage coefficient C_leak [m^3/(s Pa)]", 6),
    _nonneg("hydraulics.viscous_friction", "actuator viscous friction [N s/m | N m s/rad]", 6),
    _pos("hydraulics.end_stop_stiffness", "stroke end-stop penalty stiffness [N/m]"),
    _nonneg("hydraulics.end_stop_damping", "stroke end-stop penalty damping [N s/m]"),
    _pos("hydraulics.rotary_end_stop_stiffness", "rotary actuator (joint 6) end-stop penalty stiffness [N m/rad]"),
    _nonneg("hydraulics.rotary_end_stop_damping", "rotary actuator (joint 6) end-stop penalty damping [N m s/rad]"),
    _pos("environment.wall_stiffness_n_per_m", "wall stiffness K_e [N/m]"),
    # sensors
    _nonneg("sensors.encoder_noise_rad", "joint encoder noise std [rad]"),
    _nonneg("sensors.pressure_noise_pa", "pressure transducer noise std [Pa]"),
    _nonneg("sensors.force_noise_n", "F/T sensor force noise std [N]"),
    _p("sensors.seed", int, "sensor noise RNG seed", None, 0, 2**31 - 1),
    _pos("sensors.ft_force_range_n", "F/T sensor rated force range per axis: a larger |F_i| is a sensor fault [N]"),
    _pos("sensors.ft_torque_range_nm", "F/T sensor rated torque range per axis: a larger |M_i| is a sensor fault "
         "[N m]"),
    _nonneg("sensors.joint_limit_margin_deg", "encoder angle beyond a joint limit by more than this is a sensor fault "
            "[deg]"),
    _p("sensors.pressure_min_pa", F, "lowest plausible chamber pressure, gauge (the highest: 1.5 x supply "
       "pressure) [Pa]", None, -1e6, 0),
    _nonneg("sensors.fault_clear_s", "a sensor fault ends after plausible samples spanning this long (stamps; "
            "unstamped chamber_pressures: as many samples as plant.dt_s periods), not at the first one [s]"),
    _pos("sensors.joint_rate_limit_rad_s", "fastest joint motion an actuator can make: a larger jump between two "
         "encoder samples (per second of stamp difference) is a sensor fault [rad/s]"),
    # plant and estimator
    _p("plant.dt_s", F, "control/plant period [s]", None, 1e-5, 0.01),
    _p("plant.substeps", int, "RK4 sub-steps per period", None, 1, 1000),
    _pos("estimator.lipschitz_rad_s3", "SOED Lipschitz bound L on |q'''| [rad/s^3]", 6),
    # inner loop (paper sec. 4.1 + assumed)
    _pos("inner.K1", "step-1 gain K1", 6),
    _pos("inner.lambda1", "sliding-surface slope lambda1 [1/s]", 6),
    _nonneg("inner.eta1", "step-1 robust gain eta1", 6),
    _pos("inner.sigma1", "tanh boundary width sigma1"),
    _pos("inner.K2", "step-2 gain K2 [1/s]", 6),
    _nonneg("inner.eta2", "step-2 robust gain eta2", 6),
    _pos("inner.sigma2", "tanh boundary width sigma2"),
    _nonneg("inner.K_delta", "lumped-uncertainty adaptation gain K_Delta", 6),
    _nonneg("inner.eta_delta", "lumped-uncertainty adaptation sign gain eta_Delta", 6),
    _nonneg("inner.K_cleak", "leakage adaptation gain K_Cleak", 6),
    _nonneg("inner.eta_cleak", "leakage adaptation sign gain eta_Cleak", 6),
    _pos("inner.y3d_derivative_cutoff_hz", "cut-off of the filtered derivative of y3d [Hz]"),
    # outer loop (paper Table 3 + assumed), N-mm-s units
    _pos("impedance.D_m", "impedance mass D_m [N s^2/mm]", 3),
    _pos("impedance.B_m", "impedance damping B_m [N s/mm]", 3),
    _pos("impedance.K_m", "impedance stiffness K_m [N/mm]", 3),
    _nonneg("impedance.K_pf", "force proportional gain K_pf", 3),
    _nonneg("impedance.K_if", "force integral gain K_if [1/s]", 3),
    _nonneg("impedance.eta_f", "force sign-term gain eta_f [N]", 3),
    _p("impedance.guarded_approach", bool, "force integral frozen until the first confirmed contact, x_ref speed "
       "along F_d limited to approach_speed_mm_s until the force first reaches F_d (false: the paper's approach)"),
    _pos("impedance.approach_speed_mm_s", "guarded approach: largest x_ref speed along F_d until the force first "
         "reaches F_d [mm/s]"),
    _pos("impedance.ik_gain", "closed-loop inverse kinematics gain [1/s]"),
    _pos("impedance.joint_speed_limit_rad_s", "joint reference speed limits of the IK [rad/s]", 6),
    _p("impedance.resume_rate_rad_s", F, "after a hold the IK starts from the measured tool orientation and turns "
       "back to the held one at no more than this angular rate [rad/s]", None, 0.0, 5.0, open_lo=True),
    _p("impedance.workspace_min_mm", F, "lower corner of the box x_ref is kept in [mm]", 3, -5000, 5000),
    _p("impedance.workspace_max_mm", F, "upper corner of the box x_ref is kept in [mm]", 3, -5000, 5000),
    _pos("tank.T_u_j", "tank upper bound T_u [J] (detection)"),
    _pos("tank.T_l_j", "tank lower bound T_l [J], < T_u"),
    _p("tank.contact_fraction", F, "contact confirmed by the F/T sensor while F_ext sign(F_d) >= this fraction "
       "of |F_d|; the tank trips after the advance a wall of the measured stiffness would answer with it",
       None, 0, 1, open_lo=True, open_hi=True),
    _p("tank.latch", bool, "latch the contact-loss detection until reset"),
    _pos("tank.arm_dwell_s", "steady contact needed before the detector is armed [s]"),
    _p("tank.arm_band", F, "contact force band, as fractions of F_d, that counts as steady contact", 2, 0, 10),
    _pos("shaping.d_max_mm", "shaping width d_max [mm]"),
    _nonneg("shaping.dx_s_mm", "shaping robust region dx_s [mm]"),
    _nonneg("shaping.eps_set_mm", "back-off of the faded set point from x_contact [mm]"),
    _pos("shaping.fade_time_s", "fade blend time [s]"),
    _pos("shaping.delay_s", "time delay of the position comparison [s]"),
    _p("controller.variant", str, "outer-loop variant", choices=VARIANTS),
    _p("controller.inner", str, "inner-loop control law", choices=INNER_LAWS),
    # scenario and task (config/scenarios/*.yaml)
    _p("scenario.name", str, "scenario", choices=SCENARIOS),
    _pos("scenario.duration_s", "run length [s]"),
    _p("scenario.wall_x_mm", F, "wall position along x before the loss [mm]", None, 0, 5000),
    _nonneg("scenario.loss_time_s", "time of the contact loss [s]"),
    _p("scenario.wall_x_after_mm", F, "wall position after the wall event at loss_time_s [mm] (> wall_x_mm: "
       "moves away, < wall_x_mm: towards the tool)", None, 0, 5000),
    _p("scenario.wall_ramp_s", F, "the wall moves to wall_x_after_mm linearly over this time from loss_time_s "
       "[s] (0: a step)", None, 0, 60),
    _nonneg("scenario.ripple_amplitude_mm", "wall ripple amplitude [mm]"),
    _pos("scenario.ripple_period_s", "wall ripple period [s]"),
    _nonneg("scenario.ripple_end_s", "ripple ends at this time [s]"),
    _p("scenario.friction_ratio", F, "friction along z: mu in F_fr = mu F_ext,x (a Coulomb coefficient)", None, 0, 1),
    _p("task.x_initial_mm", F, "initial tool position [mm]", 3, -5000, 5000),
    _p("task.x_desired_start_mm", F, "desired trajectory at t = 0 [mm]", 3, -5000, 5000),
    _p("task.x_desired_velocity_mm_s", F, "desired trajectory velocity [mm/s]", 3, -1000, 1000),
    _p("task.force_desired_n", F, "desired contact force F_d [N]", 3, -1000, 1000),
    _p("task.tool_rpy_deg", F, "held tool orientation, roll-pitch-yaw in the base frame [deg]", 3, -180, 180),
    # node graph (kiro run / the nodes; the in-process engine ignores these)
    _p("graph.mode", str, "clock of the node graph: lockstep (sim time, plant waits for each command) or realtime",
       choices=("lockstep", "realtime")),
    _p("graph.cmd_timeout_s", F, "realtime valve watchdog: valves centred when the newest command is older [s]",
       None, 0, 1, open_lo=True),
    _p("graph.lockstep_cmd_timeout_s", F, "lockstep valve watchdog: no valve command for the awaited period within "
       "this wall time → valves centred and disabled, the plant steps on with them centred until commands resume [s]",
       None, 0, 3600, open_lo=True),
    _p("graph.disable_after_s", F, "realtime: a valve-watchdog trip that lasts this long disables the valves "
       "(valves_enabled false: the outer and inner loops hold the measured pose until fresh commands) [s]",
       None, 0, 60, open_lo=True),
    _p("graph.estimate_fallback_s", F, "lockstep: the controller waits this long (wall) for a missing estimate, "
       "then runs on backward-difference velocity until estimates return [s]", None, 0, 3600, open_lo=True),
    _p("graph.input_timeout_s", F, "realtime: a controller input older than this (sim-time stamp behind the newest "
       "joint_states; pressures: wall time since received) is stale: zero valve command [s]", None, 0, 10,
       open_lo=True),
    _p("graph.stamp_tolerance_s", F, "an input stamped more than this ahead of the node's clock is dropped "
       "(time sanity) [s]", None, 0, 10, open_lo=True),
    _p("graph.fault_report_period_s", F, "minimum interval between two input-fault reports (log + /diagnostics) "
       "of one node [s]", None, 0, 60, open_lo=True),
    _p("graph.extra_subscribers", int, "subscribers besides the graph's own (recorder, tools) every node waits for "
       "before the first step", None, 0, 16),
    _p("graph.status_readers", str, "comma-separated names of nodes outside the graph (kiro run: its own kiro_run) "
       "whose /diagnostics reader every node has discovered before the first step, so that the node's final "
       "timing status is acknowledged to them before it exits; empty: none"),
    _p("graph.trusted_writers", str, "writers a node takes inputs from besides the node the topic table names as "
       "the topic's publisher, comma-separated: NODE (every input topic) or TOPIC:NODE; NODE relative to the graph's "
       "namespace or /fully/qualified; empty: only the table's publishers (the default, closed)"),
    _p("graph.inject", str, "fault injection in the publishing node, comma-separated: drop:TOPIC@T[:FRACTION[:DUR]], "
       "delay:TOPIC@T:SECONDS[:DUR] (realtime only), freeze:TOPIC@T[:DUR], "
       "offset:TOPIC@T:VALUE[:DUR] (joint_states / wrench / chamber_pressures: VALUE added to every angle [rad] / "
       "force [N] / pressure [Pa]); T, DUR sim time [s]; empty: none"),
    _p("graph.realtime_clock_readers", bool, "realtime: the graph nodes read /clock (use_sim_time true) like in "
       "lockstep; false: they run on the wall clock (their stamps are t_k all the same) and save a /clock reader each"),
    _p("graph.realtime_aux_rate_hz", F, "realtime: rate of the ground-truth and visualisation topics (ee_pose, "
       "wall_position, ee_pose_desired, ee_pose_commanded; no node reads them) [Hz]; every control stream and "
       "lockstep stay at 1/plant.dt_s", None, 1, 1000),
    # real-time process settings of the graph's nodes (kiro_hydraulic/rt.py); applied in graph.mode realtime only
    _p("rt.enabled", bool, "realtime mode: give each node process its scheduling policy, priority, CPU and locked "
       "memory below (default on; --param rt.enabled=false: the OS defaults)"),
    _p("rt.threads", str, "which threads of a node process get the real-time policy: all, or data (the loop and "
       "the middleware's data path, discovery at normal scheduling: measured worse, a priority inversion at a "
       "participant's join, docs/decisions/0024)", choices=("all", "data")),
    _p("rt.policy", str, "real-time scheduling policy of the node processes that have a priority below",
       choices=("fifo", "rr")),
    _p("rt.priority_io", int, "real-time priority of the robot I/O process (kiro_plant); 0: normal scheduling",
       None, 0, 98),
    _p("rt.priority_inner", int, "real-time priority of the inner loop and the estimator it reads (kiro_controller, "
       "kiro_estimator); 0: normal scheduling", None, 0, 98),
    _p("rt.priority_outer", int, "real-time priority of the outer loop (kiro_impedance); 0: normal scheduling",
       None, 0, 98),
    _p("rt.priority_recorder", int, "real-time priority of the recorder (kiro run's kiro_recorder), below the graph's: "
       "starved at normal priority it lost samples and stalled the graph's writers; 0: normal scheduling", None, 0, 98),
    _p("rt.cpu_io", int, "CPU the robot I/O process is pinned to; -1: any", None, -1, 1023),
    _p("rt.cpu_inner", int, "CPU the inner-loop and estimator processes are pinned to; -1: any", None, -1, 1023),
    _p("rt.cpu_outer", int, "CPU the outer-loop process is pinned to; -1: any", None, -1, 1023),
    _p("rt.lock_memory", bool, "mlockall (current and future pages) in the processes that get a real-time priority"),
    _p("rt.guard_ms", F, "a real-time thread that runs this long without blocking is demoted to normal scheduling "
       "(SIGXCPU of RLIMIT_RTTIME), and killed 1 s later if it could not be [ms]", None, 5, 10000),
)
BY_NAME: dict[str, Param] = {p.name: p for p in SCHEMA}


def package_config_dir() -> Path:
    """``config/`` of the source tree, else ``<prefix>/share/kiro_hydraulic/config``."""
    import sys

    here = Path(__file__).resolve().parent.parent / "config"
    if (here / "kiro.yaml").is_file():
        return here
    return Path(sys.prefix) / "share" / "kiro_hydraulic" / "config"


def scenario_path(name: str) -> Path:
    """A built-in scenario's file (``step_wall``, ...), or ``name`` itself if it is a path to a YAML file."""
    if name in SCENARIOS:
        return package_config_dir() / "scenarios" / f"{name}.yaml"
    path = Path(name)
    if path.suffix in (".yaml", ".yml") or "/" in name:
        if not path.is_file():
            raise ConfigError(f"scenario file not found: {path}" if not path.exists()
                              else f"scenario file {path} is not a file")
        return path
    raise ConfigError(f"unknown scenario '{name}': allowed one of {', '.join(SCENARIOS)}, or a path to a "
                      "scenario YAML file")


@functools.lru_cache(maxsize=64)
def _parsed(text: str):
    """The YAML document of ``text`` (parsed once per text: config/kiro.yaml is read by every load)."""
    return yaml.load(text, Loader=ParamsLoader)


def read_params_file(path: str | Path) -> dict[str, Any]:
    """Flattened ``ros__parameters`` of every node section of a ROS 2 params-file."""
    path = Path(path)
    try:
        doc = copy.deepcopy(_parsed(path.read_text()))
    except FileNotFoundError:
        raise ConfigError(f"params file not found: {path}") from None
    except IsADirectoryError:
        raise ConfigError(f"params file {path} is a directory, not a file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"params file {path} is not a text (UTF-8) file") from None
    except OSError as exc:
        raise ConfigError(f"params file {path} cannot be read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"params file {path} is not valid YAML: {exc}".replace("\n", " ")) from None
    if not isinstance(doc, dict):
        raise ConfigError(f"params file {path}: expected a mapping of node names to 'ros__parameters'")
    flat: dict[str, Any] = {}
    for node, section in doc.items():
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ConfigError(f"params file {path}: section '{node}' has no 'ros__parameters'")
        if not isinstance(section["ros__parameters"], dict):
            raise ConfigError(f"params file {path}: 'ros__parameters' of section '{node}' must be a mapping "
                              "of parameter names to values")
        _flatten(section["ros__parameters"], "", flat)
    return flat


def _flatten(tree: Mapping, prefix: str, out: dict[str, Any]) -> None:
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            _flatten(value, name + ".", out)
        else:
            out[name] = value


def check_value(param: Param, value: Any) -> Any:
    """Return ``value`` normalised (tuple for arrays) or raise :class:`ConfigError`."""
    shown = repr(value) if not isinstance(value, float) else f"{value:g}"
    if param.length is None:
        return _check_scalar(param, value, shown)
    if not isinstance(value, list | tuple):
        raise ConfigError(f"parameter '{param.name}' = {shown} has the wrong type: expected a list of "
                          f"{param.length} {param.kind.__name__}")
    if len(value) != param.length:
        raise ConfigError(f"parameter '{param.name}' has length {len(value)}: expected {param.length}")
    return tuple(_check_scalar(param, v, repr(v), index=i) for i, v in enumerate(value))


def _check_scalar(param: Param, value: Any, shown: str, index: int | None = None) -> Any:
    where = f"'{param.name}'" if index is None else f"'{param.name}'[{index}]"
    kind = param.kind
    ok = (
        (kind is bool and isinstance(value, bool))
        or (kind is str and isinstance(value, str))
        or (kind is int and isinstance(value, int) and not isinstance(value, bool))
        or (kind is float and isinstance(value, int | float) and not isinstance(value, bool))
    )
    if not ok:
        raise ConfigError(f"parameter {where} = {shown} has the wrong type: expected {kind.__name__}")
    if kind is float:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"parameter {where} = {shown} is not finite: allowed {param.range_text()}")
    if param.choices and value not in param.choices:
        raise ConfigError(f"parameter {where} = {shown} is not allowed: allowed {param.range_text()}")
    if kind in (int, float):
        below = value < param.lo or (param.open_lo and value == param.lo)
        above = value > param.hi or (param.open_hi and value == param.hi)
        if below or above:
            raise ConfigError(f"parameter {where} = {value:g} is out of range: allowed {param.range_text()}")
    return value


IMPEDANCE_POLE_DT_MAX = 20.0
"""Largest |Re λ|·dt of the impedance's fastest pole whose exact step is computed to ~1e-9 (Van Loan)."""
STROKE_ROUNDING_MM = 0.5
"""How far a cylinder's stroke may fall short of its travel over the joint range [mm]: the paper's strokes
are that travel to the millimetre (joint 2: 180 mm for 180.05)."""


def _cross_checks(v: Mapping[str, Any]) -> None:
    """Relations between parameters (each message names the parameter that must change)."""

    def fail(name, msg):
        raise ConfigError(f"parameter '{name}' = {_show(v[name])} {msg}")

    ps = v["hydraulics.supply_pressure_pa"]
    if not ps < v["hydraulics.relief_pressure_pa"] < 1.5 * ps:
        fail("hydraulics.relief_pressure_pa", f"must be > hydraulics.supply_pressure_pa = {ps:g} and < 1.5 times it "
             "(above that a pressure is a sensor fault)")
    if v["hydraulics.tank_pressure_pa"] >= v["hydraulics.supply_pressure_pa"]:
        fail("hydraulics.tank_pressure_pa", f"must be < hydraulics.supply_pressure_pa = "
             f"{v['hydraulics.supply_pressure_pa']:g}")
    if v["tank.T_l_j"] >= v["tank.T_u_j"]:
        fail("tank.T_l_j", f"must be < tank.T_u_j = {v['tank.T_u_j']:g}")
    lo, hi = v["tank.arm_band"]
    if lo >= hi:
        fail("tank.arm_band", "must be [low, high] with low < high (fractions of |F_d|)")
    if v["tank.contact_fraction"] >= lo:
        fail("tank.contact_fraction", f"must be < tank.arm_band[0] = {lo:g} (steady contact must be confirmed "
             "contact)")
    for i, (rod, bore) in enumerate(zip(v["hydraulics.cylinder_rod_mm"], v["hydraulics.cylinder_bore_mm"],
                                        strict=True)):
        if rod >= bore:
            fail("hydraulics.cylinder_rod_mm", f"element {i} must be < the bore ({bore:g} mm)")
    dt = v["plant.dt_s"]
    for i, (D, B, K) in enumerate(zip(v["impedance.D_m"], v["impedance.B_m"], v["impedance.K_m"], strict=True)):
        # the exact (ZOH) impedance step and its energy integrals (Van Loan) hold e^{+|Re λ| dt} and
        # e^{−|Re λ| dt} terms: beyond |Re λ| dt = 20 their product loses every digit (then overflows)
        disc = B * B - 4.0 * D * K
        fastest = (B + math.sqrt(disc)) / (2.0 * D) if disc > 0.0 else B / (2.0 * D)
        if fastest * dt > IMPEDANCE_POLE_DT_MAX:
            raise ConfigError(f"parameter 'impedance.D_m'[{i}] = {D:g} with impedance.B_m[{i}] = {B:g}, impedance.K_m"
                              f"[{i}] = {K:g}: the impedance's fastest pole {fastest:.3g} 1/s is beyond "
                              f"{IMPEDANCE_POLE_DT_MAX:g}/plant.dt_s = {IMPEDANCE_POLE_DT_MAX / dt:.3g} 1/s, its exact "
                              "step cannot be computed in double precision (raise D_m or lower B_m)")
    w_dt = 2.0 * math.pi * v["inner.y3d_derivative_cutoff_hz"] * dt
    if w_dt > 1.0:  # the filter is explicit Euler: beyond 1 it overshoots every period, beyond 2 it diverges
        fail("inner.y3d_derivative_cutoff_hz", f"must be <= 1/(2 pi plant.dt_s) = {1.0 / (2.0 * math.pi * dt):.4g} Hz "
             "(the discrete derivative filter is unstable beyond)")
    flat = v["robot.link_inertia_kgm2"]
    for i in range(len(flat) // 6):
        ixx, iyy, izz, ixy, ixz, iyz = flat[6 * i:6 * i + 6]
        # positive semi-definite (every principal minor >= 0): the inertia of a body about its COM
        minors = (ixx, iyy, izz, ixx * iyy - ixy * ixy, ixx * izz - ixz * ixz, iyy * izz - iyz * iyz,
                  ixx * (iyy * izz - iyz * iyz) - ixy * (ixy * izz - iyz * ixz) + ixz * (ixy * iyz - iyy * ixz))
        if min(minors) < 0.0:
            raise ConfigError(f"parameter 'robot.link_inertia_kgm2' link {i + 1} (elements {6 * i}-{6 * i + 5}: "
                              f"Ixx Iyy Izz Ixy Ixz Iyz = {', '.join(f'{x:g}' for x in flat[6 * i:6 * i + 6])}) "
                              "is not the inertia of a body: the matrix must be positive semi-definite")
    for i, (lo, hi) in enumerate(zip(v["robot.joint_lower_deg"], v["robot.joint_upper_deg"], strict=True)):
        if lo >= hi:
            fail("robot.joint_lower_deg", f"element {i} must be < robot.joint_upper_deg[{i}] = {hi:g}")
    for i, phi in enumerate(v["hydraulics.mount_phi_deg"]):
        # θ = q + φ over the joint range must not reach a dead point (θ = k·180°): there the cylinder's moment
        # arm a·b·sin θ / L vanishes and changes sign, and the joint cannot be driven through it
        lo, hi = v["robot.joint_lower_deg"][i] + phi, v["robot.joint_upper_deg"][i] + phi
        if math.floor(lo / 180.0) != math.floor(hi / 180.0) or lo % 180.0 == 0.0:
            fail("hydraulics.mount_phi_deg", f"element {i}: q + phi spans [{lo:g}, {hi:g}] deg over the joint range "
                 f"(robot.joint_lower_deg/upper_deg[{i}]), which reaches a dead point of the cylinder (a multiple "
                 "of 180 deg): the mount angle must keep q + phi strictly between two")
    for i, (a, b) in enumerate(zip(v["hydraulics.mount_a_mm"], v["hydraulics.mount_b_mm"], strict=True)):
        if a == b:
            fail("hydraulics.mount_a_mm", f"element {i} must differ from mount_b_mm (zero-length cylinder)")
    for i, stroke in enumerate(v["hydraulics.cylinder_stroke_mm"]):
        # the stroke coordinate runs from 0 at the lower joint limit to the cylinder's travel at the upper one,
        # and the end stops sit at 0 and at the stroke: a shorter stroke puts an end stop inside the joint range
        # (the chambers' volumes then leave their physical range). Table 2 rounds the travel to the millimetre.
        a, b, phi = v["hydraulics.mount_a_mm"][i], v["hydraulics.mount_b_mm"][i], v["hydraulics.mount_phi_deg"][i]

        def length(q_deg, a=a, b=b, phi=phi):
            return math.sqrt(a * a + b * b - 2.0 * a * b * math.cos(math.radians(q_deg + phi)))

        travel = length(v["robot.joint_upper_deg"][i]) - length(v["robot.joint_lower_deg"][i])
        if stroke < abs(travel) - STROKE_ROUNDING_MM:
            fail("hydraulics.cylinder_stroke_mm", f"element {i} = {stroke:g} mm must be >= the cylinder's travel "
                 f"over the joint range, {abs(travel):.4g} mm (less {STROKE_ROUNDING_MM:g} mm of rounding; "
                 "from robot.joint_lower_deg/upper_deg and hydraulics.mount_a_mm/b_mm/phi_deg)")
    if v["graph.estimate_fallback_s"] >= v["graph.lockstep_cmd_timeout_s"]:
        fail("graph.estimate_fallback_s", f"must be < graph.lockstep_cmd_timeout_s = "
             f"{v['graph.lockstep_cmd_timeout_s']:g} (the controller must bridge a dead estimator before the "
             "plant's watchdog trips)")
    bad = [n for n in status_readers(v["graph.status_readers"]) if not NODE_NAME.fullmatch(n)]
    if bad:
        fail("graph.status_readers", f"is not allowed: '{bad[0]}' is not a ROS node name (letters, digits and "
             "underscores, not starting with a digit)")
    try:
        trusted_writers(v["graph.trusted_writers"])
    except ConfigError as err:
        fail("graph.trusted_writers", f"is not allowed: {err}")
    try:
        faults = parse_faults(v["graph.inject"])
    except ConfigError as err:
        fail("graph.inject", f"is not allowed: {err}")
    if v["graph.mode"] == "lockstep" and any(f.kind in ("drop", "delay") for f in faults):
        fail("graph.inject", "is not allowed in lockstep: drop and delay need graph.mode realtime (the lockstep "
             "plant waits for every message of a period; freeze works in both modes)")


FAULT_KINDS = ("drop", "delay", "freeze", "offset")


@dataclass(frozen=True)
class Fault:
    """One publish-side fault of ``graph.inject`` (the publishing node applies it; nodes/faults.py).

    ``value``: drop fraction (0, 1], delay [s], or offset (added to every angle [rad] / force [N] /
    pressure [Pa] of the message: a lying sensor); None for freeze. ``duration_s`` None: to the end of the run.
    """

    kind: str
    topic: str
    start_s: float
    value: float | None = None
    duration_s: float | None = None

    def text(self) -> str:
        parts = [f"{self.kind}:{self.topic}@{self.start_s:g}"]
        if self.value is not None:
            parts.append(f"{self.value:g}")
        if self.duration_s is not None:
            parts.append(f"{self.duration_s:g}")
        return ":".join(parts)


OFFSET_TOPICS = ("joint_states", "wrench", "chamber_pressures")
"""The sensor topics an ``offset`` fault can falsify (angles [rad], forces [N], pressures [Pa])."""


FAULT_TOPICS = ("joint_states", "chamber_pressures", "wrench", "ee_pose", "wall_position", "joint_states_estimated",
                "valve_command", "joint_reference", "ee_pose_desired", "ee_pose_commanded", "tank_state",
                "valves_enabled")
"""The topics a fault may be injected on (``graph.inject``): every data topic a graph node publishes.

Spelled here, not derived from the topic table, because this schema validates ``graph.inject`` and
``graph.trusted_writers`` when a configuration loads, and it sits below the table: topics.py brings
the CDR encoders of bag/, and neither config.py nor the model that imports it may reach a file format
(test/test_layers.py). test_layers checks that this list and :data:`INPUT_TOPICS` are the table's."""


def fault_topics() -> tuple[str, ...]:
    """:data:`FAULT_TOPICS`."""
    return FAULT_TOPICS


NODE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
"""A ROS node name without namespace."""


def status_readers(text: str) -> tuple[str, ...]:
    """The node names of ``graph.status_readers`` (``"kiro_run, tool"`` -> ("kiro_run", "tool"))."""
    return tuple(n.strip() for n in text.split(",") if n.strip())


WRITER_NAME = re.compile(r"/?([A-Za-z_][A-Za-z0-9_]*/)*[A-Za-z_][A-Za-z0-9_]*")
"""A ROS node name, relative or fully qualified (``my_ft_driver``, ``/sensors/my_ft_driver``)."""


INPUT_TOPICS = ("joint_states", "chamber_pressures", "wrench", "joint_states_estimated", "valve_command",
                "joint_reference", "valves_enabled")
"""The topics a graph node reads from a writer of the topic table (writer trust: nodes/writers.py), the
topics ``graph.trusted_writers`` may name; spelled here for the reason :data:`FAULT_TOPICS` gives."""


def input_topics() -> tuple[str, ...]:
    """:data:`INPUT_TOPICS`."""
    return INPUT_TOPICS


def trusted_writers(text: str) -> dict[str, tuple[str, ...]]:
    """``graph.trusted_writers`` -> {topic: node names} (``"my_ft:wrench, replay"`` -> wrench: (my_ft, replay), every
    other input topic: (replay,)); :class:`ConfigError` ('item': why)."""
    topics = input_topics()
    out: dict[str, tuple[str, ...]] = {t: () for t in topics}
    for item in (text or "").split(","):
        item = item.strip()
        if not item:
            continue
        topic, _, name = item.rpartition(":")
        topic = topic.strip().lstrip("/")
        name = name.strip()
        if not WRITER_NAME.fullmatch(name):
            raise ConfigError(f"'{item}': '{name}' is not a ROS node name")
        if topic and topic not in topics:
            raise ConfigError(f"'{item}': '{topic}' is not an input topic of the graph (one of {', '.join(topics)})")
        for t in ([topic] if topic else topics):
            out[t] = tuple(dict.fromkeys(out[t] + (name,)))
    return out


def parse_faults(text: str) -> tuple[Fault, ...]:
    """``"drop:joint_states@2:0.3,freeze:wrench@3:0.5"`` -> Faults; :class:`ConfigError` ('item': why)."""
    out = []
    for item in (text or "").split(","):
        item = item.strip()
        if not item:
            continue
        kind, _, rest = item.partition(":")
        topic, at, tail = rest.partition("@")
        topic = topic.strip().lstrip("/")
        if kind not in FAULT_KINDS:
            raise ConfigError(f"'{item}': kind must be one of {', '.join(FAULT_KINDS)}")
        if topic not in fault_topics():
            raise ConfigError(f"'{item}': topic must be one of {', '.join(fault_topics())}")
        try:
            nums = [float(x) for x in tail.split(":")] if at else []
        except ValueError:
            nums = []
        shapes = {"drop": "drop:TOPIC@T[:FRACTION[:DURATION]]", "delay": "delay:TOPIC@T:SECONDS[:DURATION]",
                  "freeze": "freeze:TOPIC@T[:DURATION]", "offset": "offset:TOPIC@T:VALUE[:DURATION]"}
        n_max = 2 if kind == "freeze" else 3
        if not nums or len(nums) > n_max or (kind in ("delay", "offset") and len(nums) < 2) or \
                not all(math.isfinite(x) for x in nums):
            raise ConfigError(f"'{item}' is not of the form {shapes[kind]} (numbers in seconds)")
        start, *more = nums
        value = None
        if kind != "freeze":
            value = more.pop(0) if more else 1.0
        duration = more[0] if more else None
        if start < 0:
            raise ConfigError(f"'{item}': start time T must be >= 0 s")
        if duration is not None and duration <= 0:
            raise ConfigError(f"'{item}': duration must be > 0 s")
        if kind == "drop" and not 0 < value <= 1:
            raise ConfigError(f"'{item}': drop fraction must be in (0, 1]")
        if kind == "delay" and not 0 < value <= 10:
            raise ConfigError(f"'{item}': delay must be in (0, 10] s")
        if kind == "offset" and topic not in OFFSET_TOPICS:
            raise ConfigError(f"'{item}': offset works on {', '.join(OFFSET_TOPICS)}")
        out.append(Fault(kind, topic, start, value, duration))
    return tuple(out)


def _show(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else repr(value)


class Config(Mapping):
    """Validated, immutable parameter set; ``cfg['hydraulics.bulk_modulus_pa']``."""

    def __init__(self, values: Mapping[str, Any], sources: Iterable[str] = ()):
        self._values = dict(values)
        self.sources = tuple(sources)

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def __iter__(self):
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def with_overrides(self, overrides: Mapping[str, Any]) -> Config:
        """A new validated config with some values replaced."""
        return validate({**self._values, **overrides}, self.sources + ("overrides",))

    def as_params_tree(self) -> dict[str, Any]:
        """Nested dict in ROS params-file layout (for writing a run's effective config)."""
        tree: dict[str, Any] = {}
        for name, value in self._values.items():
            node = tree
            *parents, leaf = name.split(".")
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = list(value) if isinstance(value, tuple) else value
        return {"/**": {"ros__parameters": tree}}


def validate(values: Mapping[str, Any], sources: Iterable[str] = ()) -> Config:
    """Check every name is known, every schema parameter present and valid, and the relations."""
    unknown = [n for n in values if n not in BY_NAME]
    if unknown:
        name = unknown[0]
        close = difflib.get_close_matches(name, BY_NAME, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ConfigError(f"unknown parameter '{name}'{hint}")
    missing = [p.name for p in SCHEMA if p.name not in values]
    if missing:
        raise ConfigError(f"parameter '{missing[0]}' is missing: {BY_NAME[missing[0]].description}")
    checked = {p.name: check_value(p, values[p.name]) for p in SCHEMA}
    _cross_checks(checked)
    return Config(checked, sources)


def changed_parameters(cfg: Mapping[str, Any], limit: int = 6) -> str:
    """The parameters (names, comma-separated; at most ``limit``) whose values differ from the shipped
    configuration of cfg's scenario, run length aside — the suspects when a run cannot be integrated."""
    shipped = load_config(cfg["scenario.name"])
    changed = [n for n in cfg if n != "scenario.duration_s" and cfg[n] != shipped[n]]
    return (", ".join(changed[:limit]) + (", ..." if len(changed) > limit else "")) if changed else "none"


def parse_override(text: str) -> tuple[str, Any]:
    """``name=value`` (value in YAML syntax, e.g. ``inner.K1=[50,50,50,50,50,50]``)."""
    name, sep, raw = text.partition("=")
    if not sep or not name:
        raise ConfigError(f"override '{text}' is not of the form name=value")
    try:
        return name.strip(), yaml.load(raw, Loader=ParamsLoader)
    except yaml.YAMLError:
        raise ConfigError(f"override '{text}': value is not valid YAML") from None


def load_layers(scenario: str | None, config: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None) -> tuple[Config, list[str]]:
    """The command line's layering: ``config/kiro.yaml`` < scenario file < ``--config`` file < ``--param``.

    Returns the validated config and one warning per value of the scenario that the ``--config`` file
    changes, and per value of the ``--config`` file that the command line (``--param``, ``--duration``,
    ...) changes: what a user wrote in a file is never replaced silently.
    """
    scenario_values = read_params_file(scenario_path(scenario)) if scenario else {}
    config_values = read_params_file(config) if config else {}
    warnings = []
    label = f"scenario {scenario}"
    for name, value in config_values.items():
        if name in scenario_values and _norm(scenario_values[name]) != _norm(value):
            warnings.append(f"--config {config} sets {name} = {_text(value)} over {_text(scenario_values[name])} "
                            f"of {label}; using {_text(value)}")
    for name, value in (overrides or {}).items():
        if name in config_values and _norm(config_values[name]) != _norm(value):
            warnings.append(f"the command line sets {name} = {_text(value)} over {_text(config_values[name])} "
                            f"of --config {config}; using {_text(value)}")
    cfg = load_config(scenario, extra_files=[config] if config else (), overrides=overrides)
    return cfg, warnings


def _norm(v: Any) -> Any:
    if isinstance(v, list | tuple):
        return tuple(_norm(x) for x in v)
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else v


def _text(v: Any) -> str:
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_text(x) for x in v) + "]"
    return _show(v) if not isinstance(v, str) else v


def load_config(
    scenario: str | None = "step_wall",
    base: str | Path | None = None,
    extra_files: Iterable[str | Path] = (),
    overrides: Mapping[str, Any] | None = None,
) -> Config:
    """Base file, then the scenario file, then extra params-files, then overrides; validated."""
    base = Path(base) if base else package_config_dir() / "kiro.yaml"
    files = [base] + ([scenario_path(scenario)] if scenario else []) + [Path(f) for f in extra_files]
    values: dict[str, Any] = {}
    for f in files:
        values.update(read_params_file(f))
    values.update(overrides or {})
    return validate(values, [str(f) for f in files] + (["overrides"] if overrides else []))


# --- live tuning (``ros2 param set`` on a running graph; docs/decisions/0007-live-tuning.md) ---------------
LIVE: dict[str, tuple[str, ...]] = {
    "kiro_impedance": ("impedance.D_m", "impedance.B_m", "impedance.K_m", "impedance.K_pf", "impedance.K_if",
                       "impedance.eta_f", "tank.", "shaping."),
}
"""Node -> the parameters (a trailing '.' = every parameter of that group) it takes at run time: the
outer loop's gains, the whole tank group and shaping. It re-creates the objects they configure from
the validated config at the next period boundary (control/outer.py: OuterLoop.retune)."""

READ_ONLY_WHY: tuple[tuple[str, str], ...] = (
    ("inner.", "inner-loop gains: a change steps the desired actuator force y3d, which the y3d derivative "
     "filter turns into a valve-command spike, and the adaptive estimates were learnt under the old gains; "
     "set them between runs"),
    ("impedance.", "IK gain, joint speed limits and workspace box are safety limits of the run"),
    ("graph.", "graph wiring and watchdogs: read once at start-up"),
    ("controller.", "the variant defines the run (bag metadata, comparison with kiro sim)"),
    ("scenario.", "the scenario defines the run (bag metadata, comparison with kiro sim)"),
    ("task.", "the task trajectory and F_d define the run (bag metadata, comparison with kiro sim)"),
    ("", "structural: the model, plant and estimator are built from it at start-up"),
)
"""Why a parameter is read-only (first matching prefix); shown in its ParameterDescriptor."""


def live_names(node: str) -> frozenset[str]:
    """The schema parameters ``node`` accepts from ``ros2 param set`` while it runs."""
    groups = LIVE.get(node, ())
    return frozenset(p.name for p in SCHEMA if any(p.name == g or (g.endswith(".") and p.name.startswith(g))
                                                    for g in groups))


def read_only_reason(name: str, node: str) -> str:
    """Why ``name`` is read-only on ``node`` (a live parameter of another node names that node)."""
    for other in LIVE:
        if other != node and name in live_names(other):
            return f"live on {other} only: set it there (this node does not use it)"
    return next(why for prefix, why in READ_ONLY_WHY if name.startswith(prefix))


def parse_param_at(text: str) -> tuple[float, str, Any]:
    """``T:name=value`` -> (T [s], name, value) for a live parameter of the outer loop; ConfigError otherwise."""
    at, sep, rest = text.partition(":")
    try:
        t = float(at)
    except ValueError:
        t = math.nan
    if not sep or not math.isfinite(t) or t < 0:
        raise ConfigError(f"--param-at '{text}' is not of the form T:name=value (T: sim time >= 0 s)")
    name, value = parse_override(rest)
    if name not in live_names("kiro_impedance"):
        raise ConfigError(f"--param-at '{text}': '{name}' is not live-tunable: allowed "
                          f"{', '.join(sorted(live_names('kiro_impedance')))}")
    return t, name, value
