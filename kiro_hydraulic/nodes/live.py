"""Live tuning of a running node: ``ros2 param set`` (the SetParameters service) on its live parameters.

Which parameters are live is the schema's business (:data:`kiro_hydraulic.config.LIVE`); every other
one is declared read-only with the reason in its descriptor (nodes/params.py), and rclpy refuses it.
A request for live parameters is validated at once against the whole schema (the new values together
with the node's current configuration: ranges, lengths, relations such as T_l < T_u) and by the node's
own dry run (e.g. the re-armed tank must be inside its bounds); a refusal carries the schema's one-line
reason in ``SetParametersResult.reason``. An accepted request is held and applied by the node at its
next period boundary (:meth:`LiveParams.apply`), announced on /diagnostics as ``<node>: parameters``
with the sim time of that period (stamp and text), and logged; rclpy's /parameter_events carries the
change too. Both go into the bag, so a run with a live change is reproduced by
``kiro sim --param-at T:name=value`` (docs/decisions/0007-live-tuning.md).
"""

from __future__ import annotations

import json
from array import array
from collections.abc import Callable

from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter

from kiro_hydraulic.config import BY_NAME, Config, ConfigError, live_names, read_only_reason
from kiro_hydraulic.nodes.params import ROS_OWN, _value

STATUS = "parameters"


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _text(value) -> str:
    return json.dumps(list(value) if isinstance(value, tuple) else value)


class LiveParams:
    """The on-set-parameters callback and the pending change of one :class:`~kiro_hydraulic.nodes.adapter.NodeAdapter`.

    ``check(cfg)`` raises ValueError when the node could not take ``cfg`` now (a dry run).
    """

    def __init__(self, adapter, check: Callable[[Config], None]):
        self.gn = adapter
        self.check = check
        self.names = live_names(adapter.name)
        self.pending: Config | None = None
        self.changed: dict = {}
        self.applied: list[dict] = []  # {"sim_time_s", name: value ...} per applied change (timing line)
        adapter.node.add_pre_set_parameters_callback(self._as_declared)
        adapter.node.add_on_set_parameters_callback(self._on_set)

    def _as_declared(self, params: list[Parameter]) -> list[Parameter]:
        """``ros2 param set … "[1, 1, 1]"`` sends integers for a float parameter: make them doubles (as ``-p`` does)."""
        out = []
        for p in params:
            spec = BY_NAME.get(p.name)
            v = list(p.value) if isinstance(p.value, array) else p.value  # rclpy's integer arrays: array('q')
            if spec is not None and spec.kind is float and p.name in self.names:
                if _is_int(v):
                    p = Parameter(p.name, value=float(v))
                elif isinstance(v, list | tuple) and v and all(_is_int(x) for x in v):
                    p = Parameter(p.name, value=[float(x) for x in v])
            out.append(p)
        return out

    def _on_set(self, params) -> SetParametersResult:
        changes = {}
        for p in params:
            if p.name in ROS_OWN:
                continue
            if p.name not in self.names:  # rclpy refuses read-only ones first; this catches the rest
                return SetParametersResult(successful=False, reason=f"parameter '{p.name}' is read-only: "
                                           f"{read_only_reason(p.name, self.gn.name)}")
            changes[p.name] = _value(p.value)
        if not changes:
            return SetParametersResult(successful=True)
        try:
            cfg = (self.pending or self.gn.cfg).with_overrides(changes)
            self.check(cfg)
        except (ConfigError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.pending = cfg
        self.changed.update(changes)
        return SetParametersResult(successful=True)

    def apply(self, ns: int, take: Callable[[Config], None]) -> None:
        """At the boundary of period ``ns`` [sim ns]: hand a pending config to ``take`` and announce it."""
        if self.pending is None:
            return
        cfg, changed = self.pending, self.changed
        self.pending, self.changed = None, {}
        t = ns * 1e-9
        shown = ", ".join(f"{n} = {_text(v)}" for n, v in changed.items())
        values = [(n, _text(v)) for n, v in changed.items()] + [("sim_time_s", f"{t:.9f}")]
        try:
            take(cfg)
        except ValueError as err:  # the state moved since the dry run
            status = (2, f"{self.gn.name}: {STATUS}", f"not applied at sim time {t:.3f} s: {err}", "kiro", values)
            self.gn.log.error(status[2])
        else:
            self.gn.cfg = cfg
            self.applied.append({"sim_time_s": round(t, 9), **{n: _value(v) for n, v in changed.items()}})
            status = (0, f"{self.gn.name}: {STATUS}", f"applied at sim time {t:.3f} s: {shown}", "kiro", values)
            self.gn.log.info(status[2])
        self.gn.publish_diag([status])
