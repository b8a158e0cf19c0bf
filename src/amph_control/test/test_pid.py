"""The shared PID: gains, clamping, anti-windup, derivative on measurement, bad input."""

import math

from amph_control.pid import PID
import pytest


def simulate(pid, setpoint, seconds, dt=0.001, gain=20.0, tau=0.05, load=0.0):
    """Position of a first-order velocity plant (a gear motor) under `pid`; returns the trace."""
    angle = speed = 0.0
    trace = []
    for _ in range(int(seconds / dt)):
        duty = pid.update(setpoint, angle, dt)
        speed += ((duty - load) * gain - speed) * dt / tau
        angle += speed * dt
        trace.append(angle)
    return trace


def test_proportional_output_and_clamp():
    pid = PID(0.5, output_limit=1.0)
    assert pid.update(1.0, 0.0, 0.01) == pytest.approx(0.5)
    assert pid.update(10.0, 0.0, 0.01) == 1.0
    assert pid.update(-10.0, 0.0, 0.01) == -1.0
    assert pid.last_output == -1.0


def test_integral_removes_the_steady_error_under_load():
    p_only = simulate(PID(1.0), 1.0, 3.0, load=0.2)
    with_i = simulate(PID(1.0, ki=2.0, integral_limit=1.0), 1.0, 3.0, load=0.2)
    assert abs(1.0 - p_only[-1]) > 0.1                 # P alone sags under the load
    assert abs(1.0 - with_i[-1]) < 0.01


def test_anti_windup_limits_overshoot_after_saturation():
    pid = PID(2.0, ki=5.0, kd=0.02)
    trace = simulate(pid, 6.0, 3.0)                     # saturated for a long ramp-up
    overshoot = max(trace) - 6.0
    assert overshoot < 0.3
    assert abs(pid.integral) < 0.5                      # did not wind up over the rise
    assert trace[-1] == pytest.approx(6.0, abs=0.02)


def test_integral_limit_bounds_the_integral():
    pid = PID(0.0, ki=1.0, output_limit=100.0, integral_limit=0.25)
    for _ in range(100):
        pid.update(1.0, 0.0, 0.01)
    assert pid.integral == pytest.approx(0.25)


def test_derivative_acts_on_the_measurement_not_the_setpoint():
    pid = PID(0.0, kd=1.0, output_limit=100.0)
    pid.update(0.0, 0.0, 0.01)
    assert pid.update(5.0, 0.0, 0.01) == 0.0          # setpoint step: no kick
    assert pid.update(5.0, 0.1, 0.01) == pytest.approx(-10.0)   # moving up damps


def test_derivative_filter_smooths_the_kick():
    raw = PID(0.0, kd=1.0, output_limit=100.0)
    filtered = PID(0.0, kd=1.0, output_limit=100.0, derivative_filter_s=0.04)
    for pid in (raw, filtered):
        pid.update(0.0, 0.0, 0.01)
    assert abs(filtered.update(0.0, 0.1, 0.01)) < abs(raw.update(0.0, 0.1, 0.01)) / 3


def test_reset_forgets_history():
    pid = PID(1.0, ki=1.0, kd=1.0)
    for _ in range(10):
        pid.update(1.0, 0.0, 0.01)
    pid.reset()
    assert pid.integral == 0.0 and pid.last_output == 0.0
    assert pid.update(1.0, 0.5, 0.01) == pytest.approx(0.5 + 0.005)


@pytest.mark.parametrize('args', [(math.nan, 0.0, 0.01), (0.0, math.inf, 0.01),
                                  (1.0, 0.0, 0.0), (1.0, 0.0, -0.01), (1.0, 0.0, math.nan)])
def test_bad_input_raises_and_keeps_state(args):
    pid = PID(1.0, ki=1.0)
    pid.update(1.0, 0.0, 0.01)
    integral = pid.integral
    with pytest.raises(ValueError):
        pid.update(*args)
    assert pid.integral == integral


@pytest.mark.parametrize('kwargs', [dict(kp=-1.0), dict(kp=math.nan), dict(kp=1.0, ki=-1.0),
                                    dict(kp=1.0, output_limit=0.0)])
def test_bad_gains_are_refused(kwargs):
    with pytest.raises(ValueError):
        PID(**kwargs)
