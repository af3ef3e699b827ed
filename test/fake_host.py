"""What a fake node host of the runtime's input handling shares (test_controller_inputs.py,
test_impedance_inputs.py): a silent log, sim time far ahead, and every status it is given kept as
``(level, name, message)`` in ``statuses``, from the guard's reports and the host's own alike."""

from __future__ import annotations


class FakeReporter:
    """A ``Reporter`` (runtime/inputs.py) and ``report_status`` target that keeps what it is told."""

    class _Log:
        def error(self, _m):
            pass

        warning = info = error

    def __init__(self):
        self.log = self._Log()
        self.statuses: list[tuple[int, str, str]] = []

    def clock_ns(self) -> int:
        return 10**12  # sim time far ahead: no stamp is ever ahead of it

    def publish_diag(self, statuses) -> None:
        self.statuses += [(st[0], st[1], st[2]) for st in statuses]

    def report_status(self, level, name, message, values) -> None:
        self.statuses.append((level, name, message))
