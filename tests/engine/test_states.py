import pytest

from sarco_gui.engine.states import (
    TERMINAL,
    TRANSITIONS,
    IllegalTransition,
    State,
    check_transition,
)


def test_happy_path_is_legal():
    path = [State.IDLE, State.CONNECTING, State.HOMING, State.MOVE_TO_SCAN_PLANE,
            State.CALIBRATE_FORCE, State.CAPTURE,
            State.FIT, State.PLAN, State.APPROACH, State.SWEEP, State.RETRACT, State.RETURN_HOME,
            State.DONE]
    for a, b in zip(path, path[1:], strict=False):
        check_transition(a, b)


def test_illegal_transitions_raise():
    with pytest.raises(IllegalTransition, match="Idle → Sweep"):
        check_transition(State.IDLE, State.SWEEP)
    with pytest.raises(IllegalTransition):
        check_transition(State.FIT, State.SWEEP)  # never contact without a plan
    with pytest.raises(IllegalTransition):
        check_transition(State.DONE, State.CONNECTING)


def test_every_state_is_in_the_table_and_terminals_are_final():
    assert set(TRANSITIONS) == set(State)
    for s in TERMINAL:
        assert TRANSITIONS[s] == set()
    # from every state that can move the probe, safety states are reachable
    for s in (State.HOMING, State.CAPTURE, State.APPROACH, State.SWEEP, State.PAUSED):
        assert {State.FAULT, State.EMERGENCY_STOP} <= TRANSITIONS[s]
    # nothing goes from Fit or Plan into contact except through Approach
    assert State.SWEEP not in TRANSITIONS[State.PLAN]


def test_the_vocabulary_reads_as_the_strings_sessions_hold():
    from sarco_gui.records import Outcome

    assert State.SWEEP == "Sweep" and f"{State.PAUSED}" == "Paused"
    assert [o.exit_status for o in Outcome] == [0, 3, 4, 4]
