"""The compiled closed loop: sensing -> controller (100 Hz, zero-order hold) -> mixer -> motors -> RK4 (1 kHz).

A controller with an inner loop (PX4's cascade: :func:`~flightlab.control.controllers.outer_step`)
runs its outer part once per control period and its rate loop at its own rate (PX4's
IMU_GYRO_RATEMAX, in whole physics steps) on a gyro sample: the true body rates plus the period's
gyro or estimate error, as float32.

Two ways for the controller to see the vehicle (``view``):

- ``VIEW_TRUE_PLUS_ERRORS``: the true state plus a precomputed error series (zero errors: the
  ideal view; the estimate-error model of :func:`flightlab.sim.sensors.estimate_errors`);
- ``VIEW_ONBOARD``: an onboard estimator (:mod:`flightlab.estimator`) fusing an IMU sampled at
  the physics rate, a magnetometer heading, a delayed GPS and a barometer.

Between the mixer and the rotors: an optional added loop delay, per-motor thrust gains (motor
spread, failures) and the battery's voltage sag (:mod:`flightlab.sim.battery`).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from flightlab.jit import jit, jit_inline
from flightlab.control.controllers import inner_rate, inner_step, outer_step
from flightlab.estimator.choice import estimator_step
from flightlab.estimator.onboard import estimate_as_paper_state
from flightlab.sim.battery import compensation_scale, pack_state, thrust_factor
from flightlab.sim.dynamics import (MODEL_FULL, STATE_SIZE, V_INV_M, V_LEVER, V_TMAX, V_YPN, quat_to_euler,
                                    rk4_step, true_state)
from flightlab.rotations import euler_to_quat
from flightlab.vehicle import GRAVITY, allocate

CRASH_ALTITUDE = -2.0
"""Below this altitude [m] the vehicle has hit the ground: the run stops."""

CRASH_DISTANCE = 100.0
"""Further than this [m] from the reference the run is lost: it stops."""

VIEW_TRUE_PLUS_ERRORS = 0
VIEW_ONBOARD = 1


class PlantSchedule(NamedTuple):
    """What changes the plant during a flight, per control period.

    Attributes
    ----------
    mass_scale : ndarray (n,)
        Mass relative to the simulated vehicle's (payload steps).
    motor_gain : ndarray (n, 4)
        Thrust produced per thrust commanded, per motor (thrust-constant spread, motor failures).
    delay_steps : ndarray (n,) of int
        Added loop delay in physics steps: a command queued at a physics step of period k reaches
        the motors ``delay_steps[k]`` physics steps later (before the flight: the hover command).
    """

    mass_scale: np.ndarray
    motor_gain: np.ndarray
    delay_steps: np.ndarray


class FlightRecord(NamedTuple):
    """Per control period: true paper state (12), NED truth (13), the float32 estimate the
    controller saw (12), its attitude quaternion (4), the float32 reference (12), controller
    outputs (4 + its signals), motor thrust commands [N] (4), battery voltage [V], current [A] and
    state of charge (3), the time of the inner loop's last run in the period after its start
    [s] (its outputs are that run's; 0 for a controller without one), and the onboard estimator's
    last innovation and its variance per measurement (6 x 2, the rows of
    :attr:`flightlab.estimator.onboard.EstimatorMemory.innovations`; 0 without the estimator)."""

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


@jit_inline
def _f32(v):
    return np.float64(np.float32(v))


@jit_inline
def _specific_force_body(q, a_ned, out):
    """Add R(q)^T (a - g) to ``out``: what an accelerometer at the centre of mass reads [m/s^2]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    f0, f1, f2 = a_ned[0], a_ned[1], a_ned[2] - GRAVITY
    out[0] += (1 - 2 * (y * y + z * z)) * f0 + 2 * (x * y + w * z) * f1 + 2 * (x * z - w * y) * f2
    out[1] += 2 * (x * y - w * z) * f0 + (1 - 2 * (x * x + z * z)) * f1 + 2 * (y * z + w * x) * f2
    out[2] += 2 * (x * z + w * y) * f0 + 2 * (y * z - w * x) * f1 + (1 - 2 * (x * x + y * y)) * f2


@jit_inline
def _sense_and_estimate(sensors, i, f_true, w_true, yaw_true, down_true, gps_truth, gps_error_index,
                        est_prm, est_mem, rate_m, f_m, gps_pos, gps_vel):
    """Add the sensor errors of period ``i`` to the true signals and run the estimator once."""
    for a in range(3):
        rate_m[a] = w_true[a] + sensors.gyro[i, a]
        f_m[a] = f_true[a] + sensors.accel[i, a]
    psi_m = yaw_true + sensors.heading[i]
    baro_down = down_true - sensors.baro[i]
    gps_new = i % sensors.gps_period == 0
    if gps_new:
        j = max(gps_error_index, 0)
        for a in range(3):
            gps_pos[a] = gps_truth[a] + sensors.gps_pos[j, a]
            gps_vel[a] = gps_truth[3 + a] + sensors.gps_vel[j, a]
    estimator_step(est_mem, est_prm, rate_m, f_m, psi_m, baro_down, gps_new, gps_pos, gps_vel)


@jit_inline
def _body_rates(model, s, out):
    """FRD body rates [rad/s] of state ``s`` (the paper model holds Euler-angle rates)."""
    if model == MODEL_FULL:
        out[0], out[1], out[2] = s[10], s[11], s[12]
    else:
        phi, theta, dphi, dtheta, dpsi = s[6], s[7], s[9], s[10], s[11]
        out[0] = dphi - math.sin(theta) * dpsi
        out[1] = math.cos(phi) * dtheta + math.sin(phi) * math.cos(theta) * dpsi
        out[2] = -math.sin(phi) * dtheta + math.cos(phi) * math.cos(theta) * dpsi


@jit
def align(steps, truth0, sensors, est_prm, est_mem):
    """Run the estimator for ``steps`` periods on a vehicle at rest in state ``truth0`` (NED truth, 13).

    What a PX4 vehicle does on the ground between power-up and take-off: the filters converge
    on the biases before the flight starts. Uses sensor periods 0 .. steps - 1.
    """
    f_true = np.zeros(3)
    _specific_force_body(truth0[6:10], np.zeros(3), f_true)
    w_true = np.zeros(3)
    yaw = quat_to_euler(truth0[6], truth0[7], truth0[8], truth0[9])[2]
    rate_m, f_m, gps_pos, gps_vel = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    for i in range(steps):
        _sense_and_estimate(sensors, i, f_true, w_true, yaw, truth0[2], truth0, i - sensors.gps_delay,
                            est_prm, est_mem, rate_m, f_m, gps_pos, gps_vel)


@jit_inline
def _command(out, scale, lever, ypn, tmax, cmd):
    """Mix command ``out`` (battery-compensated by ``scale``) into ``cmd``."""
    allocate(out[0] * scale, out[1] * scale, out[2] * scale, out[3] * scale, lever, ypn, tmax, cmd)


@jit_inline
def _motors_now(cmd, gain, motor_gain, pending, step, delay, thrust):
    """Queue ``cmd`` at physics step ``step`` in the ring ``pending`` (longer than any delay) and
    set the rotors' thrust from the command queued ``delay`` physics steps before."""
    ring = pending.shape[0]
    pending[step % ring] = cmd
    for i in range(4):
        thrust[i] = pending[(step - delay) % ring, i] * motor_gain[i] * gain


@jit
def fly(model, s, kind, ctrl_params, ctrl_mem, refs, wind, veh0, substeps, dt,
        view, errors, sensors, first, est_prm, est_mem, plant, battery, rec):
    """Fly ``len(refs)`` control periods from state ``s`` (modified in place).

    Parameters
    ----------
    model : int
        MODEL_FULL or MODEL_PAPER.
    s : ndarray (17,)
        Initial state.
    kind, ctrl_params, ctrl_mem
        Controller kernel id (the registry's :class:`~flightlab.registry.KernelVector` id), its parameters and memory.
    refs : ndarray (n, 12)
        Reference per control period.
    wind : ndarray (n, 3)
        Wind (NED) per control period [m/s], held over its physics steps.
    veh0 : ndarray
        Vehicle parameters (:func:`flightlab.sim.dynamics.physics_parameters`).
    substeps : int
        Physics steps per control period.
    dt : float
        Physics step [s].
    view : int
        VIEW_TRUE_PLUS_ERRORS or VIEW_ONBOARD.
    errors : ndarray (n, 12)
        Estimate errors (VIEW_TRUE_PLUS_ERRORS).
    sensors : SensorSeries
        Sensor errors (VIEW_ONBOARD); flight period k uses sensor period ``first + k``.
    est_prm, est_mem : EstimatorParams, and the memory of an onboard estimator
        (:data:`flightlab.estimator.choice.ONBOARD`)
        The onboard estimator (VIEW_ONBOARD; already aligned).
    plant : PlantSchedule
    battery : BatteryModel
    rec : FlightRecord
        Filled per control period.

    Returns
    -------
    steps : int
        Control periods flown (fewer than n if it crashed).
    crashed : bool
    """
    k1, k2, k3, k4, stage = (np.zeros(STATE_SIZE), np.zeros(STATE_SIZE), np.zeros(STATE_SIZE),
                             np.zeros(STATE_SIZE), np.zeros(STATE_SIZE))
    veh = veh0.copy()
    paper, truth, truth0 = np.zeros(12), np.zeros(13), np.zeros(13)
    est, qe, rf = np.zeros(12), np.zeros(4), np.zeros(12)
    cmd, thrust = np.zeros(4), np.zeros(4)
    rate_m, f_m, gps_pos, gps_vel = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    f_imu, w_imu, q_start, gyro = np.zeros(3), np.zeros(3), np.zeros(4), np.zeros(3)
    lever, ypn, tmax = veh[V_LEVER], veh[V_YPN], veh[V_TMAX]
    ring = 1
    for k in range(refs.shape[0]):
        ring = max(ring, plant.delay_steps[k] + 1)
    pending = np.zeros((ring, 4))
    for j in range(ring):
        pending[j] = s[13:17]
    soc = battery.soc0
    volts, amps = pack_state(battery, soc, s[13:17])
    true_state(model, s, paper, truth0)
    _specific_force_body(truth0[6:10], np.zeros(3), f_imu)
    n = refs.shape[0]
    rate = inner_rate(kind, ctrl_params)
    every = min(max(1, int(round(1.0 / (rate * dt)))), substeps) if rate > 0.0 else substeps  # once a period at least
    for k in range(n):
        true_state(model, s, paper, truth)
        tilt = math.cos(paper[6]) * math.cos(paper[7])
        ok = True
        for i in range(12):
            if not math.isfinite(paper[i]):
                ok = False
        # NaN without a horizontal reference (an attitude mission), which then has no fly-away check
        dist = math.sqrt((paper[0] - refs[k, 0]) ** 2 + (paper[1] - refs[k, 1]) ** 2)
        if not ok or paper[2] < CRASH_ALTITUDE or tilt < 0.0 or dist > CRASH_DISTANCE:
            return k, True
        if view == VIEW_ONBOARD:
            past = k - sensors.gps_delay
            gps_truth = rec.truth[past] if past >= 0 else truth0
            _sense_and_estimate(sensors, first + k, f_imu, w_imu, paper[8], truth[2], gps_truth,
                                first + past, est_prm, est_mem, rate_m, f_m, gps_pos, gps_vel)
            estimate_as_paper_state(est_mem, rate_m, est, qe)
            for i in range(est_mem.innovations.shape[0]):
                rec.innovations[k, i, 0] = est_mem.innovations[i, 0]
                rec.innovations[k, i, 1] = est_mem.innovations[i, 1]
        else:
            for i in range(12):
                est[i] = paper[i] + errors[k, i]
            euler_to_quat(est[6], est[7], est[8], qe)
        for i in range(4):
            qe[i] = _f32(qe[i])
        est[6], est[7], est[8] = quat_to_euler(qe[0], qe[1], qe[2], qe[3])
        for i in range(12):
            est[i] = _f32(est[i])
            rf[i] = _f32(refs[k, i])
        out = rec.control[k]
        inner = outer_step(kind, est, rf, ctrl_params, ctrl_mem, out)
        scale = compensation_scale(battery, volts)
        gain = thrust_factor(battery, volts)
        if not inner:
            _command(out, scale, lever, ypn, tmax, cmd)
        veh[V_INV_M] = veh0[V_INV_M] / plant.mass_scale[k]
        for i in range(12):
            rec.true[k, i] = paper[i]
            rec.seen[k, i] = est[i]
            rec.reference[k, i] = rf[i]
        for i in range(13):
            rec.truth[k, i] = truth[i]
        for i in range(4):
            rec.q_seen[k, i] = qe[i]
        rec.battery[k, 0], rec.battery[k, 1], rec.battery[k, 2] = volts, amps, soc
        gust = wind[k]
        for i in range(3):
            f_imu[i] = 0.0
            w_imu[i] = 0.0
        for j in range(substeps):
            if inner and (k * substeps + j) % every == 0:   # every gyro sample, evenly spaced
                _body_rates(model, s, gyro)
                for i in range(3):
                    gyro[i] = _f32(gyro[i] + (sensors.gyro[first + k, i] if view == VIEW_ONBOARD else errors[k, 9 + i]))
                inner_step(kind, gyro, dt * every, ctrl_params, ctrl_mem, out)
                _command(out, scale, lever, ypn, tmax, cmd)
                rec.inner_offset[k] = j * dt
            _motors_now(cmd, gain, plant.motor_gain[k], pending, k * substeps + j, plant.delay_steps[k], thrust)
            for i in range(4):
                q_start[i] = s[6 + i]
            for i in range(3):
                w_imu[i] += s[10 + i]
            rk4_step(model, s, thrust, gust, veh, dt, k1, k2, k3, k4, stage)
            _specific_force_body(q_start, k1[3:6], f_imu)
        for i in range(3):
            f_imu[i] /= substeps
            w_imu[i] /= substeps
        for i in range(4):
            rec.motor_thrust[k, i] = cmd[i]
        volts, amps = pack_state(battery, soc, s[13:17])
        soc -= amps * dt * substeps / battery.capacity
    return n, False
