"""Mixer, PX4 motor order, thrust curve and PWM."""
from __future__ import annotations

import numpy as np
import pytest

from flightlab.vehicle import (Vehicle, allocate, channel_percent, command_to_thrust, motor_pwm,
                               pwm_to_thrust, thrust_to_command)

V = Vehicle()


def _alloc(thrust, roll, pitch, yaw):
    out = np.empty(4)
    allocate(thrust, roll, pitch, yaw, V.lever, V.yaw_per_newton, V.thrust_max, out)
    return out


def test_mixer_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(200):
        wrench = np.array([rng.uniform(8, 25), *rng.uniform(-0.3, 0.3, 2), rng.uniform(-0.03, 0.03)])
        np.testing.assert_allclose(V.mixer() @ _alloc(*wrench), wrench, atol=1e-12)


def test_px4_motor_order():
    hover = V.mass * 9.80665
    roll = _alloc(hover, 0.2, 0, 0)   # roll right: left motors (2 rear-left, 3 front-left) push harder
    assert roll[1] > roll[0] and roll[2] > roll[3]
    pitch = _alloc(hover, 0, 0.2, 0)  # nose up: front motors 1 and 3
    assert pitch[0] > pitch[1] and pitch[2] > pitch[3]
    yaw = _alloc(hover, 0, 0, 0.02)   # positive yaw: CCW motors 1 and 2
    assert yaw[0] > yaw[2] and yaw[1] > yaw[3]


def test_saturation_keeps_roll_and_pitch():
    out = _alloc(38.0, 1.5, 0.0, 0.1)  # near full thrust with a large roll demand
    wrench = V.mixer() @ out
    assert np.all((out >= 0) & (out <= V.thrust_max))
    assert wrench[1] == pytest.approx(1.5)   # roll kept exactly
    assert wrench[0] < 38.0                  # collective gave way
    assert abs(wrench[3]) < 0.1              # yaw is the first to go


@pytest.mark.parametrize("fac", [0.0, 0.25, 0.5, 1.0])
def test_thrust_curve_inverse(fac):
    r = np.linspace(0, 1, 101)
    x = thrust_to_command(r, fac)
    np.testing.assert_allclose(command_to_thrust(x, fac), r, atol=1e-12)
    if fac > 0:  # the PX4 formula
        np.testing.assert_allclose(x, (-(1 - fac) + np.sqrt((1 - fac) ** 2 + 4 * fac * r)) / (2 * fac))


def test_hover_pwm():
    assert motor_pwm(V.hover_thrust, V) == pytest.approx(1318.7, abs=0.1)       # 31.9 % linear
    curved = Vehicle(thr_mdl_fac=0.25)
    assert motor_pwm(curved.hover_thrust, curved) == pytest.approx(1377.5, abs=0.1)
    np.testing.assert_allclose(pwm_to_thrust(motor_pwm([0, 3, 10], V), V), [0, 3, 10])


def test_fig7_channel_percent():
    pct = channel_percent(V.mass * 9.80665, 0.0, 3.89, -0.16, V)
    assert pct["altitude"] == pytest.approx(31.9, abs=0.1)
    assert pct["pitch"] == pytest.approx(100.0, abs=0.1) and pct["roll"] == 0.0
    assert pct["yaw"] == pytest.approx(-49.2, abs=0.5)
