"""Integral action (``integral = "on"``): hover equilibrium and rejection of a constant disturbance
by the PD's velocity-loop integrators and BS+SMC's integral chains and integral sliding surface."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flightlab.control.controllers import Controller
from flightlab.control.gains import load_gains, parse_gains
from flightlab.errors import ConfigError
from flightlab.vehicle import GRAVITY, Vehicle

INTEGRAL = {"fair-pd": {"pd": {"ki_xy": 0.5, "ki_z": 0.5}},
            "fair-bs-smc": {"backstepping": {"ki": 0.3}, "sliding_mode": {"ki": 0.5}}}
DISTURBANCE = (0.5, -0.3, -0.8)   # constant accelerations x, y, z [m/s^2]


def _with_integral(name: str, on: bool):
    gains = load_gains(name)
    if not on:
        return gains
    sections = {s: dataclasses.replace(getattr(gains, s), **v) for s, v in INTEGRAL[name].items()}
    return dataclasses.replace(gains, integral="on", **sections)


def _hover_error(gains, disturbance, seconds: float) -> np.ndarray:
    """Position error [m] after ``seconds`` of hover at 2 m under constant accelerations
    ``disturbance``: the control law at 100 Hz on a rigid body (thrust along the body z axis,
    torques on decoupled axes) integrated by Euler at 1 kHz."""
    vehicle = Vehicle()
    ctrl = Controller(gains, vehicle, dt=0.01)
    state, ref = np.zeros(12), np.zeros(12)
    state[2] = ref[2] = 2.0
    d, inertia, h = np.asarray(disturbance, float), np.array([vehicle.ixx, vehicle.iyy, vehicle.izz]), 0.001
    for k in range(int(seconds * 100)):
        out = ctrl.step(0.01 * k, state, ref)
        torque = np.array([out.tau_roll, out.tau_pitch, out.tau_yaw])
        for _ in range(10):
            roll, pitch = state[6], state[7]
            lift = out.thrust / vehicle.mass
            acc = d + (-lift * np.sin(pitch) * np.cos(roll), lift * np.cos(pitch) * np.sin(roll),
                       lift * np.cos(roll) * np.cos(pitch) - GRAVITY)
            state[3:6] += h * acc
            state[0:3] += h * state[3:6]
            state[9:12] += h * torque / inertia
            state[6:9] += h * state[9:12]
    return state[:3] - ref[:3]


@pytest.mark.parametrize("name", ["fair-pd", "fair-bs-smc"])
def test_hover_is_an_equilibrium_with_integral_on(name):
    ctrl = Controller(_with_integral(name, True), Vehicle(), dt=0.01)
    state = np.zeros(12)
    state[2] = 3.0
    for k in range(50):
        out = ctrl.step(0.01 * k, state, state)
        assert out.thrust == pytest.approx(Vehicle().mass * GRAVITY, rel=1e-6)
        assert (out.tau_roll, out.tau_pitch, out.tau_yaw) == (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(ctrl.memory[2:], 0.0)


@pytest.mark.parametrize("name", ["fair-pd", "fair-bs-smc"])
def test_a_constant_disturbance_leaves_an_offset_only_without_integral(name):
    off = _hover_error(_with_integral(name, False), DISTURBANCE, 20.0)
    on = _hover_error(_with_integral(name, True), DISTURBANCE, 20.0)
    assert np.all(np.abs(off) > 0.009)            # 1-10 cm: the stiffness of each loop
    assert np.sign(off[0]) == 1 and np.sign(off[1]) == -1
    assert np.all(np.abs(on) < 0.05 * np.abs(off))


def test_integral_settings_are_checked():
    base = "name = 'x'\ncontroller = 'pd'\n{}\n[pd]\nkp_xy = 8.0\nkd_xy = 4.0\nkp_z = 15.0\nkd_z = 4.0\n" \
           "kp_att = 80.0\nkd_att = 13.0\nkp_yaw = 16.0\nkd_yaw = 8.0\ntilt_limit_deg = 35.0\n{}"
    assert parse_gains(base.format("", ""), "a.toml").integral == "off"
    assert parse_gains(base.format("integral = 'on'", "ki_xy = 0.5\nki_z = 0.5"), "a.toml").integral == "on"
    with pytest.raises(ConfigError, match="needs positive integral gains: pd.ki_z"):
        parse_gains(base.format("integral = 'on'", "ki_xy = 0.5"), "a.toml")
    with pytest.raises(ConfigError, match="integral: expected one of"):
        parse_gains(base.format("integral = 'yes'", ""), "a.toml")
    assert load_gains("fair-pd").integral == load_gains("fair-bs-smc").integral == "off"


def test_a_preset_with_integral_on_is_named_by_the_suffix_and_checked():
    on = load_gains("fair-pd+integral")
    assert (on.name, on.integral) == ("fair-pd+integral", "on")
    assert dataclasses.replace(on, name="fair-pd", integral="off") == load_gains("fair-pd")   # the same laws
    with pytest.raises(ConfigError, match="has no integral action to switch on"):
        load_gains("px4-default+integral")
    with pytest.raises(ConfigError, match="needs positive integral gains: pd.ki_xy, pd.ki_z"):
        load_gains("pd+integral")


def test_tuning_with_integral_on_searches_the_integral_gains_alone():
    from flightlab.tune.space import INTEGRAL_START, free_parameters, integral_start, start_values

    start = integral_start(load_gains("pd"))   # its integral gains are 0: they start at INTEGRAL_START
    assert start.integral == "on" and [p.name for p in free_parameters(start)] == ["pd.ki_xy", "pd.ki_z"]
    np.testing.assert_array_equal(start_values(start), [INTEGRAL_START, INTEGRAL_START])
    shipped = integral_start(load_gains("fair-bs-smc"))   # the shipped ones are kept
    assert [p.name for p in free_parameters(shipped)] == ["backstepping.ki", "sliding_mode.ki"]
    np.testing.assert_array_equal(start_values(shipped), [shipped.backstepping.ki, shipped.sliding_mode.ki])


def test_simulate_integral_on_flies_and_replays_the_integral_laws(tmp_path):
    from typer.testing import CliRunner

    from flightlab.analysis.replay import replay
    from flightlab.cli import app
    from flightlab.io import load

    out = tmp_path / "on"
    result = CliRunner().invoke(app, ["simulate", "--runs", "1", "--integral", "on", "-o", str(out)])
    assert result.exit_code == 0, result.output
    for log, name in zip(sorted(out.iterdir()), ("bs-smc", "pd")):
        flight = load(log)
        assert flight.meta.info["flightlab_gains"] == f"fair-{name}+integral"
        assert replay(flight, name).summary()["within_0p1pct_all"] == 1.0   # the integral laws, reproduced
    for args, problem in ((["-c", "px4", "--integral", "on"], "'px4' has no integral action to switch on"),
                          (["--integral", "yes"], "--integral: expected off or on, got 'yes'"),
                          (["-c", "pd", "--gains", "fair-pd+integral", "--integral", "off"],
                           "--integral off: the gain set 'fair-pd+integral' has its integral action on")):
        bad = CliRunner().invoke(app, ["simulate", "--runs", "1", "-o", str(tmp_path / "bad"), *args])
        assert bad.exit_code == 2 and problem in bad.stderr, bad.stderr
        assert not (tmp_path / "bad").exists()
