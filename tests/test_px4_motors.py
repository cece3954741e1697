"""Per-motor divergence: each ESC's speed per command against its peers' (flightlab.analysis.px4_motors)."""
from __future__ import annotations

import numpy as np
import pytest

from flightlab.analysis.px4_log import LogView
from flightlab.analysis.px4_motors import SPEED_LIMITS, motor_divergence
from flightlab.analysis.px4_replay import replay_px4
from flightlab.control.px4.params import Px4Parameters

T0 = 1_000_000


def _log(factor: float, motor: int = 1, from_s: float = 5.0, rpm_scale: float = 0.53) -> LogView:
    """Four ESCs reporting at 4 Hz over 10 s; ESC ``motor`` (0-based) turns ``factor`` times its
    peers' speed per command from ``from_s`` on."""
    n = 40
    t = T0 + np.arange(n) * 250_000
    s = (t - T0) * 1e-6
    esc = {"timestamp": t, "esc_count": np.full(n, 4)}
    for i in range(4):
        command = 4000 + 600 * np.sin(2 * s + i)
        speed = rpm_scale * command * np.where((i == motor) & (s >= from_s), factor, 1.0)
        esc[f"esc[{i}].esc_setpoint_raw"] = command.astype(np.uint16)
        esc[f"esc[{i}].esc_rpm"] = speed.astype(np.int32)
        esc[f"esc[{i}].esc_errorcount"] = np.where((i == motor) & (s >= from_s), 3, 0)
    topics = {"esc_status": [esc], "vehicle_land_detected": [{"timestamp": np.array([T0]), "landed": np.array([0])}]}
    return LogView("synthetic.ulg", topics, Px4Parameters({}), (1, 9, 0, 255), T0)


def test_a_motor_at_less_than_half_its_peers_thrust_is_found_with_its_time():
    # speed 0.6 of the peers' per command: 0.36 of their thrust, below the limit of one half
    result = motor_divergence(_log(0.6))
    assert result.diverged and result.worst_motor == 2 and result.onset_t == pytest.approx(5.0)
    assert result.worst_speed == pytest.approx(0.6, abs=0.01)
    assert result.findings == [f"motor 2 diverges from 5.0 s: relative speed {result.worst_speed:.2f} in 5 of 10 "
                               "windows; 3 ESC errors"]
    assert "diverges from 5.0 s" in result.text() and result.summary()["worst_motor"] == 2


def test_a_stopped_motor_is_found():
    # a motor that stops while commanded turns at 0 times its peers' speed: the most certain divergence
    result = motor_divergence(_log(0.0, motor=0, from_s=7.0))
    assert result.diverged and result.worst_motor == 1 and result.onset_t == pytest.approx(7.0)
    assert result.worst_speed == 0.0 and result.findings[0].startswith("motor 1 diverges from 7.0 s: relative speed 0.00")


def test_a_motor_within_the_thrust_factor_of_two_is_not_a_divergence():
    # speed 0.8 (thrust 0.64): still the worst motor, named, but within [1/sqrt 2, sqrt 2]
    result = motor_divergence(_log(0.8, motor=3))
    assert not result.diverged and not result.findings and result.onset_t is None
    assert result.worst_motor == 4 and SPEED_LIMITS[0] < result.worst_speed < SPEED_LIMITS[1]


def test_the_common_speed_per_command_cancels():
    # motors of another kind turn at another speed per command: relative speeds stay 1
    for scale in (0.2, 1.7):
        result = motor_divergence(_log(1.0, rpm_scale=scale))
        assert np.nanmax(np.abs(result.speed - 1.0)) < 0.01 and not result.diverged


def test_a_log_without_speed_feedback_says_so():
    log = _log(1.0)
    for i in range(4):
        log.topics["esc_status"][0][f"esc[{i}].esc_rpm"][:] = 0
    assert motor_divergence(log).note == "not compared: esc_rpm is zero in every report of the 4 motor ESCs " \
                                         "(no speed feedback)"
    del log.topics["esc_status"]
    assert motor_divergence(log).note == "not compared: esc_status (ESC feedback) not logged"


@pytest.mark.parametrize("log, motor, t, speed", [("motor_failure.ulg", 3, 21.0, 1.0894),
                                                   ("sample_px4_events.ulg", 3, 16.0, 1.0220)])
def test_real_logs_per_motor(real_logs, log, motor, t, speed):
    # motor_failure (v1.9, UAVCAN): the commands are the ESCs' own esc_setpoint_raw; the SITL log
    # (v1.15) maps its six ESC reports to the four motors by actuator_function
    result = replay_px4(real_logs / "ulog" / log).motors
    assert result.motors == 4 and result.labels == [1, 2, 3, 4]
    assert (result.worst_motor, result.worst_t) == (motor, t)
    assert result.worst_speed == pytest.approx(speed, abs=1e-4)
    assert not result.diverged and not result.findings
