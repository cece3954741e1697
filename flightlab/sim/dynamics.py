"""Quadrotor dynamics, integrated with fixed-step RK4 (compiled).

Two models share one 17-element state layout:

- full (``MODEL_FULL``): 6-DOF rigid body in NED/FRD. ``s[0:3]`` position NED [m],
  ``s[3:6]`` velocity NED [m/s], ``s[6:10]`` attitude quaternion (w, x, y, z, body to NED),
  ``s[10:13]`` body rates [rad/s], ``s[13:17]`` motor thrusts [N] (first-order lag).
  Gyroscopic coupling, quadratic body drag against the air-relative velocity.
- simplified (``MODEL_PAPER``): the paper's eq. (15) with gravity (17) in the paper frame.
  ``s[0:3]`` x, y, z (up) [m], ``s[3:6]`` velocities, ``s[6:9]`` roll, pitch, yaw [rad],
  ``s[9:12]`` their rates, ``s[12]`` unused, ``s[13:17]`` motor thrusts.

The compiled functions take vehicle parameters as :func:`physics_parameters`: a vector with
the reciprocals precomputed, since divisions dominate the cost of a derivative evaluation.
"""
from __future__ import annotations

import math

import numpy as np

from flightlab.jit import jit, jit_inline
from flightlab.rotations import euler_to_quat
from flightlab.vehicle import GRAVITY, Vehicle

MODEL_FULL = 0
MODEL_PAPER = 1
MODELS = {"full": MODEL_FULL, "paper": MODEL_PAPER}
STATE_SIZE = 17

PHYSICS_PARAMETERS = ("inv_mass", "drag", "ixx", "iyy", "izz", "inv_ixx", "inv_iyy", "inv_izz",
                      "lever", "yaw_per_newton", "inv_motor_tau", "thrust_max", "cg_forward", "cg_right")
"""Layout of the physics parameter vector (``inv_motor_tau`` = 0: motors follow commands at once;
``cg_forward``, ``cg_right``: the centre of gravity's offset from the rotors' centre [m])."""
_V = {name: i for i, name in enumerate(PHYSICS_PARAMETERS)}
V_INV_M, V_DRAG, V_IXX, V_IYY, V_IZZ, V_INV_IXX, V_INV_IYY, V_INV_IZZ = (
    _V[k] for k in PHYSICS_PARAMETERS[:8])
V_LEVER, V_YPN, V_INV_TAU, V_TMAX, V_CG_FWD, V_CG_RIGHT = (_V[k] for k in PHYSICS_PARAMETERS[8:])


def physics_parameters(vehicle: Vehicle, cg_offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The vehicle as the compiled dynamics take it (layout :data:`PHYSICS_PARAMETERS`).

    ``cg_offset``: the centre of gravity forward and right of the rotors' centre [m] (body FRD).
    """
    values = {"inv_mass": 1.0 / vehicle.mass, "drag": vehicle.drag, "ixx": vehicle.ixx,
              "iyy": vehicle.iyy, "izz": vehicle.izz, "inv_ixx": 1.0 / vehicle.ixx,
              "inv_iyy": 1.0 / vehicle.iyy, "inv_izz": 1.0 / vehicle.izz, "lever": vehicle.lever,
              "yaw_per_newton": vehicle.yaw_per_newton,
              "inv_motor_tau": 1.0 / vehicle.motor_tau if vehicle.motor_tau > 0 else 0.0,
              "thrust_max": vehicle.thrust_max, "cg_forward": cg_offset[0], "cg_right": cg_offset[1]}
    return np.array([values[name] for name in PHYSICS_PARAMETERS], dtype=np.float64)


@jit_inline
def motor_wrench(s, veh):
    """Collective thrust [N] and body torques (roll, pitch, yaw) [N m] about the centre of gravity
    of the motors in state ``s``: a centre of gravity ``d`` forward and right of the rotors' centre
    adds ``(T d_right, -T d_forward)`` to roll and pitch (the thrust acts behind and left of it)."""
    lever, c = veh[V_LEVER], veh[V_YPN]
    t1, t2, t3, t4 = s[13], s[14], s[15], s[16]
    thrust = t1 + t2 + t3 + t4
    return (thrust, lever * (-t1 + t2 + t3 - t4) + thrust * veh[V_CG_RIGHT],
            lever * (t1 - t2 + t3 - t4) - thrust * veh[V_CG_FWD], c * (t1 + t2 - t3 - t4))


@jit_inline
def derivative_full(s, cmd, wind, veh, ds):
    """Time derivative of the full model's state (see module docstring)."""
    inv_m, drag = veh[V_INV_M], veh[V_DRAG]
    ixx, iyy, izz = veh[V_IXX], veh[V_IYY], veh[V_IZZ]
    thrust, tx, ty, tz = motor_wrench(s, veh)
    w, x, y, z = s[6], s[7], s[8], s[9]
    # third column of the body-to-NED rotation matrix: the body z axis in NED
    bz0 = 2.0 * (x * z + w * y)
    bz1 = 2.0 * (y * z - w * x)
    bz2 = 1.0 - 2.0 * (x * x + y * y)
    ax, ay, az = s[3] - wind[0], s[4] - wind[1], s[5] - wind[2]
    dv = drag * math.sqrt(ax * ax + ay * ay + az * az)
    ds[0], ds[1], ds[2] = s[3], s[4], s[5]
    ds[3] = (-thrust * bz0 - dv * ax) * inv_m
    ds[4] = (-thrust * bz1 - dv * ay) * inv_m
    ds[5] = (-thrust * bz2 - dv * az) * inv_m + GRAVITY
    p, q, r = s[10], s[11], s[12]
    ds[6] = 0.5 * (-x * p - y * q - z * r)
    ds[7] = 0.5 * (w * p + y * r - z * q)
    ds[8] = 0.5 * (w * q + z * p - x * r)
    ds[9] = 0.5 * (w * r + x * q - y * p)
    ds[10] = (tx - (izz - iyy) * q * r) * veh[V_INV_IXX]
    ds[11] = (ty - (ixx - izz) * p * r) * veh[V_INV_IYY]
    ds[12] = (tz - (iyy - ixx) * p * q) * veh[V_INV_IZZ]
    _motor_lag(s, cmd, veh, ds)


@jit_inline
def derivative_paper(s, cmd, wind, veh, ds):
    """Time derivative of the paper's simplified model (eqs. 15 and 17), with wind drag.

    The gyroscopic terms carry the rigid body's signs, not eq. (15)'s (see the errata)."""
    inv_m, drag = veh[V_INV_M], veh[V_DRAG]
    ixx, iyy, izz = veh[V_IXX], veh[V_IYY], veh[V_IZZ]
    u, tau_phi, tau_theta, tau_psi = motor_wrench(s, veh)
    phi, theta = s[6], s[7]
    dphi, dtheta, dpsi = s[9], s[10], s[11]
    ax, ay, az = s[3] - wind[0], s[4] - wind[1], s[5] + wind[2]
    dv = drag * math.sqrt(ax * ax + ay * ay + az * az)
    for i in range(3):
        ds[i] = s[3 + i]
    ds[3] = (-u * math.sin(theta) - dv * ax) * inv_m
    ds[4] = (u * math.cos(theta) * math.sin(phi) - dv * ay) * inv_m
    ds[5] = (u * math.cos(theta) * math.cos(phi) - dv * az) * inv_m - GRAVITY
    ds[6], ds[7], ds[8] = dphi, dtheta, dpsi
    # gyroscopic terms with the rigid body's signs (Euler's equations); eq. (15) prints the
    # pitch and yaw terms with the opposite sign (docs/paper-errata.md)
    ds[9] = (dtheta * dpsi * (iyy - izz) + tau_phi) * veh[V_INV_IXX]
    ds[10] = (dphi * dpsi * (izz - ixx) + tau_theta) * veh[V_INV_IYY]
    ds[11] = (dphi * dtheta * (ixx - iyy) + tau_psi) * veh[V_INV_IZZ]
    ds[12] = 0.0
    _motor_lag(s, cmd, veh, ds)


@jit_inline
def _motor_lag(s, cmd, veh, ds):
    inv_tau = veh[V_INV_TAU]
    for i in range(4):
        ds[13 + i] = (cmd[i] - s[13 + i]) * inv_tau


@jit_inline
def _derivative(model, s, cmd, wind, veh, ds):
    if model == MODEL_FULL:
        derivative_full(s, cmd, wind, veh, ds)
    else:
        derivative_paper(s, cmd, wind, veh, ds)


@jit
def rk4_step(model, s, cmd, wind, veh, dt, k1, k2, k3, k4, tmp):
    """Advance ``s`` in place by one RK4 step of ``dt`` [s].

    ``k1`` ... ``k4`` and ``tmp`` are scratch arrays of the state's size, passed in so that no
    array is created per step (that costs more than the arithmetic).
    """
    _derivative(model, s, cmd, wind, veh, k1)
    for i in range(STATE_SIZE):
        tmp[i] = s[i] + 0.5 * dt * k1[i]
    _derivative(model, tmp, cmd, wind, veh, k2)
    for i in range(STATE_SIZE):
        tmp[i] = s[i] + 0.5 * dt * k2[i]
    _derivative(model, tmp, cmd, wind, veh, k3)
    for i in range(STATE_SIZE):
        tmp[i] = s[i] + dt * k3[i]
    _derivative(model, tmp, cmd, wind, veh, k4)
    for i in range(STATE_SIZE):
        s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    if model == MODEL_FULL:
        norm = math.sqrt(s[6] * s[6] + s[7] * s[7] + s[8] * s[8] + s[9] * s[9])
        for i in range(6, 10):
            s[i] /= norm
    if veh[V_INV_TAU] == 0.0:
        for i in range(4):
            s[13 + i] = cmd[i]


@jit
def quat_to_euler(w, x, y, z):
    """ZYX Euler angles of a quaternion (same arithmetic as :func:`flightlab.frames.quaternion_to_euler`)."""
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(max(2.0 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


@jit
def true_state(model, s, paper, truth):
    """Paper-frame state (12) and the NED truth record (pos, vel, q, body rates: 13) of ``s``."""
    if model == MODEL_FULL:
        paper[0], paper[1], paper[2] = s[0], s[1], -s[2]
        paper[3], paper[4], paper[5] = s[3], s[4], -s[5]
        paper[6], paper[7], paper[8] = quat_to_euler(s[6], s[7], s[8], s[9])
        paper[9], paper[10], paper[11] = s[10], s[11], s[12]
        for i in range(13):
            truth[i] = s[i]
    else:
        phi, theta = s[6], s[7]
        for i in range(9):
            paper[i] = s[i]
        dphi, dtheta, dpsi = s[9], s[10], s[11]
        paper[9] = dphi - math.sin(theta) * dpsi
        paper[10] = math.cos(phi) * dtheta + math.sin(phi) * math.cos(theta) * dpsi
        paper[11] = -math.sin(phi) * dtheta + math.cos(phi) * math.cos(theta) * dpsi
        truth[0], truth[1], truth[2] = s[0], s[1], -s[2]
        truth[3], truth[4], truth[5] = s[3], s[4], -s[5]
        euler_to_quat(s[6], s[7], s[8], truth[6:10])
        truth[10], truth[11], truth[12] = paper[9], paper[10], paper[11]


def initial_state(model: int, thrust_per_motor: float, position=(0.0, 0.0, 0.0)) -> np.ndarray:
    """State at rest at a paper-frame position, level, motors at the given thrust [N]."""
    s = np.zeros(STATE_SIZE)
    if model == MODEL_FULL:
        s[0], s[1], s[2] = position[0], position[1], -position[2]
        s[6] = 1.0
    else:
        s[0:3] = position
    s[13:17] = thrust_per_motor
    return s
