"""PX4's reference airframe, the x500 of PX4's simulation, and how much more authority a vehicle has.

PX4's rate gains act on normalised torque (:mod:`flightlab.control.px4.allocation`): torque 1 is
what the allocator's normalisation makes it, so the same gain gives a vehicle with more torque
per inertia a faster rate loop. ``MC_*RATE_K``, the global gain of PX4's rate controllers,
scales P, I and D together for exactly that. :func:`rate_gain_scales` gives the K per axis that
makes a vehicle's angular acceleration per unit torque setpoint equal to the x500's, on which
PX4's simulation flies its defaults.

Source: PX4/PX4-gazebo-models at 008216ec (``models/x500_base/model.sdf``: mass, inertia, rotor
positions) and 0f0e45da (``models/x500/model.sdf``: ``motorConstant`` 8.54858e-06 N/(rad/s)^2,
``maxRotVelocity`` 1000 rad/s, ``momentConstant`` 0.016 m).
"""
from __future__ import annotations

import numpy as np

from flightlab.control.px4.allocation import effectiveness, mixing_matrix

X500_INERTIA = (0.02166666666666667, 0.02166666666666667, 0.04000000000000001)
"""x500 body inertia about x, y, z [kg m^2]."""

X500_ROTOR_OFFSET = 0.174
"""x500 rotor offset along x and along y from the centre [m] (quad-X)."""

X500_MAX_THRUST = 8.54858e-06 * 1000.0 ** 2
"""x500 rotor thrust at its maximum speed [N]: motorConstant x maxRotVelocity^2 = 8.55 N."""

X500_MOMENT = 0.016
"""x500 rotor yaw moment per newton of thrust [m]."""


def x500_rotors() -> np.ndarray:
    """(4, 8) x500 rotors as PX4's CA_ROTORi_* (PX, PY, PZ [m], AX, AY, AZ, CT [N], KM [m])."""
    d = X500_ROTOR_OFFSET
    xy = ((d, d), (-d, -d), (d, -d), (-d, d))
    return np.array([[x, y, 0.0, 0.0, 0.0, -1.0, X500_MAX_THRUST, km]
                     for (x, y), km in zip(xy, (X500_MOMENT, X500_MOMENT, -X500_MOMENT, -X500_MOMENT))])


def acceleration_per_unit_torque(rotors: np.ndarray, inertia) -> np.ndarray:
    """(3,) angular acceleration [rad/s^2] of a normalised torque setpoint of 1 per axis (roll,
    pitch, yaw): the torque the allocator's normalisation gives it over the axis' inertia."""
    effect = effectiveness(rotors)
    return np.diag(effect @ mixing_matrix(effect))[0:3] / np.asarray(inertia, dtype=np.float64)


def rate_gain_scales(rotors: np.ndarray, inertia) -> np.ndarray:
    """(3,) MC_ROLLRATE_K, MC_PITCHRATE_K, MC_YAWRATE_K that give a vehicle of ``rotors`` and
    ``inertia`` [kg m^2] the x500's angular acceleration per unit torque setpoint."""
    return acceleration_per_unit_torque(x500_rotors(), X500_INERTIA) / acceleration_per_unit_torque(rotors, inertia)
