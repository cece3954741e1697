"""Vehicle parameters, the PX4 quad-X mixer, the PX4 thrust curve and PWM mapping.

Motor order and geometry follow PX4's quad X (FRD body): 1 front-right CCW, 2 rear-left CCW,
3 front-left CW, 4 rear-right CW. A CCW rotor's drag turns the body clockwise seen from
above, which is positive yaw in FRD.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightlab.jit import jit

GRAVITY = 9.80665
"""Standard gravity [m/s^2]."""


@dataclass(frozen=True)
class Vehicle:
    """Quadrotor parameters (defaults: the paper's 1.3 kg, 550 mm quad X with 10x4.5 props).

    Attributes
    ----------
    mass : float
        [kg], from the paper.
    ixx, iyy, izz : float
        Principal moments of inertia [kg m^2], from the paper (0.0023 is small for a 550 mm
        frame; a CAD estimate).
    arm : float
        Centre-to-motor distance [m] (550 mm diagonal / 2).
    lever : float
        Roll and pitch lever of each motor, arm / sqrt(2) [m].
    k_thrust : float
        Rotor thrust coefficient [N/(rad/s)^2] (10x4.5 prop).
    k_drag : float
        Rotor drag-torque coefficient [N m/(rad/s)^2].
    thrust_max : float
        Maximum thrust per motor [N] (4S battery).
    motor_tau : float
        First-order rotor lag time constant [s].
    drag : float
        Quadratic body drag coefficient, force = -drag |v_air| v_air [N/(m/s)^2].
    thr_mdl_fac : float
        PX4 THR_MDL_FAC: rel_thrust = f x^2 + (1 - f) x, x the normalised command.
    pwm_min, pwm_max : float
        PWM at zero and full command [us].
    """

    mass: float = 1.3
    ixx: float = 0.0023
    iyy: float = 0.0023
    izz: float = 0.0054
    arm: float = 0.275
    lever: float = 0.275 / np.sqrt(2.0)
    k_thrust: float = 1.29e-5
    k_drag: float = 2.09e-7
    thrust_max: float = 10.0
    motor_tau: float = 0.03
    drag: float = 0.05
    thr_mdl_fac: float = 0.0
    pwm_min: float = 1000.0
    pwm_max: float = 2000.0

    @property
    def yaw_per_newton(self) -> float:
        """Yaw torque per newton of rotor thrust, k_drag / k_thrust [m]."""
        return self.k_drag / self.k_thrust

    @property
    def hover_thrust(self) -> float:
        """Thrust per motor in hover [N]."""
        return self.mass * GRAVITY / 4.0

    def mixer(self) -> np.ndarray:
        """Matrix M with [thrust, tau_roll, tau_pitch, tau_yaw] = M @ motor thrusts [N, N m]."""
        return mixer_matrix(self.lever, self.yaw_per_newton)

    def max_torques(self) -> tuple[float, float]:
        """Full differential authority: (roll/pitch [N m], yaw [N m])."""
        return 2.0 * self.lever * self.thrust_max, 2.0 * self.yaw_per_newton * self.thrust_max


def mixer_matrix(lever: float, yaw_per_newton: float) -> np.ndarray:
    """PX4 quad-X mixer: rows thrust, roll, pitch, yaw torque; columns motors 1-4."""
    return np.array([
        [1.0, 1.0, 1.0, 1.0],
        [-lever, lever, lever, -lever],
        [lever, -lever, lever, -lever],
        [yaw_per_newton, yaw_per_newton, -yaw_per_newton, -yaw_per_newton],
    ])


@jit
def allocate(thrust, tau_roll, tau_pitch, tau_yaw, lever, yaw_per_newton, thrust_max, out):
    """Motor thrusts for a wrench, saturating so that roll and pitch keep their authority.

    Priority: roll/pitch first (scaled down together only if they alone exceed the motor
    range), then collective thrust (shifted to fit), then yaw (scaled to fit).

    Parameters
    ----------
    thrust : float
        Collective thrust [N].
    tau_roll, tau_pitch, tau_yaw : float
        Body torques [N m].
    lever, yaw_per_newton, thrust_max : float
        Mixer geometry [m], [m] and motor limit [N].
    out : ndarray, shape (4,)
        Receives the motor thrusts [N], each in [0, thrust_max].
    """
    r = tau_roll / (4.0 * lever)
    p = tau_pitch / (4.0 * lever)
    y = tau_yaw / (4.0 * yaw_per_newton)
    rp = np.array([-r + p, r - p, r + p, -r - p])
    yw = np.array([y, y, -y, -y])
    span = rp.max() - rp.min()
    if span > thrust_max:
        rp *= thrust_max / span
    base = thrust / 4.0
    base = min(max(base, -rp.min()), thrust_max - rp.max())
    scale = 1.0
    for i in range(4):
        total = base + rp[i] + yw[i]
        if total > thrust_max and yw[i] > 0.0:
            scale = min(scale, (thrust_max - base - rp[i]) / yw[i])
        elif total < 0.0 and yw[i] < 0.0:
            scale = min(scale, (base + rp[i]) / -yw[i])
    scale = max(scale, 0.0)
    for i in range(4):
        out[i] = min(max(base + rp[i] + scale * yw[i], 0.0), thrust_max)


def thrust_to_command(rel_thrust, thr_mdl_fac: float):
    """Invert PX4's thrust curve: normalised command x for relative thrust r in [0, 1].

    ``r = f x^2 + (1 - f) x``, so ``x = (-(1 - f) + sqrt((1 - f)^2 + 4 f r)) / (2 f)``.
    """
    r = np.clip(np.asarray(rel_thrust, dtype=np.float64), 0.0, 1.0)
    f = thr_mdl_fac
    if f == 0.0:
        return r
    return (-(1.0 - f) + np.sqrt((1.0 - f) ** 2 + 4.0 * f * r)) / (2.0 * f)


def command_to_thrust(command, thr_mdl_fac: float):
    """PX4's thrust curve: relative thrust for a normalised command x in [0, 1]."""
    x = np.clip(np.asarray(command, dtype=np.float64), 0.0, 1.0)
    return thr_mdl_fac * x * x + (1.0 - thr_mdl_fac) * x


def motor_pwm(motor_thrust, vehicle: Vehicle):
    """PWM [us] for motor thrusts [N] through the thrust curve."""
    x = thrust_to_command(np.asarray(motor_thrust) / vehicle.thrust_max, vehicle.thr_mdl_fac)
    return vehicle.pwm_min + (vehicle.pwm_max - vehicle.pwm_min) * x


def pwm_to_thrust(pwm, vehicle: Vehicle):
    """Motor thrust [N] for PWM [us] (inverse of :func:`motor_pwm`)."""
    x = (np.asarray(pwm, dtype=np.float64) - vehicle.pwm_min) / (vehicle.pwm_max - vehicle.pwm_min)
    return vehicle.thrust_max * command_to_thrust(x, vehicle.thr_mdl_fac)


def channel_percent(thrust, tau_roll, tau_pitch, tau_yaw, vehicle: Vehicle) -> dict[str, np.ndarray]:
    """The paper's Fig. 7 "control signal percent" per channel.

    Altitude: collective thrust over 4 T_max; pitch, roll, yaw: torque over the channel's full
    differential authority (:meth:`Vehicle.max_torques`), signed.

    Returns
    -------
    dict
        ``altitude``, ``pitch``, ``yaw``, ``roll`` in percent.
    """
    rp_max, yaw_max = vehicle.max_torques()
    return {
        "altitude": 100.0 * np.asarray(thrust) / (4.0 * vehicle.thrust_max),
        "pitch": 100.0 * np.asarray(tau_pitch) / rp_max,
        "yaw": 100.0 * np.asarray(tau_yaw) / yaw_max,
        "roll": 100.0 * np.asarray(tau_roll) / rp_max,
    }


@jit
def allocate_rows(wrenches, lever, yaw_per_newton, thrust_max, out):
    """:func:`allocate` for each row of ``wrenches`` (n, 4); NaN rows give NaN motors."""
    for k in range(wrenches.shape[0]):
        if np.isnan(wrenches[k, 0]):
            out[k, :] = np.nan
        else:
            allocate(wrenches[k, 0], wrenches[k, 1], wrenches[k, 2], wrenches[k, 3], lever,
                     yaw_per_newton, thrust_max, out[k])
