"""Simulate the paper's mission with either controller: :func:`simulate`."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flightlab.control.controllers import Controller
from flightlab.errors import ConfigError
from flightlab.mission import Mission, get_mission
from flightlab.sim.dynamics import MODELS, initial_state, physics_parameters
from flightlab.sim.loop import fly
from flightlab.sim.sensors import NoiseSpec, estimate_errors, noise_preset
from flightlab.sim.wind import WindSpec, wind_field, wind_preset
from flightlab.vehicle import Vehicle

PHYSICS_HZ = 1000
CONTROL_HZ = 100


@dataclass
class SimResult:
    """A simulated flight, sampled once per control period.

    Attributes
    ----------
    settings : dict
        What produced it: controller, gains, seed, mission, wind, noise, model.
    vehicle : Vehicle
    t : ndarray (n,)
        Time [s].
    true : ndarray (n, 12)
        True paper-frame state ``x y z vx vy vz roll pitch yaw p q r``.
    truth : ndarray (n, 13)
        True state in NED: position, velocity, quaternion (w, x, y, z), body rates.
    seen : ndarray (n, 12)
        The (float32) estimate the controller saw, paper frame.
    q_seen : ndarray (n, 4)
        The estimated attitude quaternion (float32 values).
    reference : ndarray (n, 12)
        The (float32) reference ``x y z vx vy vz ax ay az yaw yawrate yawacc``.
    control : ndarray (n, 8)
        Controller outputs: thrust [N], torques [N m], four signals.
    motor_thrust : ndarray (n, 4)
        Motor thrust commands after the mixer [N].
    crashed_at : float or None
        Time of the crash [s], None if the flight completed.
    """

    settings: dict[str, Any]
    vehicle: Vehicle
    t: np.ndarray
    true: np.ndarray
    truth: np.ndarray
    seen: np.ndarray
    q_seen: np.ndarray
    reference: np.ndarray
    control: np.ndarray
    motor_thrust: np.ndarray
    crashed_at: float | None = None
    signal_names: tuple[str, ...] = field(default=())


def check_model(model: str) -> str:
    """``model`` if it is one of :data:`~flightlab.sim.dynamics.MODELS`, else ConfigError."""
    if model not in MODELS:
        raise ConfigError(None, f"unknown model {model!r} (full or paper)")
    return model


def simulate(controller: str = "bs-smc", gains: str | None = None, mission: str | Mission = "paper-smooth",
             wind: str | WindSpec = "light", noise: str | NoiseSpec = "paper", seed: int = 0,
             model: str = "full", vehicle: Vehicle | None = None, mean_wind: float = 0.0,
             wind_direction_deg: float = 45.0) -> SimResult:
    """Fly a mission in simulation; deterministic for a given seed.

    Parameters
    ----------
    controller : str
        ``bs-smc`` or ``pd``.
    gains : str, optional
        Gain-set name or TOML path (default: the controller's default set).
    mission : str or Mission
        ``paper`` (as printed, with reference jumps), ``paper-smooth``, or a Mission.
    wind : str or WindSpec
        ``none``, ``light``, ``moderate``, ``severe`` (Dryden at 5 m) or a full spec.
    noise : str or NoiseSpec
        ``none`` or ``paper``.
    seed : int
        Seed of all random draws (turbulence, sensor noise).
    model : str
        ``full`` (6-DOF) or ``paper`` (the paper's simplified model).
    vehicle : Vehicle, optional
    mean_wind : float
        Mean wind speed [m/s] added to a named wind condition.
    wind_direction_deg : float
        Direction the mean wind blows from [deg] (0 = North).
    """
    check_model(model)
    vehicle = vehicle or Vehicle()
    ctrl = Controller.for_name(controller, gains, vehicle, dt=1.0 / CONTROL_HZ)
    spec = wind if isinstance(wind, WindSpec) else wind_preset(wind, mean_wind, wind_direction_deg)
    sensors = noise if isinstance(noise, NoiseSpec) else noise_preset(noise)
    plan = mission if isinstance(mission, Mission) else get_mission(mission)
    n = int(round(plan.duration * CONTROL_HZ)) + 1
    substeps = PHYSICS_HZ // CONTROL_HZ
    t = np.arange(n) / CONTROL_HZ
    wind_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    wind_ned = wind_field(spec, t, wind_rng)
    errors = estimate_errors(sensors, n, 1.0 / CONTROL_HZ, noise_rng)
    refs = plan.reference(t)
    state = initial_state(MODELS[model], vehicle.hover_thrust, tuple(refs[0, :3]))
    arrays = {"true": (n, 12), "truth": (n, 13), "seen": (n, 12), "q_seen": (n, 4),
              "reference": (n, 12), "control": (n, 8), "motor_thrust": (n, 4)}
    out = {k: np.zeros(shape) for k, shape in arrays.items()}
    steps, crashed = fly(MODELS[model], state, ctrl.kernel_id, ctrl.params, ctrl.memory, refs, errors,
                         wind_ned, physics_parameters(vehicle), substeps, 1.0 / PHYSICS_HZ, *out.values())
    settings = {"controller": ctrl.name, "gains": ctrl.gains.name, "seed": seed, "mission": plan.name,
                "wind": spec.name, "mean_wind": mean_wind, "noise": sensors.name, "model": model}
    return SimResult(settings=settings, vehicle=vehicle, t=t[:steps],
                     crashed_at=float(t[steps]) if crashed else None,
                     signal_names=ctrl.signal_names, **{k: v[:steps] for k, v in out.items()})
