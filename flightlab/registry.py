"""Every controller flightlab knows, in one table: what the simulator, replay, tuner, gain
files, analysis and reports read about it.

An entry names the controller, declares where its parameters come from, the signals it logs,
the gain-set sections that configure it, its default gain set, the gains the tuner searches
and the phrase the report's captions use. The table's order is the display order (the
paper's: BS+SMC first). This module holds data only: it imports no numerical code, so the
command line can list the controllers without loading numpy.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from flightlab.errors import ConfigError


class ParameterSource(Protocol):
    """Where a controller's parameters come from; ``layout`` names them in order."""

    layout: tuple[str, ...]


@dataclass(frozen=True)
class LogParameters:
    """Parameters a log carries: PX4's own, read from the log (PX4's defaults where it lacks one).

    A controller with this source is replayed stage by stage against what the firmware
    logged (:mod:`flightlab.analysis.px4_replay`).

    Attributes
    ----------
    layout : tuple of str
        The parameter families it reads (PX4 parameter names, ``*`` for an axis or index).
    """

    layout: tuple[str, ...]


@dataclass(frozen=True)
class KernelVector:
    """Parameters of a compiled per-step kernel: one float64 vector in ``layout`` order.

    Attributes
    ----------
    kernel_id : int
        The kernel's id in :func:`flightlab.control.controllers.step_kernel` (compiled loops
        take the id, not the kernel function).
    layout : tuple of str
        Names of the vector's entries, in order.
    log : LogParameters or None
        For a controller that also runs on board: the parameters its stage replay reads from a
        log (None: the kernel is its only form).
    """

    kernel_id: int
    layout: tuple[str, ...]
    log: LogParameters | None = None


@dataclass(frozen=True)
class ControllerSpec:
    """One controller.

    Attributes
    ----------
    name : str
        The controller's name: gain files, log metadata, group labels, the command line.
    parameters : ParameterSource
        Where its parameters come from (:class:`KernelVector` for a compiled kernel; a
        controller set by other means declares its own source).
    signals : tuple of str
        Names of the controller-specific output slots it logs (4 on, after thrust and torques).
    gain_sections : tuple of str
        The sections of its gain-set TOML files (fields of
        :class:`~flightlab.control.gains.GainSet`).
    default_gains : str or None
        The gain-set preset used when none is given (None: set by other means).
    free_gains : tuple of (str, tuple of str)
        The gains the tuner searches: a name and the gain-set fields it sets (several when
        tied).
    phrase : str
        How the report's figure captions name it.
    loop_rates : str
        At what rates its loops run in the simulator (findings state it beside a comparison).
    sliding_surface : tuple of (str, str) or None
        For a sliding-mode law: the logged signal that is its sliding variable S and the gain-set
        field (dotted path) of its boundary layer Phi, in the units of S (None: no sliding mode).
    """

    name: str
    parameters: ParameterSource
    signals: tuple[str, ...]
    gain_sections: tuple[str, ...]
    default_gains: str | None
    free_gains: tuple[tuple[str, tuple[str, ...]], ...]
    phrase: str
    loop_rates: str = "every loop at the control rate, 100 Hz"
    sliding_surface: tuple[str, str] | None = None

    @property
    def kernel_id(self) -> int | None:
        """The compiled kernel's id, or None for a controller that is not a compiled kernel."""
        return getattr(self.parameters, "kernel_id", None)

    @property
    def simulated(self) -> bool:
        """Whether the simulator can fly it (a compiled kernel)."""
        return self.kernel_id is not None

    @property
    def log_parameters(self) -> LogParameters | None:
        """What its stage replay reads from a log's parameters, or None if it has no such replay."""
        source = self.parameters
        return source if isinstance(source, LogParameters) else getattr(source, "log", None)


CHAIN_FIELDS = ("alpha1", "k1", "beta1", "k2", "beta2", "k3", "beta3")
"""Order of one backstepping chain's gains inside a parameter vector."""

BS_SMC_PARAMETERS = (
    ("mass", "gravity", "ixx", "iyy", "izz", "dt", "thrust_filter_s", "thrust_floor")
    + tuple(f"x_{f}" for f in CHAIN_FIELDS) + tuple(f"y_{f}" for f in CHAIN_FIELDS)
    + ("yaw_alpha", "yaw_k", "tilt_saturation", "angle_limit", "heading_frame",
       "rho", "big_r", "gamma", "eps", "boundary_layer", "cos_floor", "feedforward", "surface",
       "thrust_min", "thrust_max", "torque_rp_max", "torque_yaw_max",
       "ki_xy", "integral_limit_xy", "ki_z", "integral_limit_z"))
"""Layout of :func:`~flightlab.control.controllers.bs_smc_step`'s parameter vector (units as in
the gain set and Vehicle; the integral gains are 0 with ``integral = "off"``)."""

PD_PARAMETERS = ("mass", "gravity", "ixx", "iyy", "izz", "kp_xy", "kd_xy", "kp_z", "kd_z",
                 "kp_att", "kd_att", "kp_yaw", "kd_yaw", "tilt_limit", "cos_floor",
                 "thrust_min", "thrust_max", "torque_rp_max", "torque_yaw_max",
                 "dt", "ki_xy", "ki_z", "integral_limit")
"""Layout of :func:`~flightlab.control.controllers.pd_step`'s parameter vector (the integral gains
are 0 with ``integral = "off"``)."""

_CHAIN_GAINS = ("alpha1", "k1", "alpha2", "k2", "alpha3", "k3")

PX4_GAINS = (
    "MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_XY_VEL_I_ACC", "MPC_XY_VEL_D_ACC",
    "MPC_Z_VEL_P_ACC", "MPC_Z_VEL_I_ACC", "MPC_Z_VEL_D_ACC", "MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP",
    "MPC_Z_VEL_MAX_DN", "MPC_TILTMAX_AIR", "MPC_THR_MIN", "MPC_THR_MAX", "MPC_THR_HOVER", "MPC_USE_HTE",
    "MPC_THR_XY_MARG", "MPC_ACC_DECOUPLE", "MPC_VELD_LP",
    "MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P", "MC_YAW_WEIGHT",
    "MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX",
    "MC_ROLLRATE_P", "MC_ROLLRATE_I", "MC_ROLLRATE_D", "MC_ROLLRATE_FF", "MC_ROLLRATE_K", "MC_RR_INT_LIM",
    "MC_PITCHRATE_P", "MC_PITCHRATE_I", "MC_PITCHRATE_D", "MC_PITCHRATE_FF", "MC_PITCHRATE_K", "MC_PR_INT_LIM",
    "MC_YAWRATE_P", "MC_YAWRATE_I", "MC_YAWRATE_D", "MC_YAWRATE_FF", "MC_YAWRATE_K", "MC_YR_INT_LIM",
    "MC_YAW_TQ_CUTOFF", "MC_AIRMODE", "IMU_GYRO_RATEMAX", "IMU_GYRO_CUTOFF", "IMU_DGYRO_CUTOFF")
"""The PX4 parameters of a ``px4`` gain set (the ``[px4]`` section), in PX4's units (deg, deg/s,
normalised thrust and torque, Hz)."""

PX4_SIGNALS = ("roll_rate_setpoint", "pitch_rate_setpoint", "yaw_rate_setpoint", "thrust_setpoint",
               "attitude_setpoint_w", "attitude_setpoint_x", "attitude_setpoint_y", "attitude_setpoint_z",
               "rate_integral_roll", "rate_integral_pitch", "rate_integral_yaw",
               "velocity_setpoint_n", "velocity_setpoint_e", "velocity_setpoint_d",
               "acceleration_setpoint_n", "acceleration_setpoint_e", "acceleration_setpoint_d",
               "thrust_n", "thrust_e", "thrust_d",
               "gyro_filtered_roll", "gyro_filtered_pitch", "gyro_filtered_yaw",
               "gyro_derivative_roll", "gyro_derivative_pitch", "gyro_derivative_yaw",
               "torque_setpoint_roll", "torque_setpoint_pitch", "torque_setpoint_yaw")
"""What PX4's cascade logs each step (output slots 4 on), as PX4 publishes it: the rates setpoint
[rad/s] and collective thrust [normalised] (vehicle_rates_setpoint), the attitude setpoint
quaternion (vehicle_attitude_setpoint.q_d), the rate integrators after the step's update
(rate_ctrl_status), the position loop's velocity and acceleration setpoints and thrust vector
(vehicle_local_position_setpoint, NED), the gyro sample the rate loop ran on, filtered
(IMU_GYRO_CUTOFF) and differentiated (IMU_DGYRO_CUTOFF) (vehicle_angular_velocity xyz and
xyz_derivative), and the rate loop's torque setpoint [normalised] (vehicle_torque_setpoint)."""

PX4_PARAMETERS = (
    ("dt",) + PX4_GAINS + ("hover_thrust",)
    + tuple(f"mix_{i}_{j}" for i in range(4) for j in range(6))
    + tuple(f"allocated_{j}_{i}" for j in range(3) for i in range(4))
    + tuple(f"wrench_{j}_{i}" for j in range(4) for i in range(4)))
"""Layout of :func:`~flightlab.control.px4.kernel.px4_step`'s parameter vector: the control period [s],
the gain set's PX4 parameters (angles and rates converted to rad and rad/s), the hover thrust the
position loop uses [normalised], PX4's normalised mixing matrix (4 rotors x roll, pitch, yaw
torque, thrust x, y, z), the normalised torque the rotor commands give (its pseudo-inverse, 3 x 4)
and the vehicle's wrench per unit rotor command (roll, pitch, yaw torque [N m], thrust [N]; 4 x 4)."""

PX4_CASCADE = "px4"
"""PX4's cascade: simulated by its compiled kernel and replayed from a log's own parameters."""

CONTROLLERS: tuple[ControllerSpec, ...] = (
    ControllerSpec(
        name="bs-smc", parameters=KernelVector(0, BS_SMC_PARAMETERS),
        signals=("smc_surface", "thrust_filtered", "kappa1_x", "kappa1_y"),
        gain_sections=("backstepping", "sliding_mode"), default_gains="fair-bs-smc",
        free_gains=tuple((f, (f"backstepping.x.{f}", f"backstepping.y.{f}")) for f in _CHAIN_GAINS)
        + tuple((f, (f"sliding_mode.{f}",)) for f in ("rho", "R", "boundary_layer")),
        phrase="the BS and SM controllers", sliding_surface=("smc_surface", "sliding_mode.boundary_layer")),
    ControllerSpec(
        name="pd", parameters=KernelVector(1, PD_PARAMETERS),
        signals=("roll_desired", "pitch_desired", "accel_x_desired", "accel_y_desired"),
        gain_sections=("pd",), default_gains="fair-pd",
        free_gains=tuple((f, (f"pd.{f}",)) for f in ("kp_xy", "kd_xy", "kp_z", "kd_z", "kp_att", "kd_att")),
        phrase="a PD controller"),
    ControllerSpec(
        name=PX4_CASCADE, parameters=KernelVector(2, PX4_PARAMETERS, log=LogParameters(
            ("MC_*RATE_P", "MC_*RATE_I", "MC_*RATE_D", "MC_*RATE_FF", "MC_*RATE_K", "MC_*R_INT_LIM",
             "MC_*_P", "MC_YAW_WEIGHT", "MC_*RATE_MAX", "MC_AIRMODE", "MC_BAT_SCALE_EN", "MC_YAW_TQ_CUTOFF",
             "CA_ROTOR_COUNT", "CA_ROTOR*_P*", "CA_ROTOR*_CT", "CA_ROTOR*_KM", "THR_MDL_FAC",
             "PWM_MAIN_FUNC*", "PWM_MAIN_MIN*", "PWM_MAIN_MAX*", "PWM_MAIN_DIS*"))),
        signals=PX4_SIGNALS,
        gain_sections=("px4",), default_gains="px4-default",
        free_gains=tuple((f, (f"px4.{f}",)) for f in ("MPC_XY_P", "MPC_XY_VEL_P_ACC", "MPC_Z_P", "MPC_Z_VEL_P_ACC"))
        + (("MC_ROLL_P", ("px4.MC_ROLL_P", "px4.MC_PITCH_P")),
           ("MC_ROLLRATE_P", ("px4.MC_ROLLRATE_P", "px4.MC_PITCHRATE_P"))),
        phrase="PX4's multicopter cascade",
        loop_rates="position and attitude at 100 Hz, the rate loop on the gyro at IMU_GYRO_RATEMAX "
                   "(250 Hz in px4-default)"),
)
"""The controllers, in display order. The x and y chains' tuned gains are tied (the vehicle is
symmetric); yaw gains, limits, the SMC exponent, eps and the guards stay as in the starting set."""

NAMES = tuple(c.name for c in CONTROLLERS)
"""Controller names in display order."""

SIMULATED = tuple(c.name for c in CONTROLLERS if c.simulated)
"""Names of the controllers the simulator flies (and the tuner tunes), in display order."""

FALLBACK = SIMULATED[0]
"""The controller replayed for a log or group whose label names no known controller."""

_BY_NAME = {c.name: c for c in CONTROLLERS}


def names_text(joiner: str = " or ", names: tuple[str, ...] = NAMES) -> str:
    """Controller names joined for help texts and messages (``bs-smc or pd``)."""
    return joiner.join(names)


def controller(name: str) -> ControllerSpec:
    """The entry of controller ``name``; ConfigError for an unknown name."""
    if name not in _BY_NAME:
        raise ConfigError(None, f"unknown controller {name!r} ({names_text()})")
    return _BY_NAME[name]


def simulated(name: str) -> ControllerSpec:
    """The entry of controller ``name`` if the simulator flies it; ConfigError otherwise."""
    spec = controller(name)
    if not spec.simulated:
        raise ConfigError(None, f"controller {name!r} is replayed from a log's parameters, not simulated "
                                f"({names_text(names=SIMULATED)})")
    return spec


def controller_for(label: str | None) -> str:
    """``label`` if it names a simulated controller, else :data:`FALLBACK` (what a report replays)."""
    return label if label in SIMULATED else FALLBACK


def ordered(labels) -> list[str]:
    """Controllers first in display order (the paper's), other labels after, alphabetically."""
    return [g for g in NAMES if g in labels] + sorted(g for g in labels if g not in _BY_NAME)
