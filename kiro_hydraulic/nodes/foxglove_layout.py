"""The Foxglove layout of the live view (config/foxglove/kiro_layout.json), built with ``foxglove.layouts``.

    python -m kiro_hydraulic.nodes.foxglove_layout > config/foxglove/kiro_layout.json

Panels: the paper's plots live (x vs desired and wall, y and z vs desired, F_x vs F_d, tank energy with
β and φ), the URDF from /robot_description driven by /joint_states in a 3D panel, and /diagnostics. Units
are the topics' own (SI: m, N, J). F_d is no topic: a layout script republishes F_x beside the desired
force of config/kiro.yaml (``task.force_desired_n``), so that plot shows both. test_foxglove.py checks
the file equals this output and that every path names a graph topic and field.
"""

from __future__ import annotations

import json

import foxglove.layouts as fl

from kiro_hydraulic import topics as T
from kiro_hydraulic.config import load_config

FORCE_SCRIPT_TOPIC = "/foxglove_script/force"
TANK = {name: i for i, name in enumerate(T.TANK_STATE_LABELS)}


def _series(value: str, label: str, color: str, style: str = "solid") -> fl.PlotSeries:
    return fl.PlotSeries(value=value, label=label, color=color, line_style=style, timestamp_method="receiveTime")


def _plot(title: str, *series: fl.PlotSeries) -> fl.SplitItem:
    return fl.SplitItem(content=fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=list(series), show_legend=True, legend_display="top", is_synced=True)))


def _force_script(force_desired_n: float) -> str:
    return f"""// F_x of /wrench beside the desired force F_d (task.force_desired_n of config/kiro.yaml) [N]
import {{ Input }} from "./types.ts";

type Output = {{ F_x: number; F_d: number }};

export const inputs = ["/{T.WRENCH}"];
export const output = "{FORCE_SCRIPT_TOPIC}";

export default function script(event: Input<"/{T.WRENCH}">): Output {{
  return {{ F_x: event.message.wrench.force.x, F_d: {force_desired_n!r} }};
}}
"""


def layout() -> fl.Layout:
    f_d = float(load_config("step_wall")["task.force_desired_n"][0])
    pose, desired = f"/{T.EE_POSE}.pose.position", f"/{T.EE_POSE_DESIRED}.pose.position"
    tank = f"/{T.TANK_STATE}.data"
    plots = fl.SplitContainer(direction="column", items=[
        _plot("x [m]: tool, desired, wall", _series(f"{pose}.x", "x", "#d62728", "dashed"),
              _series(f"{desired}.x", "x desired", "#000000"),
              _series(f"/{T.WALL_POSITION}.data", "wall", "#7f7f7f", "dotted")),
        _plot("y [m]: tool, desired", _series(f"{pose}.y", "y", "#d62728", "dashed"),
              _series(f"{desired}.y", "y desired", "#000000")),
        _plot("z [m]: tool, desired", _series(f"{pose}.z", "z", "#d62728", "dashed"),
              _series(f"{desired}.z", "z desired", "#000000")),
        _plot("contact force [N]: F_x, F_d", _series(f"{FORCE_SCRIPT_TOPIC}.F_x", "F_x", "#d62728", "dashed"),
              _series(f"{FORCE_SCRIPT_TOPIC}.F_d", "F_d", "#000000")),
        _plot("tank energy T [J]", _series(f"{tank}[{TANK['energy_J']}]", "T", "#d62728")),
        _plot("switches: β (force loop on = 1), φ (shaping)", _series(f"{tank}[{TANK['beta']}]", "β", "#1f77b4"),
              _series(f"{tank}[{TANK['phi']}]", "φ", "#2ca02c", "dashed")),
    ])
    urdf = fl.BaseRendererUrdfTopicSettings(visible=True, control_mode="jointStates",
                                            joint_states_topic=f"/{T.JOINT_STATES}", label="KIRO arm")
    scene = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=2, content=fl.ThreeDeePanel(
            title="KIRO arm (URDF, joint_states)",
            config=fl.ThreeDeeConfig(fixed_frame=T.BASE_FRAME, topics={f"/{T.ROBOT_DESCRIPTION}": urdf}))),
        fl.SplitItem(proportion=1, content=fl.DiagnosticsSummaryPanel(title="/diagnostics")),
    ])
    return fl.Layout(
        content=fl.SplitContainer(direction="row", items=[fl.SplitItem(proportion=3, content=plots),
                                                          fl.SplitItem(proportion=2, content=scene)]),
        user_scripts={"force": fl.UserScript(name="F_x and F_d", source_code=_force_script(f_d))},
    )


def layout_json() -> str:
    """The layout file's text (indented JSON, so that a diff of the file is readable)."""
    return json.dumps(json.loads(layout().to_json()), indent=1, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    print(layout_json(), end="")
