"""A node's log lines without rclpy's per-line caller search.

rclpy's ``RcutilsLogger.log`` finds its caller on every line with ``inspect.getframeinfo`` and
``os.path.realpath`` over the frames and modules (``inspect.getmodule`` scans all ~900 modules a
node has loaded): about 4 ms of CPU per line here, 40 ms under a profiler. At real-time priority
that is a 4 ms stall of a 1 kHz loop for every fault, watchdog or counter line. :class:`NodeLog`
hands the same line to the same rcutils call (console, log file and /rosout alike), with the caller
taken from ``sys._getframe``: 0.025 ms. No filters (throttle, once): the nodes throttle their
reports themselves (runtime/inputs.py).
"""

from __future__ import annotations

import sys

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.logging import LoggingSeverity


class NodeLog:
    """``info``/``warning``/``error`` of ``node``'s logger (its name and level)."""

    def __init__(self, node):
        self.logger = node.get_logger()
        self.name = self.logger.name

    def _log(self, severity: LoggingSeverity, message: str) -> None:
        if not self.logger.is_enabled_for(severity):
            return
        caller = sys._getframe(2)
        code = caller.f_code
        _rclpy.rclpy_logging_rcutils_log(severity, self.name, str(message), code.co_name, code.co_filename,
                                         caller.f_lineno)

    def info(self, message: str) -> None:
        self._log(LoggingSeverity.INFO, message)

    def warning(self, message: str) -> None:
        self._log(LoggingSeverity.WARN, message)

    def error(self, message: str) -> None:
        self._log(LoggingSeverity.ERROR, message)
