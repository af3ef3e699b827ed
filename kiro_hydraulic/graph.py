"""The node graph as one list: which nodes, which executables, which parameters.

`kiro run` (cli/run.py) and the launch file (launch/kiro.launch.py) both build their processes from
:func:`graph_nodes`, so the two start the same graph. No rclpy here: the launch file imports it.

Every node reads the same parameters (the schema of :mod:`kiro_hydraulic.config`): a params file
(config/kiro.yaml, or the effective config `kiro run` writes) plus :func:`run_overrides`; the
recorder reads them too (its run metadata: scenario, controller, ...) and adds ``bag_path``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

PACKAGE = "kiro_hydraulic"


@dataclass(frozen=True)
class NodeSpec:
    """One node process: its node name, the executable installed under ``lib/kiro_hydraulic/``, the module
    ``python -m`` runs (the same entry point) and its real-time role (``rt.priority_<role>``,
    ``rt.cpu_<role>``; None: no real-time settings)."""

    name: str
    executable: str
    module: str
    rt_role: str | None = None


def _spec(short: str, rt_role: str | None = None) -> NodeSpec:
    return NodeSpec(f"kiro_{short}", f"kiro_{short}", f"kiro_hydraulic.nodes.{short}_node", rt_role)


RECORDER = _spec("recorder")
GRAPH = (_spec("impedance", "outer"), _spec("controller", "inner"), _spec("estimator", "inner"), _spec("plant", "io"))
"""The four graph nodes in start order: the plant last (it steps once the others said they are ready). The estimator
has the inner loop's real-time role: the controller's law waits on its joint_states_estimated every period, so a
lower priority for it than for the controller would be a priority inversion."""
PLANT = "kiro_plant"
_CREATED = tuple(s.name for s in reversed(GRAPH))  # a container creates its nodes plant first

CONTAINER_MODULE = "kiro_hydraulic.nodes.container"
"""``kiro_container``: several graph nodes in one process (one thread, one wait set)."""

LAYOUTS: dict[str, dict[str, tuple[str, ...]]] = {
    "per-node": {s.name: (s.name,) for s in GRAPH},
    "split": {"kiro_control": tuple(n for n in _CREATED if n != PLANT), PLANT: (PLANT,)},
    "single": {"kiro_graph": _CREATED},
}
"""Process name -> the graph nodes it hosts (several: a kiro_container, which creates them in this order), the
processes started in this order; the recorder is always a process of its own. per-node: one process per node
(the default, and what the launch file starts); split: robot I/O (the plant) | controller PC (every other node);
single: the whole graph in one process (docs/architecture.md, "Process layouts"). All three follow from
:data:`GRAPH`."""
LAYOUT = "per-node"
"""The default layout."""


READERS_WAIT_S = 5.0
"""[s] The longest a stopping node waits for its readers' acknowledgements (``NodeAdapter.wait_for_readers``)."""
EXIT_MARGIN_S = 15.0
"""[s] Teardown time allowed beyond the nodes' waits for their readers (rclpy and DDS shutdown)."""


def exit_deadline_s(n_nodes: int) -> float:
    """[s] From the end of the loops to the exit of a process hosting ``n_nodes`` graph nodes at most: each node's
    wait for its readers' acknowledgements (:data:`READERS_WAIT_S` at most) plus :data:`EXIT_MARGIN_S`. Everything a
    run leaves (the final statuses, acknowledged) is out before; past it the process prints where it hangs and exits
    1 (nodes/process.py), and kiro run's SIGINT grace covers it (launcher/processes.py)."""
    return READERS_WAIT_S * n_nodes + EXIT_MARGIN_S


def graph_nodes(recorded: bool) -> tuple[NodeSpec, ...]:
    """The processes of one run: the recorder first (when recorded), then :data:`GRAPH`."""
    return ((RECORDER,) if recorded else ()) + GRAPH


EXECUTABLES: dict[str, str] = {
    "kiro": "kiro_hydraulic.cli.main:main",
    **{s.executable: f"{s.module}:main" for s in graph_nodes(recorded=True)},
    "kiro_container": f"{CONTAINER_MODULE}:main",
    "kiro_foxglove": "kiro_hydraulic.nodes.foxglove_node:main",
}
"""Every executable the package installs (``lib/kiro_hydraulic/``, for ``ros2 run``) -> ``module:function``:
setup.py makes the console scripts and the pip launchers from it, so a new node is an entry in :data:`GRAPH`."""


def run_overrides(scenario: str | None, controller: str, mode: str, recorded: bool,
                  overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The schema parameters of one run on top of the params file: scenario (None: the file's),
    controller variant, clock mode, and the recorder as an
    extra subscriber every publisher waits for
    before the run starts (so the bag has every message from period 0 on)."""
    out = {**(overrides or {}), "controller.variant": controller, "graph.mode": mode}
    if scenario is not None:
        out["scenario.name"] = scenario
    if recorded:
        out["graph.extra_subscribers"] = int(out.get("graph.extra_subscribers", 0)) + 1
    return out


def node_parameters(spec: NodeSpec, bag: str | None) -> dict[str, Any]:
    """Parameters of ``spec`` besides the shared ones: the recorder's ``bag_path``, and sim time for its
    log times (the graph nodes run on /clock by themselves)."""
    return {"bag_path": bag, "use_sim_time": True} if spec == RECORDER and bag else {}
