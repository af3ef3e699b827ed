"""kiro_container: several of the graph's nodes in one process, like a ROS 2 component container.

    kiro_container kiro_estimator kiro_controller kiro_impedance --ros-args --params-file kiro.yaml
    ros2 run kiro_hydraulic kiro_container kiro_plant kiro_estimator --ros-args -p use_sim_time:=true

Each node stays the rclpy node it is in its own process (its name, parameters, topics and
/diagnostics); what the process shares is one wait set over all their subscriptions and services
(nodes/waitloop.py :class:`LoopGroup`: one thread, no executor per node), the middleware participant
(a message between two of its nodes is delivered in-process) and one real-time setting (the highest
priority of its nodes, kiro_hydraulic/rt.py). With kiro_plant among them, the plant's stepping loop drives the
wait set; otherwise one loop serves all. The process ends when the plant's run ends, or on SIGINT /
SIGTERM (every node then stops as it would alone).
"""

from __future__ import annotations

import importlib
import sys

from kiro_hydraulic.nodes.adapter import NodeAdapter
from kiro_hydraulic.nodes.join import GRAPH_NODES
from kiro_hydraulic.nodes.process import run_nodes


def node_class(name: str) -> type[NodeAdapter]:
    """The NodeAdapter class of the graph node ``name`` (module ``kiro_hydraulic.nodes.<short name>_node``)."""
    module = importlib.import_module(f"kiro_hydraulic.nodes.{name.removeprefix('kiro_')}_node")
    return next(c for c in vars(module).values()
                if isinstance(c, type) and issubclass(c, NodeAdapter) and c.name == name)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    names = [a for a in argv[1:cut] if a not in ("-h", "--help")]
    helping = len(names) < cut - 1
    bad = [n for n in names if n not in GRAPH_NODES]
    if bad or len(set(names)) != len(names) or not (names or helping):
        print(f"kiro_container: name each node once, from {', '.join(GRAPH_NODES)}"
              + (f" (not {', '.join(bad)})" if bad else ""), file=sys.stderr, flush=True)
        return 2
    if helping:
        print(f"usage: kiro_container NODE [NODE ...] [--ros-args ...]\n\n{__doc__}")
        return 0
    return run_nodes([node_class(n) for n in names], [argv[0], *argv[cut:]], "kiro_container", __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
