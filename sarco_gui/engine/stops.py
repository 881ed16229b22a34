"""The two ways a step is interrupted (see :mod:`context`)."""

from __future__ import annotations

from sarco_gui.records import FaultKind, Outcome

__all__ = ["PauseRequested", "Stopped"]


class Stopped(Exception):  # noqa: N818 - a way out of the run, not an error of the code
    """Ends the run: the engine retracts, records the outcome and closes the session."""

    def __init__(self, outcome: Outcome, kind: FaultKind, message: str,
                 device: str | None = None) -> None:
        super().__init__(message)
        self.outcome, self.kind, self.message, self.device = outcome, kind, message, device


class PauseRequested(Exception):  # noqa: N818
    """A pause has come due in a pausable step (the operator's, or the step's own reason)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason
