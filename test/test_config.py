"""The parameter schema (kiro_hydraulic/config.py): the shipped files load, bad values are refused
with a message naming the parameter and what is allowed, and every value's origin is documented."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from kiro_hydraulic.config import (
    BY_NAME,
    SCENARIOS,
    SCHEMA,
    Config,
    ConfigError,
    load_config,
    package_config_dir,
    parse_override,
    read_params_file,
    validate,
)

REPO = Path(__file__).resolve().parent.parent
KIRO_YAML = REPO / "config" / "kiro.yaml"


# --- the shipped files ------------------------------------------------------------------------


def test_package_config_dir_is_the_source_tree_config():
    assert package_config_dir() == REPO / "config"


def test_shipped_config_loads_with_every_schema_parameter():
    cfg = load_config()
    assert isinstance(cfg, Config)
    assert set(cfg) == set(BY_NAME)
    assert cfg.sources == (str(KIRO_YAML), str(REPO / "config" / "scenarios" / "step_wall.yaml"))


def test_kiro_yaml_alone_lacks_only_scenario_and_task_parameters():
    with pytest.raises(ConfigError, match=r"parameter '(scenario|task)\.\w+' is missing"):
        load_config(scenario=None)


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_loads_and_names_itself(name):
    cfg = load_config(scenario=name)
    assert cfg["scenario.name"] == name
    assert cfg.sources[-1].endswith(f"scenarios/{name}.yaml")


def test_scenario_files_are_exactly_the_known_scenarios():
    shipped = sorted(p.stem for p in (REPO / "config" / "scenarios").glob("*.yaml"))
    assert shipped == sorted(SCENARIOS)


def test_paper_values_are_read_as_numbers_in_si():
    cfg = load_config()
    assert cfg["hydraulics.bulk_modulus_pa"] == 1.5e9
    assert cfg["hydraulics.supply_pressure_pa"] == 200e5
    assert cfg["hydraulics.tank_pressure_pa"] == 3e5
    assert cfg["tank.T_u_j"] == 32.0 and cfg["tank.T_l_j"] == 0.1
    assert cfg["sensors.seed"] == 0 and type(cfg["sensors.seed"]) is int
    assert cfg["impedance.K_m"] == (0.2,) * 3 and cfg["impedance.K_pf"] == (2.0,) * 3  # Table 3, N/mm units


# --- bad values: one table --------------------------------------------------------------------


@dataclass(frozen=True)
class Bad:
    """A way to produce a bad configuration and the fragments its ConfigError must contain."""

    make: Callable[[Path], object]
    expected: tuple[str, ...]


def override(text: str, *expected: str) -> Bad:
    """``name=value`` in YAML syntax, as from the command line, applied on top of the shipped files."""
    return Bad(lambda _tmp: load_config(overrides=dict([parse_override(text)])), expected)


def extra_file(text: str, *expected: str) -> Bad:
    """A params-file layered on top of the shipped files (``{path}`` in ``expected`` is its path)."""

    def make(tmp: Path):
        path = tmp / "extra.yaml"
        path.write_text(text)
        return load_config(extra_files=[path])

    return Bad(make, expected)


def _without(name: str):
    values = dict(load_config())
    del values[name]
    return validate(values)


BAD = {
    "negative-bulk-modulus": override(
        "hydraulics.bulk_modulus_pa=-1.5e9", "'hydraulics.bulk_modulus_pa'", "out of range",
        "allowed (0, inf)",
    ),
    "zero-bulk-modulus": override(
        "hydraulics.bulk_modulus_pa=0", "'hydraulics.bulk_modulus_pa'", "out of range", "allowed (0, inf)"
    ),
    "tank-pressure-equal-supply": override(
        "hydraulics.tank_pressure_pa=200.0e5",
        "'hydraulics.tank_pressure_pa'", "must be < hydraulics.supply_pressure_pa = 2e+07",
    ),
    "tank-pressure-above-supply": override(
        "hydraulics.tank_pressure_pa=250.0e5",
        "'hydraulics.tank_pressure_pa'", "must be < hydraulics.supply_pressure_pa",
    ),
    "zero-stroke": override(
        "hydraulics.cylinder_stroke_mm=[192.0, 180.0, 0.0, 175.0, 100.0]",
        "'hydraulics.cylinder_stroke_mm'[2]", "out of range", "allowed (0, inf)",
    ),
    "negative-stroke": override(
        "hydraulics.cylinder_stroke_mm=[-192.0, 180.0, 200.0, 175.0, 100.0]",
        "'hydraulics.cylinder_stroke_mm'[0]", "allowed (0, inf)",
    ),
    "array-too-short": override("inner.K1=[100, 100, 100, 100, 100]", "'inner.K1'", "length 5", "expected 6"),
    "array-too-long": override(
        "hydraulics.cylinder_bore_mm=[70, 80, 80, 70, 63, 50]", "'hydraulics.cylinder_bore_mm'", "length 6",
        "expected 5",
    ),
    "string-for-float": override(
        "hydraulics.bulk_modulus_pa=stiff", "'hydraulics.bulk_modulus_pa'", "wrong type", "expected float"
    ),
    "quoted-number-for-float": override(
        "hydraulics.bulk_modulus_pa='1.5e9'", "'hydraulics.bulk_modulus_pa'", "wrong type", "expected float"
    ),
    "float-for-int": override("sensors.seed=1.5", "'sensors.seed'", "wrong type", "expected int"),
    "bool-for-int": override("sensors.seed=true", "'sensors.seed'", "wrong type", "expected int"),
    "int-for-bool": override("tank.latch=1", "'tank.latch'", "wrong type", "expected bool"),
    "list-for-scalar": override(
        "hydraulics.bulk_modulus_pa=[1.5e9]", "'hydraulics.bulk_modulus_pa'", "wrong type", "expected float"
    ),
    "scalar-for-list": override("inner.K1=100.0", "'inner.K1'", "wrong type", "expected a list of 6 float"),
    "string-in-array": override(
        "inner.K1=[100, 100, fast, 100, 100, 100]", "'inner.K1'[2]", "wrong type", "expected float"
    ),
    "nan-scalar": override(
        "hydraulics.bulk_modulus_pa=.nan", "'hydraulics.bulk_modulus_pa'", "not finite", "allowed (0, inf)"
    ),
    "inf-scalar": override(
        "hydraulics.supply_pressure_pa=.inf", "'hydraulics.supply_pressure_pa'", "not finite",
        "allowed (0, inf)",
    ),
    "minus-inf-in-array": override(
        "robot.dh_d_mm=[0, 0, 0, 0, 0, -.inf]", "'robot.dh_d_mm'[5]", "not finite", "allowed [-5000, 5000]"
    ),
    "nan-in-array": override("inner.lambda1=[10, .nan, 10, 10, 10, 20]", "'inner.lambda1'[1]", "not finite"),
    "T_l-equal-T_u": override("tank.T_l_j=32.0", "'tank.T_l_j'", "must be < tank.T_u_j = 32"),
    "estimate-fallback-not-below-watchdog": override("graph.estimate_fallback_s=2.0", "'graph.estimate_fallback_s'",
                                                     "must be < graph.lockstep_cmd_timeout_s = 2"),
    "status-reader-not-a-node-name": override("graph.status_readers='kiro_run, 2nd-tool'", "'graph.status_readers'",
                                              "'2nd-tool' is not a ROS node name"),
    "T_l-above-T_u": override("tank.T_l_j=40.0", "'tank.T_l_j'", "must be < tank.T_u_j = 32"),
    "T_l-zero": override("tank.T_l_j=0.0", "'tank.T_l_j'", "out of range", "allowed (0, inf)"),
    "T_l-negative": override("tank.T_l_j=-0.1", "'tank.T_l_j'", "out of range", "allowed (0, inf)"),
    # gains are diagonal vectors: positive definite = every element > 0
    "K1-zero-element": override("inner.K1=[5000, 5000, 0, 500, 150, 15]", "'inner.K1'[2]", "allowed (0, inf)"),
    "K1-negative-element": override("inner.K1=[5000, 5000, 2000, 500, 150, -15]", "'inner.K1'[5]",
                                    "allowed (0, inf)"),
    "lambda1-zero": override("inner.lambda1=[0, 25, 25, 25, 25, 50]", "'inner.lambda1'[0]", "allowed (0, inf)"),
    "K2-negative": override("inner.K2=[-1, 1, 1, 1, 1, 1]", "'inner.K2'[0]", "allowed (0, inf)"),
    "D_m-zero": override("impedance.D_m=[0, 1, 1]", "'impedance.D_m'[0]", "allowed (0, inf)"),
    "B_m-negative": override("impedance.B_m=[1, -1, 1]", "'impedance.B_m'[1]", "allowed (0, inf)"),
    "K_m-zero": override("impedance.K_m=[1, 1, 0]", "'impedance.K_m'[2]", "allowed (0, inf)"),
    "T_u-zero": override("tank.T_u_j=0.0", "'tank.T_u_j'", "out of range", "allowed (0, inf)"),
    "T_u-negative": override("tank.T_u_j=-32.0", "'tank.T_u_j'", "out of range", "allowed (0, inf)"),
    "rod-equal-bore": override(
        "hydraulics.cylinder_rod_mm=[45.0, 50.0, 50.0, 45.0, 63.0]",
        "'hydraulics.cylinder_rod_mm'", "element 4 must be < the bore (63 mm)",
    ),
    "rod-above-bore": override(
        "hydraulics.cylinder_rod_mm=[75.0, 50.0, 50.0, 45.0, 40.0]",
        "'hydraulics.cylinder_rod_mm'", "element 0 must be < the bore (70 mm)",
    ),
    "joint-lower-equal-upper": override(
        "robot.joint_lower_deg=[-30.0, -75.0, 0.0, -70.0, 60.0, 140.0]",
        "'robot.joint_lower_deg'", "element 5 must be < robot.joint_upper_deg[5] = 140",
    ),
    "joint-lower-above-upper": override(
        "robot.joint_lower_deg=[40.0, -75.0, 0.0, -70.0, 60.0, -140.0]",
        "'robot.joint_lower_deg'", "element 0 must be < robot.joint_upper_deg[0] = 30",
    ),
    "joint-limit-out-of-range": override(
        "robot.joint_upper_deg=[30.0, -5.0, 125.0, 25.0, 120.0, 200.0]",
        "'robot.joint_upper_deg'[5]", "out of range", "allowed [-180, 180]",
    ),
    "unknown-parameter-typo": override(
        "hydraulics.bulk_modulus=1.5e9", "unknown parameter 'hydraulics.bulk_modulus'",
        "(did you mean 'hydraulics.bulk_modulus_pa'?)",
    ),
    "unknown-parameter-in-file": extra_file(
        "/**:\n  ros__parameters:\n    inner:\n      K_1: [1, 1, 1, 1, 1, 1]\n",
        "unknown parameter 'inner.K_1'", "(did you mean 'inner.K1'?)",
    ),
    "unknown-scenario-name": Bad(
        lambda _tmp: load_config(scenario="stepwall"),
        ("unknown scenario 'stepwall'", "allowed one of step_wall, rippled_wall, friction"),
    ),
    "unknown-scenario-parameter-value": override(
        "scenario.name=ramp_wall", "'scenario.name'", "not allowed",
        "allowed one of step_wall, rippled_wall, friction",
    ),
    "unknown-controller-variant": override(
        "controller.variant=admittance", "'controller.variant'", "not allowed",
        "allowed one of tank, conventional",
    ),
    "malformed-yaml": extra_file(
        "/**:\n  ros__parameters:\n    inner: {K1: [1, 2\n", "params file {path}", "is not valid YAML"
    ),
    "no-ros-parameters": extra_file(
        "kiro_plant:\n  parameters:\n    inner:\n      sigma1: 0.01\n",
        "params file {path}", "section 'kiro_plant' has no 'ros__parameters'",
    ),
    "empty-ros-parameters": extra_file(
        "/**:\n  ros__parameters:\n", "params file {path}",
        "'ros__parameters' of section '/**' must be a mapping",
    ),
    "ros-parameters-a-list": extra_file(
        "/**:\n  ros__parameters: [inner.sigma1, 0.01]\n", "params file {path}", "must be a mapping"
    ),
    "not-a-mapping": extra_file("- just\n- a list\n", "params file {path}", "expected a mapping"),
    "params-file-not-found": Bad(
        lambda tmp: load_config(extra_files=[tmp / "nowhere.yaml"]), ("params file not found", "nowhere.yaml")
    ),
    "missing-parameter": Bad(
        lambda _tmp: _without("tank.T_u_j"),
        ("parameter 'tank.T_u_j' is missing", BY_NAME["tank.T_u_j"].description),
    ),
    "override-without-equals": Bad(
        lambda _tmp: parse_override("inner.K1"), ("override 'inner.K1' is not of the form name=value",)
    ),
    "override-bad-yaml": Bad(
        lambda _tmp: parse_override("inner.K1=[1, 2"), ("override 'inner.K1=[1, 2'", "not valid YAML")
    ),
}


@pytest.mark.parametrize("case", BAD.values(), ids=BAD.keys())
def test_bad_configuration_is_refused_with_name_and_allowed_range(case: Bad, tmp_path):
    with pytest.raises(ConfigError) as info:
        case.make(tmp_path)
    message = str(info.value)
    for fragment in case.expected:
        fragment = fragment.replace("{path}", str(tmp_path / "extra.yaml"))
        assert fragment in message, f"{fragment!r} not in the error message {message!r}"


# --- overrides, YAML reading, round trip ------------------------------------------------------


def test_overrides_replace_values_and_are_revalidated():
    base = load_config()
    cfg = load_config(overrides={"inner.K1": [50, 50, 50, 50, 50, 50], "tank.T_u_j": 20})
    assert cfg["inner.K1"] == (50.0,) * 6
    assert cfg["tank.T_u_j"] == 20.0 and type(cfg["tank.T_u_j"]) is float
    assert {n for n in cfg if cfg[n] != base[n]} == {"inner.K1", "tank.T_u_j"}
    assert cfg.sources[-1] == "overrides"
    again = base.with_overrides({"inner.K1": [50] * 6})
    assert again["inner.K1"] == (50.0,) * 6 and again["tank.T_u_j"] == base["tank.T_u_j"]
    with pytest.raises(ConfigError, match="'tank.T_l_j'"):
        base.with_overrides({"tank.T_u_j": 0.05})


def test_overrides_come_after_extra_files(tmp_path):
    extra = tmp_path / "extra.yaml"
    extra.write_text("/**:\n  ros__parameters:\n    inner:\n      sigma1: 0.01\n      sigma2: 0.02\n")
    cfg = load_config(extra_files=[extra], overrides={"inner.sigma1": 0.5})
    assert cfg["inner.sigma1"] == 0.5 and cfg["inner.sigma2"] == 0.02


def test_parse_override_reads_yaml_values():
    assert parse_override("inner.K1=[1,2,3,4,5,6]") == ("inner.K1", [1, 2, 3, 4, 5, 6])
    assert parse_override(" controller.variant = conventional") == ("controller.variant", "conventional")
    name, value = parse_override("hydraulics.bulk_modulus_pa=1.5e9")
    assert value == 1.5e9 and type(value) is float
    cfg = load_config(overrides=dict([parse_override("inner.K1=[1,2,3,4,5,6]")]))
    assert cfg["inner.K1"] == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)
    assert all(type(k) is float for k in cfg["inner.K1"])


@pytest.mark.parametrize("text", ["1.5e9", "1.5E9", "15e8", "+1.5e+9", "1.5e-13", "200.0e5"])
def test_scientific_notation_in_yaml_reads_as_float(text, tmp_path):
    """ROS 2 reads 1.5e9 as a double; PyYAML's YAML 1.1 resolver alone would read it as a string."""
    path = tmp_path / "p.yaml"
    path.write_text(f"/**:\n  ros__parameters:\n    x: {text}\n")
    value = read_params_file(path)["x"]
    assert type(value) is float and value == float(text)


def test_shipped_scientific_values_are_floats():
    cfg = load_config()
    names = ("hydraulics.bulk_modulus_pa", "hydraulics.supply_pressure_pa", "hydraulics.end_stop_stiffness")
    for name in names:
        assert type(cfg[name]) is float, name


def test_params_tree_round_trips_through_a_yaml_file(tmp_path):
    cfg = load_config(scenario="rippled_wall", overrides={"inner.K_cleak": [1e-24] * 6, "sensors.seed": 7})
    path = tmp_path / "effective.yaml"
    path.write_text(yaml.safe_dump(cfg.as_params_tree()))
    back = load_config(scenario=None, base=path)
    assert back == cfg
    assert {n: type(back[n]) for n in back} == {n: type(cfg[n]) for n in cfg}


# --- documentation of every parameter ---------------------------------------------------------


def test_every_schema_entry_has_a_description():
    assert len({p.name for p in SCHEMA}) == len(SCHEMA), "duplicate schema names"
    for p in SCHEMA:
        assert p.description.strip(), f"{p.name} has no description"


_KEY = re.compile(r"^(?P<indent>\s*)(?P<key>[A-Za-z_][A-Za-z0-9_]*):(?P<rest>.*)$")


def _split_comment(text: str) -> tuple[str, str]:
    """(value part, comment) of a line; the values in these files contain no quoted '#'."""
    value, _, comment = text.partition("#")
    return value.strip(), comment.strip()


def leaf_comments(text: str) -> dict[str, str]:
    """Dotted leaf name -> the comment documenting it.

    A leaf's comment is its end-of-line comment, else the comment block directly above it. A comment
    block also covers the uncommented leaves that follow it without a blank line in between (e.g. one
    block above ``mount_a_mm``, ``mount_b_mm``, ``mount_phi_deg``). A blank line, a section header or
    a leaf with its own end-of-line comment ends that run. Multi-line flow lists are one leaf.
    """
    out: dict[str, str] = {}
    stack: list[tuple[int, str]] = []  # (indent, key) of the open sections
    block: list[str] = []  # comment lines directly above the current line
    inherited = ""  # the block covering the current run of leaves
    open_brackets = 0
    for line in text.splitlines():
        if open_brackets > 0:  # continuation of a multi-line flow list
            value, _ = _split_comment(line)
            open_brackets += value.count("[") - value.count("]")
            continue
        stripped = line.strip()
        if not stripped:
            block, inherited = [], ""
            continue
        if stripped.startswith("#"):
            block.append(stripped.lstrip("#").strip())
            continue
        match = _KEY.match(line)
        if not match:  # e.g. '/**:'
            block, inherited = [], ""
            continue
        indent, key = len(match["indent"]), match["key"]
        while stack and stack[-1][0] >= indent:
            stack.pop()
        value, comment = _split_comment(match["rest"])
        if not value:  # a section header
            stack.append((indent, key))
            block, inherited = [], ""
            continue
        if block:
            inherited = " ".join(block)
        name = ".".join([k for _, k in stack if k != "ros__parameters"] + [key])
        out[name] = comment or inherited
        if comment:
            inherited = ""
        block = []
        open_brackets = value.count("[") - value.count("]")
    return out


def test_leaf_comment_parser_on_a_sample():
    sample = (
        "/**:\n  ros__parameters:\n    a:\n"
        "      x: 1   # paper, Table 1\n"
        "      # assumed: shared\n"
        "      y: [1,\n          2]\n"
        "      z: 3\n"
        "\n"
        "      w: 4\n"
        "      v: 5   # own\n"
        "      u: 6\n"
    )
    assert leaf_comments(sample) == {
        "a.x": "paper, Table 1", "a.y": "assumed: shared", "a.z": "assumed: shared", "a.w": "", "a.v": "own",
        "a.u": "",
    }


def test_every_parameter_in_kiro_yaml_says_where_it_comes_from():
    comments = leaf_comments(KIRO_YAML.read_text())
    cfg_names = set(read_params_file(KIRO_YAML))
    assert set(comments) == cfg_names, "the comment parser and the YAML loader disagree on the leaves"
    undocumented = {n: c for n, c in comments.items() if not re.search(r"paper|assumed", c, re.IGNORECASE)}
    assert not undocumented, f"parameters without a 'paper ...' or 'assumed: ...' comment: {undocumented}"
