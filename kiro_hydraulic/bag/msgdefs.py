"""Complete ``ros2msg`` message definitions, as rosbag2's MCAP storage plugin stores them.

A complete definition is the top-level ``.msg`` text followed, for every type it depends on
(recursively, each type once, depth first, dependencies of one type in sorted order), by a line of
80 ``=``, a line ``MSG: pkg/Type`` and that type's ``.msg`` text. The ``.msg`` files are read
verbatim (comments included) from the ``share/<pkg>/msg/`` directories of the installed ROS
packages, found through ``AMENT_PREFIX_PATH``, ``sys.prefix`` and the install prefix of
``rclpy`` / ``ament_index_python``. This mirrors ``rosbag2_cpp::LocalMessageDefinitionSource``.
"""

import importlib.util
import os
import re
import sys
from functools import cache
from pathlib import Path

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
FLOAT64 = "std_msgs/msg/Float64"
BOOL = "std_msgs/msg/Bool"
STRING = "std_msgs/msg/String"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK = "rosgraph_msgs/msg/Clock"
PARAMETER_EVENT = "rcl_interfaces/msg/ParameterEvent"

SCHEMA_NAMES = (
    JOINT_STATE, WRENCH_STAMPED, POSE_STAMPED, FLOAT64_MULTI_ARRAY, FLOAT64, BOOL, STRING, DIAGNOSTIC_ARRAY, CLOCK,
    PARAMETER_EVENT,
)
"""The schema names (``pkg/msg/Type``) of every message type kiro_hydraulic records."""

SEPARATOR = "=" * 80 + "\n"

# A field type at the start of a line ("pkg/Type" in "pkg/Type[] field"); same rule as rosbag2.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
    "int64", "uint64", "string", "wstring",
})


@cache
def install_prefixes() -> tuple[Path, ...]:
    """Candidate install prefixes (directories holding ``share/``), most specific first."""
    candidates = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    candidates.append(Path(sys.prefix))
    for module in ("rclpy", "ament_index_python"):
        spec = importlib.util.find_spec(module)
        if spec is not None and spec.origin:
            candidates.extend(Path(spec.origin).resolve().parents)
    unique = dict.fromkeys(p for p in candidates if (p / "share").is_dir())
    return tuple(unique)


def msg_path(package: str, type_name: str) -> Path:
    """Path of the installed ``<package>/msg/<type_name>.msg`` file.

    Raises:
        FileNotFoundError: no install prefix has that file.
    """
    for prefix in install_prefixes():
        path = prefix / "share" / package / "msg" / f"{type_name}.msg"
        if path.is_file():
            return path
    searched = ", ".join(str(p) for p in install_prefixes()) or "(none)"
    raise FileNotFoundError(f"no {package}/msg/{type_name}.msg under any install prefix: {searched}")


def _split(name: str) -> tuple[str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (``pkg``, ``Type``)."""
    parts = name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise ValueError(f"not a message type name: {name!r}")


@cache
def _msg_text(package: str, type_name: str) -> str:
    return msg_path(package, type_name).read_bytes().decode("utf-8")


def _dependencies(text: str, package: str) -> list[str]:
    """Sorted ``pkg/Type`` names of the non-primitive field types in one ``.msg`` text."""
    deps = set()
    for field_type in _FIELD_TYPE.findall(text):
        if field_type not in _PRIMITIVES:
            deps.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(deps)


@cache
def definition(schema_name: str) -> str:
    """The complete ``ros2msg`` definition of ``schema_name`` (``pkg/msg/Type``)."""
    seen: set[str] = set()

    def expand(package: str, type_name: str) -> str:
        text = _msg_text(package, type_name)
        for dep in _dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                text += "\n" + SEPARATOR + f"MSG: {dep}\n" + expand(*_split(dep))
        return text

    return expand(*_split(schema_name))
