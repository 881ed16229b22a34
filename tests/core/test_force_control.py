import pytest

from sarco_gui.core.force_control import ForceGains, RadialForceController


def test_sign_convention_more_force_needed_means_r_down():
    c = RadialForceController(2.5)
    assert c.update(0.0, 0.01) < 0  # no contact yet: press in (r decreases)
    c.reset()
    assert c.update(5.0, 0.01) > 0  # too hard: back off


def test_output_is_limited_in_size_and_rate():
    g = ForceGains()
    c = RadialForceController(2.5, g)
    outs = [c.update(0.0, 0.01) for _ in range(500)]
    assert min(outs) >= -g.v_max_mm_s - 1e-12
    steps = [abs(b - a) for a, b in zip(outs, outs[1:], strict=False)]
    assert max(steps) <= g.a_max_mm_s2 * 0.01 + 1e-12


def test_anti_windup_recovers_quickly_after_saturation():
    c = RadialForceController(2.5)
    for _ in range(2000):  # 20 s saturated far from the set point
        c.update(0.0, 0.01)
    assert abs(c.integral) <= c.gains.integral_limit_mm_s
    # once at the set point, the output returns near zero fast (no wound-up integral)
    for _ in range(100):
        out = c.update(2.5, 0.01)
    assert abs(out) < 2.0


def test_closed_loop_on_a_stiffness_settles_at_the_set_point():
    c = RadialForceController(2.5)
    delta, k = 0.0, 0.6
    for _ in range(3000):  # 30 s of a simple plant: F = k δ^1.5, δ̇ = −v_r
        f = k * max(delta, 0.0) ** 1.5
        v = c.update(f, 0.01)
        delta -= v * 0.01
    assert k * delta**1.5 == pytest.approx(2.5, abs=0.01)
