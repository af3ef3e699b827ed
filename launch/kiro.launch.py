"""ros2 launch kiro_hydraulic kiro.launch.py [mode:=lockstep|realtime] [scenario:=step_wall] [controller:=tank]
[bag:=run.mcap] [params_file:=<share>/config/kiro.yaml] [transport:=shm|udp]

The node graph `kiro run` starts, for a ROS 2 Jazzy install: the same nodes, executables and
parameters (kiro_hydraulic/graph.py is the one list both use). Each node reads ``params_file`` and
the run's overrides (scenario, controller variant, clock mode; with ``bag``: the kiro_recorder, which
every node waits for before the first step; with ``transport``: the DDS transport of ``kiro run
--transport``, else the shell's). The run ends when the plant has stepped
``scenario.duration_s`` of sim time; then, as in kiro run, the other graph nodes get SIGINT and, once
they have exited, the launch ends (the recorder closes the bag); ``kiro summary <bag>`` gives the figures.

:func:`graph_processes` needs neither ``launch`` nor ``launch_ros``, so the node list can be checked
without a ROS install (test/test_launch.py).
"""

from __future__ import annotations

from kiro_hydraulic import graph
from kiro_hydraulic.launcher.domain import TRANSPORTS, transport_env

ARGUMENTS = {
    "mode": ("lockstep", "clock of the graph: lockstep (sim time, the plant waits for each command) or realtime"),
    "scenario": ("step_wall", "scenario: step_wall, rippled_wall or friction (config/scenarios/)"),
    "controller": ("tank", "controller variant: tank or conventional"),
    "bag": ("", "record the run to this MCAP bag with kiro_recorder (empty: no recorder)"),
    "params_file": ("", "params file of every node (empty: the package's config/kiro.yaml)"),
    "transport": ("", f"DDS transport, one of {', '.join(TRANSPORTS)} as in kiro run --transport: shm (shared "
                  "memory + UDP on 127.0.0.1), udp (UDPv4 on 127.0.0.1 only, for restarting crashed nodes); "
                  "empty: the shell's ROS_AUTOMATIC_DISCOVERY_RANGE and Fast DDS settings"),
}


def graph_processes(mode: str, scenario: str, controller: str, bag: str, params_file: str,
                    transport: str = "") -> list[dict]:
    """One dict per node process: ``name``, ``executable``, ``parameters`` (params file, then overrides),
    ``env`` (the variables of ``transport``, none for ""; ConfigError for one that would not take effect)."""
    recorded = bool(bag)
    shared = graph.run_overrides(scenario, controller, mode, recorded)
    env = transport_env(transport) if transport else {}
    return [{"name": s.name, "executable": s.executable,
             "parameters": [params_file, {**shared, **graph.node_parameters(s, bag or None)}], "env": dict(env)}
            for s in graph.graph_nodes(recorded)]


def _nodes(context):
    import os
    import signal

    from ament_index_python.packages import get_package_share_directory
    from launch.actions import EmitEvent, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch.events.matchers import matches_action
    from launch.events.process import SignalProcess
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    params_file = value["params_file"] or os.path.join(get_package_share_directory(graph.PACKAGE), "config",
                                                      "kiro.yaml")
    if value["bag"]:
        value["bag"] = os.path.abspath(value["bag"])
    nodes = {p["name"]: Node(package=graph.PACKAGE, executable=p["executable"], name=p["name"], output="screen",
                             parameters=p["parameters"], additional_env=p["env"], sigterm_timeout="15")
             for p in graph_processes(value["mode"], value["scenario"], value["controller"], value["bag"],
                                      params_file, value["transport"])}
    # the run is over when the plant has stepped its duration; then, as kiro run does, SIGINT to the other
    # graph nodes first (they wait for the recorder to acknowledge their last samples), the end of the
    # launch (SIGINT to the recorder, which closes the bag) once they have exited
    peers = [n for name, n in nodes.items() if name not in ("kiro_plant", graph.RECORDER.name)]
    left = set(map(id, peers))

    def _peer_exited(event, _context):
        left.discard(id(event.action))
        return [EmitEvent(event=Shutdown(reason="kiro_plant finished the run"))] if not left else []

    stop_peers = [EmitEvent(event=SignalProcess(signal_number=signal.SIGINT, process_matcher=matches_action(n)))
                  for n in peers]
    return [*nodes.values(), RegisterEventHandler(OnProcessExit(target_action=nodes["kiro_plant"], on_exit=stop_peers)),
            *[RegisterEventHandler(OnProcessExit(target_action=n, on_exit=_peer_exited)) for n in peers]]


def generate_launch_description():
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    return LaunchDescription([DeclareLaunchArgument(name, default_value=default, description=text)
                              for name, (default, text) in ARGUMENTS.items()] + [OpaqueFunction(function=_nodes)])
