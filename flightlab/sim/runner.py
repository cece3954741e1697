"""Simulate the paper's mission with either controller: :func:`simulate`."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flightlab.control.controllers import Controller
from flightlab.control.gains import GainSet
from flightlab.errors import ConfigError
from flightlab.estimator import ONBOARD_NAMES
from flightlab.estimator.choice import ONBOARD
from flightlab.estimator.kalman import P_POS
from flightlab.estimator.params import PX4_DEFAULTS, EstimatorParams
from flightlab.mission import Mission, get_mission, takeoff_end, with_takeoff
from flightlab.registry import FALLBACK, PX4_CASCADE
from flightlab.sim.battery import IDEAL_BATTERY, BatteryModel
from flightlab.sim.dynamics import MODEL_FULL, MODELS, initial_state, physics_parameters
from flightlab.sim.loop import VIEW_ONBOARD, VIEW_TRUE_PLUS_ERRORS, FlightRecord, PlantSchedule, align, fly
from flightlab.sim.sensors import (NoiseSpec, SensorSeries, estimate_errors, noise_preset, sensor_series,
                                   sensors_for_noise)
from flightlab.sim.wind import WindSpec, wind_field, wind_preset
from flightlab.vehicle import Vehicle

SENSOR_STREAMS = ("imu", "mag", "gps", "baro")

ESTIMATORS = (*ONBOARD_NAMES, "ideal", "raw")
"""What the controllers see: an onboard estimator (:data:`flightlab.estimator.choice.ONBOARD`),
the true state, or the true state plus the estimate-error series of
:func:`flightlab.sim.sensors.estimate_errors`."""

PHYSICS_HZ = 1000
CONTROL_HZ = 100
PREFLIGHT = 10.0
"""Time on the ground before take-off with the onboard estimator and no campaign [s]."""


@dataclass
class SimResult:
    """A simulated flight, sampled once per control period.

    Attributes
    ----------
    settings : dict
        What produced it: controller, gains, seed, mission, wind, noise, model, ``takeoff_end``.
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
    control : ndarray (n, 4 + len(signal_names))
        Controller outputs: thrust [N], torques [N m], then its signals.
    motor_thrust : ndarray (n, 4)
        Motor thrust commands after the mixer [N].
    battery : ndarray (n, 3)
        Pack voltage [V], current [A] and state of charge.
    inner_offset : ndarray (n,)
        Time of the inner loop's last run in each period after the period's start [s]: the gyro
        sample the logged rate-loop outputs come from (0 for a controller without one).
    innovations : ndarray (n, 6, 2)
        The onboard estimator's last innovation and its variance per period, by row GPS position
        N, E [m], GPS velocity N, E, D [m/s], baro (down) [m] (0 without the onboard estimator).
    crashed_at : float or None
        Time of the crash [s], None if the flight completed.
    signal_names : tuple of str
        Names of ``control``'s signals (columns 4 on).
    gains : GainSet or None
        The gain set flown (its PX4 parameters go into the log).
    sensors : SensorSeries or None
        The onboard sensors' error series (preflight periods first), kept by ``fly_run(...,
        keep_sensors=True)`` so the log can carry the raw sensor topics; None otherwise.
    preflight : int
        Control periods on the ground before t = 0 that ``sensors`` covers.
    filter : EstimatorParams or None
        What the onboard estimator assumed (None: the controller saw the true state plus errors).
    takeoff_end : float
        End of the take-off [s] (:func:`flightlab.mission.with_takeoff`; 0 for a mission without
        one): the metrics' span starts there.
    plant : Vehicle or None
        The vehicle flown (a campaign's drawn mass, inertia, motors), None for ``vehicle``.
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
    battery: np.ndarray
    inner_offset: np.ndarray
    innovations: np.ndarray
    crashed_at: float | None = None
    signal_names: tuple[str, ...] = field(default=())
    gains: GainSet | None = None
    sensors: SensorSeries | None = None
    preflight: int = 0
    filter: EstimatorParams | None = None
    takeoff_end: float = 0.0
    plant: Vehicle | None = None

    @property
    def mission_span(self) -> np.ndarray:
        """Boolean mask of the periods after take-off: the span Table 2's window and the tuner's
        objective evaluate."""
        return self.t >= self.takeoff_end


def check_delay(control_delay: float) -> None:
    """Raise ConfigError unless the added loop delay ``control_delay`` [s] is zero or positive."""
    if not (control_delay >= 0.0):
        raise ConfigError(None, f"control delay must be zero or positive, got {control_delay}")


def check_conditions(model: str = "full", campaign: str | None = None, estimator: str | None = None,
                     wind: str | WindSpec | None = None, mean_wind: float | None = None,
                     noise: str | NoiseSpec | None = None, control_delay: float = 0.0) -> tuple[str, Any]:
    """Check simulation conditions before any flight.

    Returns the estimator they resolve to and the loaded campaign (None without one).

    Raises ConfigError naming the first problem: an unknown model, estimator, wind or noise
    preset, a campaign file that does not validate, conditions that contradict each other.
    """
    if model not in MODELS:
        raise ConfigError(None, f"unknown model {model!r} (full or paper)")
    estimator = estimator or ("ekf" if campaign else "raw")
    if estimator not in ESTIMATORS:
        raise ConfigError(None, f"unknown estimator {estimator!r} ({', '.join(ESTIMATORS)})")
    if estimator in ONBOARD and MODELS[model] != MODEL_FULL:
        raise ConfigError(None, "the onboard estimator needs the full 6-DOF model (--model full)")
    check_delay(control_delay)
    if campaign:
        from flightlab.campaign.spec import Campaign, load_campaign

        if wind is not None or noise is not None or mean_wind is not None:
            raise ConfigError(None, "--wind, --mean-wind and --noise go with --campaign none; "
                                    "a campaign draws the wind and the sensors")
        if estimator == "raw":
            raise ConfigError(None, f"a campaign's sensors need an estimator: use {', '.join(ONBOARD)} or ideal")
        return estimator, campaign if isinstance(campaign, Campaign) else load_campaign(campaign)
    if not isinstance(wind, WindSpec):
        wind_preset(wind or "light", mean_wind or 0.0)
    if not isinstance(noise, NoiseSpec):
        noise_preset(noise or "paper")
    return estimator, None


def simulate(controller: str = FALLBACK, gains: str | GainSet | None = None, mission: str | Mission = "paper-smooth",
             wind: str | WindSpec | None = None, noise: str | NoiseSpec | None = None, seed: int = 0,
             model: str = "full", vehicle: Vehicle | None = None, mean_wind: float | None = None,
             wind_direction_deg: float = 45.0, campaign: str | None = None, estimator: str | None = None,
             control_delay: float = 0.0, keep_sensors: bool = False) -> SimResult:
    """Fly a mission in simulation; deterministic for a given seed.

    Two ways to set the conditions: a campaign (``campaign="paper-outdoor"`` or a TOML file),
    which draws run ``seed``'s wind, gusts, battery, vehicle, sensors and take-off point; or
    explicit ``wind``, ``mean_wind`` and ``noise`` (the default: light Dryden turbulence, the
    paper's sensors, no campaign). The same as :func:`fly_run` on :func:`prepare_run`'s conditions.

    Parameters
    ----------
    controller : str
        A controller name (:mod:`flightlab.registry`).
    gains : str or GainSet, optional
        Gain-set name, TOML path or set (default: the controller's default set).
    mission : str or Mission
        ``paper`` (as printed, with reference jumps), ``paper-smooth``, or a Mission.
    wind : str or WindSpec, optional
        ``none``, ``light`` (default), ``moderate``, ``severe`` (Dryden at 5 m) or a full spec.
    noise : str or NoiseSpec, optional
        ``none`` or ``paper`` (default).
    seed : int
        Seed of all random draws.
    model : str
        ``full`` (6-DOF) or ``paper`` (the paper's simplified model).
    vehicle : Vehicle, optional
        The nominal vehicle (the controller's design model; a campaign perturbs the plant only).
    mean_wind : float, optional
        Mean wind speed [m/s] added to a named wind condition (default 0).
    wind_direction_deg : float
        Direction the mean wind blows from [deg] (0 = North).
    campaign : str or Campaign, optional
        A shipped campaign name, a campaign TOML file or a loaded Campaign.
    estimator : str, optional
        ``ekf`` (the onboard estimator; default with a campaign), ``ekf2`` (the joint filter of
        :mod:`flightlab.estimator.ekf2`), ``ideal`` (the true state) or
        ``raw`` (true state plus the ``noise`` error series; default without a campaign).
    control_delay : float
        Added loop delay between the controller and the motors [s], in whole physics steps (1 ms).
    keep_sensors : bool
        Keep the onboard sensors' series for the log's raw sensor topics (see :func:`fly_run`).
    """
    run = prepare_run(mission, wind, noise, seed, model, vehicle, mean_wind, wind_direction_deg, campaign, estimator)
    return fly_run(controller, gains, run, control_delay, keep_sensors)


@dataclass(frozen=True)
class RunConditions:
    """What a run's conditions and seed decide before any controller flies it (read-only: one
    instance can be flown by many gain sets, as the tuner does).

    Attributes
    ----------
    model : str
        ``full`` or ``paper``.
    estimator : str
        One of :data:`ESTIMATORS`.
    seed : int
    nominal : Vehicle
        The controller's design model.
    plan : Mission
    t : ndarray (n,)
        Control period times [s].
    refs : ndarray (n, 12)
        The mission reference at ``t``.
    inputs : RunInputs
        The drawn plant, wind, sensor errors, battery and schedules.
    conditions : dict or None
        The campaign's drawn conditions (None without a campaign).
    filter : EstimatorParams
        What the onboard estimator assumes (PX4's defaults, or a log's EKF2 parameters:
        :func:`flightlab.estimator.params.from_px4`).
    """

    model: str
    estimator: str
    seed: int
    nominal: Vehicle
    plan: Mission
    t: np.ndarray
    refs: np.ndarray
    inputs: RunInputs
    conditions: dict | None
    filter: EstimatorParams = PX4_DEFAULTS


def prepare_run(mission: str | Mission = "paper-smooth", wind: str | WindSpec | None = None,
                noise: str | NoiseSpec | None = None, seed: int = 0, model: str = "full",
                vehicle: Vehicle | None = None, mean_wind: float | None = None, wind_direction_deg: float = 45.0,
                campaign: str | None = None, estimator: str | None = None) -> RunConditions:
    """Draw run ``seed``'s conditions (the parameters are :func:`simulate`'s)."""
    estimator, drawn_from = check_conditions(model, campaign, estimator, wind, mean_wind, noise)
    nominal = vehicle or Vehicle()
    plan = mission if isinstance(mission, Mission) else get_mission(mission)
    n = int(round(plan.duration * CONTROL_HZ)) + 1
    t = np.arange(n) / CONTROL_HZ
    if campaign:
        from flightlab.campaign.draw import draw_conditions

        conditions = draw_conditions(drawn_from, seed, plan.duration)
        inputs = _campaign_inputs(conditions, nominal, t, seed)
    else:
        conditions = None
        inputs = _explicit_inputs(wind if wind is not None else "light", noise if noise is not None else "paper",
                                  mean_wind or 0.0, wind_direction_deg, nominal, t, estimator, seed)
    return RunConditions(model=model, estimator=estimator, seed=seed, nominal=nominal, plan=plan, t=t,
                         refs=plan.reference(t), inputs=inputs, conditions=conditions)


def fly_run(controller: str, gains: str | GainSet | None, run: RunConditions, control_delay: float = 0.0,
            keep_sensors: bool = False) -> SimResult:
    """Fly the prepared run ``run`` with ``controller`` and ``gains`` (see :func:`simulate`).

    ``keep_sensors``: keep the onboard sensors' error series in the result (onboard estimator
    only), so its log carries raw sensor topics (``flightlab.io.simlog``)."""
    check_delay(control_delay)
    nominal, inputs, refs, t, model = run.nominal, run.inputs, run.refs, run.t, run.model
    ctrl = Controller.for_name(controller, gains, nominal, dt=1.0 / CONTROL_HZ, plant=inputs.plant)
    n = len(t)
    substeps = PHYSICS_HZ // CONTROL_HZ
    if run.plan.attitude and ctrl.name != PX4_CASCADE:
        raise ConfigError(None, f"{run.plan.name}: flown on attitude setpoints, which only px4's cascade flies, "
                                f"not {ctrl.name}")
    x0, y0 = np.nan_to_num(refs[0, 0:2])   # an attitude mission has no horizontal position: from the origin
    start = (x0 + inputs.takeoff_offset[0], y0 + inputs.takeoff_offset[1], refs[0, 2])
    state = initial_state(MODELS[model], inputs.plant.hover_thrust, start)
    onboard = ONBOARD.get(run.estimator, ONBOARD["ekf"])   # a memory of the right type, read only when onboard
    mem = onboard.initial(run.filter, (start[0], start[1], -start[2]))
    view = VIEW_ONBOARD if run.estimator in ONBOARD else VIEW_TRUE_PLUS_ERRORS
    if view == VIEW_ONBOARD:
        truth0 = np.zeros(13)
        truth0[0:3] = (start[0], start[1], -start[2])
        truth0[6] = 1.0
        align(inputs.preflight, truth0, inputs.sensors, run.filter, mem)
        standing = (mem.out[0, P_POS], mem.out[1, P_POS])
    else:
        standing = (start[0] + inputs.errors[0, 0], start[1] + inputs.errors[0, 1])
    refs = with_takeoff(run.plan, refs, t, standing)
    record = FlightRecord(true=np.zeros((n, 12)), truth=np.zeros((n, 13)), seen=np.zeros((n, 12)),
                          q_seen=np.zeros((n, 4)), reference=np.zeros((n, 12)), control=np.zeros((n, ctrl.width)),
                          motor_thrust=np.zeros((n, 4)), battery=np.zeros((n, 3)), inner_offset=np.zeros(n),
                          innovations=np.zeros((n, 6, 2)))
    schedule = PlantSchedule(mass_scale=inputs.mass_scale, motor_gain=inputs.motor_gain,
                             delay_steps=inputs.delay_steps * substeps + int(round(control_delay * PHYSICS_HZ)))
    physics = physics_parameters(inputs.plant, inputs.cg_offset)
    steps, crashed = fly(MODELS[model], state, ctrl.kernel_id, ctrl.params, ctrl.memory, refs, inputs.wind,
                         physics, substeps, 1.0 / PHYSICS_HZ, view, inputs.errors, inputs.sensors, inputs.preflight,
                         run.filter, mem, schedule, inputs.battery, record)
    settings = {"controller": ctrl.name, "gains": ctrl.gains.name, "seed": run.seed, "mission": run.plan.name,
                **inputs.names, "model": model, "estimator": run.estimator, "takeoff_end": takeoff_end(run.plan)}
    if control_delay:
        settings["control_delay"] = control_delay
    if run.conditions is not None:
        settings["campaign"] = run.conditions["campaign"]
        settings["pair_id"] = f"{run.conditions['campaign']}:{run.seed}"
        settings.update({k: run.conditions[k] for k in ("scenario", "airframe") if k in run.conditions})
        settings["conditions"] = json.dumps(run.conditions, sort_keys=True)
    return SimResult(settings=settings, vehicle=nominal, t=t[:steps],
                     crashed_at=float(t[steps]) if crashed else None,
                     signal_names=ctrl.signal_names, gains=ctrl.gains,
                     **{k: v[:steps] for k, v in record._asdict().items()},
                     sensors=inputs.sensors if keep_sensors and view == VIEW_ONBOARD else None,
                     filter=run.filter if view == VIEW_ONBOARD else None,
                     preflight=inputs.preflight if keep_sensors and view == VIEW_ONBOARD else 0,
                     takeoff_end=settings["takeoff_end"], plant=inputs.plant)


@dataclass
class RunInputs:
    """What the conditions decide, as the compiled loop takes it."""

    plant: Vehicle
    wind: np.ndarray
    errors: np.ndarray
    sensors: SensorSeries
    preflight: int
    takeoff_offset: tuple[float, float]
    battery: BatteryModel
    mass_scale: np.ndarray
    motor_gain: np.ndarray
    names: dict[str, Any]
    delay_steps: np.ndarray
    cg_offset: tuple[float, float] = (0.0, 0.0)


def _campaign_inputs(conditions: dict, nominal: Vehicle, t: np.ndarray, seed: int) -> RunInputs:
    from flightlab.campaign.build import plant_schedule_arrays, run_setup
    from flightlab.campaign.draw import component_streams

    setup = run_setup(conditions, nominal)
    streams = component_streams(seed)
    dt = float(t[1] - t[0])
    preflight = int(round(setup.preflight / dt))
    series = sensor_series(setup.sensors, preflight + len(t), dt,
                           {name: streams[name][1] for name in SENSOR_STREAMS})
    mass_scale, motor_gain, delay_steps = plant_schedule_arrays(setup, t)
    return RunInputs(plant=setup.plant, wind=wind_field(setup.wind, t, streams["wind"][1]),
                   errors=np.zeros((len(t), 12)), sensors=series, preflight=preflight,
                   takeoff_offset=setup.takeoff_offset, battery=setup.battery, mass_scale=mass_scale,
                   motor_gain=motor_gain, names={"wind": "campaign", "noise": "campaign",
                                                 "mean_wind": float(np.linalg.norm(setup.wind.mean))},
                   delay_steps=delay_steps, cg_offset=setup.cg_offset)


def _explicit_inputs(wind, noise, mean_wind: float, direction: float, nominal: Vehicle, t: np.ndarray,
                     estimator: str, seed: int) -> RunInputs:
    spec = wind if isinstance(wind, WindSpec) else wind_preset(wind, mean_wind, direction)
    noise_spec = noise if isinstance(noise, NoiseSpec) else noise_preset(noise)
    dt = float(t[1] - t[0])
    wind_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
    wind_ned = wind_field(spec, t, np.random.default_rng(wind_seq))
    errors = np.zeros((len(t), 12))
    preflight = 0
    if estimator == "raw":
        errors = estimate_errors(noise_spec, len(t), dt, np.random.default_rng(noise_seq))
        series = _no_sensors()
    elif estimator in ONBOARD:
        preflight = int(round(PREFLIGHT / dt))
        rngs = {name: np.random.default_rng(s) for name, s in zip(SENSOR_STREAMS, noise_seq.spawn(len(SENSOR_STREAMS)))}
        series = sensor_series(sensors_for_noise(noise_spec), preflight + len(t), dt, rngs)
    else:
        series = _no_sensors()
    return RunInputs(plant=nominal, wind=wind_ned, errors=errors, sensors=series, preflight=preflight,
                   takeoff_offset=(0.0, 0.0), battery=IDEAL_BATTERY, mass_scale=np.ones(len(t)),
                   motor_gain=np.ones((len(t), 4)),
                   names={"wind": spec.name, "mean_wind": mean_wind, "noise": noise_spec.name},
                   delay_steps=np.zeros(len(t), dtype=np.int64))


def _no_sensors() -> SensorSeries:
    """An empty sensor series, for the views that read none."""
    return SensorSeries(gyro=np.zeros((1, 3)), accel=np.zeros((1, 3)), heading=np.zeros(1), gps_pos=np.zeros((1, 3)),
                        gps_vel=np.zeros((1, 3)), baro=np.zeros(1), gps_period=1, gps_delay=0)
