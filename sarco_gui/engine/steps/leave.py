"""Leaving: r back to the retracted position, then θ and ψ home."""

from __future__ import annotations

from sarco_gui.engine.context import StepContext
from sarco_gui.engine.steps import Step
from sarco_gui.records import State

__all__ = ["ReturnHome", "Retract"]


class Retract(Step):
    state = State.RETRACT
    typical_s = 10.0

    def run(self, ctx: StepContext) -> str:
        ctx.control.retract()
        return "retracted"


class ReturnHome(Step):
    state = State.RETURN_HOME
    typical_s = 2.5

    def run(self, ctx: StepContext) -> str:
        ctx.devs.motion.move(theta=0.0, psi=0.0)
        ctx.control.wait_motion(60, "returning home", 0.99)
        return "scan complete"
