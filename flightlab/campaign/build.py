"""Turn one run's drawn conditions into what the simulator takes.

Rules that link conditions (docs/simulator.md gives the reasons):

- turbulence: Dryden low-altitude at 5 m with W20 (the wind at 20 ft) equal to the drawn mean
  wind, so a calm day is also a smooth one;
- a gust of length ``L`` passes the hovering vehicle in ``L / max(U, V_min)`` seconds, carried by
  the mean wind ``U`` (``V_min`` the Dryden airspeed floor);
- the vehicle the controller is designed for stays nominal: the drawn mass, inertia, motor
  spread and centre-of-gravity offset change only the simulated plant.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from flightlab.sim.battery import IDEAL_BATTERY, LIPO_OCV, V_CHARGED_CELL, BatteryModel, rotor_power_coefficient, \
    soc_from_resting_voltage
from flightlab.sim.sensors import SensorSpec
from flightlab.sim.wind import Gust, WindSpec, dryden_low_altitude
from flightlab.vehicle import Vehicle

FLIGHT_ALTITUDE = 5.0
"""Altitude of the mission's arc [m], where the turbulence is evaluated."""

BATTERY_DEFAULTS = {"cells": 4.0, "capacity": 4.0, "resting_voltage": 4.15, "resistance": 0.01,
                    "rotor_radius": 0.127, "figure_of_merit": 0.5, "efficiency": 0.75, "compensation": 0.0}
"""Battery values used for keys a campaign's [battery] section leaves out."""


@dataclass(frozen=True)
class RunSetup:
    """Everything a run's conditions decide, in the simulator's terms."""

    plant: Vehicle
    wind: WindSpec
    sensors: SensorSpec
    battery: BatteryModel
    motor_gain: np.ndarray
    takeoff_offset: tuple[float, float]
    preflight: float
    events: tuple[dict[str, Any], ...]
    cg_offset: tuple[float, float] = (0.0, 0.0)


def _wind(conditions: dict[str, Any]) -> WindSpec:
    speed = conditions["wind"].get("mean_speed", 0.0)
    heading = np.radians(conditions["wind"].get("direction", 0.0))
    mean = (-speed * np.cos(heading), -speed * np.sin(heading), 0.0)
    sigma, length = dryden_low_altitude(max(speed, 0.0), FLIGHT_ALTITUDE)
    spec = WindSpec("campaign", mean=mean, sigma=sigma, length=length)
    gusts = [dict(g) for g in conditions.get("gusts", [])]
    gusts += [{"start": e["time"], "duration": e["duration"], "amplitude": e["amplitude"],
               "direction": e.get("direction", conditions["wind"].get("direction", 0.0))}
              for e in conditions.get("events", []) if e["type"] == "gust"]
    shaped = []
    for g in gusts:
        d = np.radians(g["direction"])
        duration = g.get("duration") or g["length"] / max(speed, spec.airspeed_min)
        shaped.append(Gust(start=g["start"], duration=duration,
                           amplitude=(-g["amplitude"] * np.cos(d), -g["amplitude"] * np.sin(d), 0.0)))
    return replace(spec, gusts=tuple(shaped))


def _sensors(conditions: dict[str, Any]) -> SensorSpec:
    gps, baro, imu, mag = (conditions.get(k, {}) for k in ("gps", "baro", "imu", "mag"))
    nominal = SensorSpec()
    pick = {"gps_rate_hz": gps.get("rate"), "gps_delay": gps.get("delay"), "gps_jitter": gps.get("jitter"),
            "gps_bias": gps.get("bias"), "gps_bias_tau": gps.get("bias_tau"),
            "gps_vel_noise": gps.get("velocity_noise"), "gps_vel_noise_down": gps.get("velocity_noise_down"),
            "gps_jitter_down": gps.get("jitter_down"),
            "baro_noise": baro.get("noise"), "baro_drift": baro.get("drift"),
            "gyro_density": imu.get("gyro_density"), "accel_density": imu.get("accel_density"),
            "gyro_bias": tuple(imu["gyro_bias"]) if "gyro_bias" in imu else None,
            "accel_bias": tuple(imu["accel_bias"]) if "accel_bias" in imu else None,
            "gyro_bias_walk": imu.get("gyro_bias_walk"), "accel_bias_walk": imu.get("accel_bias_walk"),
            "heading_noise": mag.get("heading_noise")}
    return replace(nominal, **{k: v for k, v in pick.items() if v is not None})


def _battery(conditions: dict[str, Any]) -> BatteryModel:
    if not conditions.get("battery"):
        return IDEAL_BATTERY
    b = {**BATTERY_DEFAULTS, **conditions["battery"]}
    return BatteryModel(cells=float(round(b["cells"])), capacity=b["capacity"] * 3600.0,
                        soc0=soc_from_resting_voltage(b["resting_voltage"]), resistance=b["resistance"],
                        power_per_thrust15=rotor_power_coefficient(b["rotor_radius"], b["figure_of_merit"],
                                                                   b["efficiency"]),
                        v_ref=V_CHARGED_CELL, compensate=bool(b["compensation"] >= 0.5),
                        ocv_soc=LIPO_OCV[0], ocv_volts=LIPO_OCV[1])


def run_setup(conditions: dict[str, Any], nominal: Vehicle) -> RunSetup:
    """The simulator's inputs for one run's conditions (from :func:`~flightlab.campaign.draw.draw_conditions`)."""
    vehicle = conditions.get("vehicle", {})
    mass = vehicle.get("mass_ratio", 1.0)
    inertia = vehicle.get("inertia_ratio", [1.0, 1.0, 1.0])
    plant = replace(nominal, mass=nominal.mass * mass, ixx=nominal.ixx * inertia[0], iyy=nominal.iyy * inertia[1],
                    izz=nominal.izz * inertia[2], motor_tau=vehicle.get("motor_tau", nominal.motor_tau))
    spread = np.asarray(vehicle.get("motor_spread", [0.0] * 4), dtype=np.float64)
    offset = conditions.get("takeoff", {}).get("offset", [0.0, 0.0])
    cg = vehicle.get("cg_offset", [0.0, 0.0])
    return RunSetup(plant=plant, wind=_wind(conditions), sensors=_sensors(conditions), battery=_battery(conditions),
                    motor_gain=1.0 + spread, takeoff_offset=(offset[0], offset[1]),
                    preflight=float(conditions.get("preflight", 0.0)),
                    events=tuple(e for e in conditions.get("events", []) if e["type"] != "gust"),
                    cg_offset=(cg[0], cg[1]))


def plant_schedule_arrays(setup: RunSetup, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass scale (n,), per-motor thrust gain (n, 4) and added loop delay in control periods
    (n,) over the uniformly spaced control times ``t`` [s]."""
    mass_scale = np.ones(len(t))
    gain = np.tile(setup.motor_gain, (len(t), 1))
    delay = np.zeros(len(t), dtype=np.int64)
    period = float(t[1] - t[0]) if len(t) > 1 else 0.01
    for event in setup.events:
        after = t >= event["time"]
        if event["type"] == "mass_step":
            mass_scale[after] *= event["ratio"]
        elif event["type"] == "motor_loss":
            gain[after, event["motor"] - 1] *= 1.0 - event["share"]
        elif event["type"] == "delay":
            delay[after] += int(round(event["delay"] / period))
    return mass_scale, gain, delay
