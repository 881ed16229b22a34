"""The steps a procedure is made of (bluesky's plans and checkpoints).

A :class:`Step` runs in one engine state and has one rule for pauses: a step that is a
*checkpoint* is run again from its start after a pause; a pause in a step that is not (the
sweep) rewinds to the last checkpoint before it (the approach), and the sweep then resumes from
the θ it last recorded. The engine alone owns the state machine, pause, abort, e-stop and every
exit; a step sees only its :class:`~sarco_gui.engine.context.StepContext`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from sarco_gui.records import State

if TYPE_CHECKING:  # pragma: no cover
    from sarco_gui.engine.context import StepContext

__all__ = ["Step"]


class Step:
    """One step of a procedure.

    Subclasses set ``state`` and implement :meth:`run`, which returns what it achieved (the
    reason recorded with the next state change) and may raise
    :class:`~sarco_gui.engine.stops.Stopped` or, in a ``pausable`` step,
    :class:`~sarco_gui.engine.stops.PauseRequested` (through ``ctx.check()``).
    """

    state: ClassVar[State]
    pausable: ClassVar[bool] = False  # a pause may interrupt it (else it is refused: a warning)
    checkpoint: ClassVar[bool] = True  # after a pause: run again (else: from the last checkpoint)
    typical_s: ClassVar[float] = 0.0  # device seconds it usually takes (measured on the twin)

    def expected_s(self, cfg, data) -> float:
        """How long this step should take (device time) with configuration ``cfg`` and the run's
        ``data`` so far (a :class:`~sarco_gui.engine.context.RunData`): the time left shown
        from Start is the sum over the steps to come."""
        return self.typical_s

    def run(self, ctx: StepContext) -> str:  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return type(self).__name__
