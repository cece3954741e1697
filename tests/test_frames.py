"""Frame conversions: NED to the paper frame, quaternions to Euler angles."""
from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

import flightlab
from flightlab.control.controllers import _heading_errors
from flightlab.frames import euler_to_quaternion, quaternion_to_euler, wrap_angle


def test_known_quaternions():
    half = np.sqrt(0.5)
    # 90 deg yaw about down: nose to East
    assert_allclose(quaternion_to_euler(half, 0, 0, half), (0, 0, np.pi / 2), atol=1e-12)
    # 30 deg pitch, nose up
    s, c = np.sin(np.radians(15)), np.cos(np.radians(15))
    assert_allclose(quaternion_to_euler(c, 0, s, 0), (0, np.radians(30), 0), atol=1e-12)
    assert_allclose(quaternion_to_euler(c, s, 0, 0), (np.radians(30), 0, 0), atol=1e-12)


@pytest.mark.parametrize("angles", [(0.1, -0.2, 0.3), (-0.7, 0.5, -2.9), (0.0, 0.0, 3.1)])
def test_euler_round_trip(angles):
    assert_allclose(quaternion_to_euler(*euler_to_quaternion(*angles)), angles, atol=1e-12)


def test_wrap_and_heading():
    assert_allclose(wrap_angle([3 * np.pi / 2, -3 * np.pi / 2]), [-np.pi / 2, np.pi / 2])
    state = np.zeros(12)
    state[1], state[8] = 1.0, np.pi / 2  # 1 m East of the reference, facing East
    fwd, right = _heading_errors(state, np.zeros(12), True)[:2]
    assert_allclose((fwd, right), (1.0, 0.0), atol=1e-12)


def test_climb_reads_as_z_up(real_logs):
    # sample_px4_events climbs from 19 s to 22 s: NED z falls, paper z rises to about 2.2 m
    flight = flightlab.load(real_logs / "ulog" / "sample_px4_events.ulg")
    pos = flight.streams["position"]
    before = pos[(pos.t > 10) & (pos.t < 18)]["z"].mean()
    top = pos[(pos.t > 22) & (pos.t < 22.6)]["z"].mean()
    assert before == pytest.approx(0.04, abs=0.02)
    assert top > before + 2.0
    climbing = pos[(pos.t > 19.5) & (pos.t < 21.5)]
    assert (climbing["vz"] > 0.3).all()

