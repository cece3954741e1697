"""The two controllers behind one interface, as compiled per-step kernels.

Both kernels take the measured state and the reference as float64 vectors holding
float32 values (a flight controller's inputs), so a replay of logged float32 data
reproduces the commands exactly.

State vector (paper frame): ``x y z vx vy vz roll pitch yaw p q r`` ([m], [m/s], [rad],
body rates [rad/s]). Reference vector: ``x y z vx vy vz ax ay az yaw yawrate yawacc``.
Output vector: ``thrust [N], tau_roll, tau_pitch, tau_yaw [N m]`` followed by four
controller-specific signals (:data:`SIGNALS`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightlab.control._jit import jit
from flightlab.control.backstepping import chain_law, lyapunov_weights, yaw_law
from flightlab.control.gains import DEFAULT_GAINS, GainSet, load_gains
from flightlab.control.sliding_mode import smc_thrust, surface
from flightlab.errors import ConfigError
from flightlab.vehicle import GRAVITY, Vehicle

STATE_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r")
REFERENCE_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "yawrate", "yawacc")
OUTPUT_FIELDS = ("thrust", "tau_roll", "tau_pitch", "tau_yaw")
N_OUT = 8
SIGNALS = {
    "bs-smc": ("smc_surface", "thrust_filtered", "kappa1_x", "kappa1_y"),
    "pd": ("roll_desired", "pitch_desired", "accel_x_desired", "accel_y_desired"),
}
"""Names of output slots 4-7 per controller."""

CONTROL_PERIOD = 0.01
"""Controller period [s] (the paper's T = 0.01 s on a Pixhawk)."""


@jit
def euler_rates(roll, pitch, p, q, r):
    """Euler-angle rates (roll', pitch', yaw') [rad/s] from FRD body rates [rad/s]."""
    sr, cr = math.sin(roll), math.cos(roll)
    cp = max(math.cos(pitch), 1e-3)
    tp = math.sin(pitch) / cp
    return p + tp * (q * sr + r * cr), q * cr - r * sr, (q * sr + r * cr) / cp


@jit
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@jit
def _clip(v, lim):
    return min(max(v, -lim), lim)


@jit
def _heading_errors(st, rf, heading):
    c, s = (math.cos(st[8]), math.sin(st[8])) if heading else (1.0, 0.0)
    dx, dy = st[0] - rf[0], st[1] - rf[1]
    dvx, dvy = st[3] - rf[3], st[4] - rf[4]
    return (c * dx + s * dy, -s * dx + c * dy, c * dvx + s * dvy, -s * dvx + c * dvy,
            c * rf[6] + s * rf[7], -s * rf[6] + c * rf[7])


@jit
def _reference_missing(rf):
    for i in (0, 1, 2, 9):
        if math.isnan(rf[i]):
            return True
    return False


@jit
def bs_smc_step(st, rf, prm, mem, out):
    """One step of backstepping (x-theta, y-phi, yaw) + terminal SMC (altitude).

    ``prm`` is laid out by :func:`bs_smc_parameters`; ``mem[0]`` holds the low-passed
    thrust [N]. A missing position or yaw reference gives NaN outputs.
    """
    if _reference_missing(rf):
        out[:] = np.nan
        return
    m, g, ixx, iyy, izz, dt, tau_f, floor = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7]
    roll, pitch = st[6], st[7]
    roll_dot, pitch_dot, yaw_dot = euler_rates(roll, pitch, st[9], st[10], st[11])
    u = smc_thrust(st[2] - rf[2], st[5] - rf[5], rf[8], roll, pitch, m, g, prm[28], prm[29],
                   prm[27], prm[30], prm[31], prm[32], prm[33] > 0.5, prm[34], prm[35])
    mem[0] += dt / (tau_f + dt) * (u - mem[0])
    u_used = max(mem[0], floor * m * g)
    ex, ey, evx, evy, axr, ayr = _heading_errors(st, rf, prm[26] > 0.5)
    limit = prm[25]
    theta = _clip(pitch, limit)
    phi = _clip(roll, limit)
    acc_pitch, k1x, _, _ = chain_law(ex, evx, theta, pitch_dot, -u_used / m, -axr,
                                     prm[8], prm[9], prm[10], prm[11], prm[12], prm[13], prm[14], prm[24])
    acc_roll, k1y, _, _ = chain_law(ey, evy, phi, roll_dot, u_used * math.cos(theta) / m, -ayr,
                                    prm[15], prm[16], prm[17], prm[18], prm[19], prm[20], prm[21], prm[24])
    acc_yaw = yaw_law(_wrap(st[8] - rf[9]), yaw_dot - rf[10], rf[11], prm[22], prm[23])
    k1c, k2c, k3c = (iyy - ixx) / izz, (ixx - izz) / iyy, (iyy - izz) / ixx
    out[0] = u
    out[1] = _clip(ixx * (acc_roll - k3c * pitch_dot * yaw_dot), prm[36])
    out[2] = _clip(iyy * (acc_pitch - k2c * roll_dot * yaw_dot), prm[36])
    out[3] = _clip(izz * (acc_yaw - k1c * roll_dot * pitch_dot), prm[37])
    out[4] = surface(st[2] - rf[2], st[5] - rf[5], prm[28], prm[29], prm[30])[0]
    out[5] = u_used
    out[6] = k1x
    out[7] = k1y


@jit
def pd_step(st, rf, prm, mem, out):
    """One step of the cascaded PD baseline (position -> attitude -> torque).

    ``prm`` is laid out by :func:`pd_parameters`; ``mem`` is unused (stateless).
    """
    if _reference_missing(rf):
        out[:] = np.nan
        return
    m, g, ixx, iyy, izz = prm[0], prm[1], prm[2], prm[3], prm[4]
    roll, pitch = st[6], st[7]
    roll_dot, pitch_dot, yaw_dot = euler_rates(roll, pitch, st[9], st[10], st[11])
    ex, ey, evx, evy, axr, ayr = _heading_errors(st, rf, True)
    ax = axr - prm[5] * ex - prm[6] * evx
    ay = ayr - prm[5] * ey - prm[6] * evy
    az = rf[8] - prm[7] * (st[2] - rf[2]) - prm[8] * (st[5] - rf[5])
    lift = max(g + az, 0.1 * g)
    pitch_d = _clip(-math.atan2(ax, lift), prm[13])
    roll_d = _clip(math.atan2(ay * math.cos(pitch_d), lift), prm[13])
    cc = max(math.cos(roll) * math.cos(pitch), prm[14])
    out[0] = min(max(m * (g + az) / cc, prm[15]), prm[16])
    out[1] = _clip(ixx * (prm[9] * (roll_d - roll) - prm[10] * roll_dot), prm[17])
    out[2] = _clip(iyy * (prm[9] * (pitch_d - pitch) - prm[10] * pitch_dot), prm[17])
    out[3] = _clip(izz * (prm[11] * _wrap(rf[9] - st[8]) + prm[12] * (rf[10] - yaw_dot)), prm[18])
    out[4] = roll_d
    out[5] = pitch_d
    out[6] = ax
    out[7] = ay


@jit
def run_kernel(kernel, states, refs, prm, mem, outs):
    """Run a step kernel over rows of states and references (one row per control period)."""
    for k in range(states.shape[0]):
        kernel(states[k], refs[k], prm, mem, outs[k])


def _limits(vehicle: Vehicle) -> list[float]:
    rp_max, yaw_max = vehicle.max_torques()
    return [0.0, 4.0 * vehicle.thrust_max, rp_max, yaw_max]


def bs_smc_parameters(gains: GainSet, vehicle: Vehicle, dt: float) -> np.ndarray:
    """Parameter vector of :func:`bs_smc_step` for a gain set and vehicle."""
    bs, smc = gains.backstepping, gains.sliding_mode
    prm = [vehicle.mass, GRAVITY, vehicle.ixx, vehicle.iyy, vehicle.izz, dt, bs.thrust_filter_s, bs.thrust_floor]
    for chain in (bs.x, bs.y):
        beta1, beta2, beta3 = lyapunov_weights(chain.alpha2, chain.alpha3, bs.lyapunov_weights)
        prm += [chain.alpha1, chain.k1, beta1, chain.k2, beta2, chain.k3, beta3]
    prm += [bs.yaw_alpha, bs.yaw_k, math.sin(math.radians(bs.tilt_saturation_deg)),
            math.radians(bs.angle_limit_deg), float(bs.heading_frame),
            smc.rho, smc.R, smc.p / smc.q, smc.eps, smc.boundary_layer, smc.cos_floor,
            float(smc.form == "feedforward")]
    return np.array(prm + _limits(vehicle), dtype=np.float64)


def pd_parameters(gains: GainSet, vehicle: Vehicle) -> np.ndarray:
    """Parameter vector of :func:`pd_step`."""
    g = gains.pd
    prm = [vehicle.mass, GRAVITY, vehicle.ixx, vehicle.iyy, vehicle.izz, g.kp_xy, g.kd_xy, g.kp_z,
           g.kd_z, g.kp_att, g.kd_att, g.kp_yaw, g.kd_yaw, math.radians(g.tilt_limit_deg), 0.2]
    return np.array(prm + _limits(vehicle), dtype=np.float64)


@dataclass(frozen=True)
class ControlOutput:
    """One step's command: collective thrust [N], torques [N m] and logged signals."""

    thrust: float
    tau_roll: float
    tau_pitch: float
    tau_yaw: float
    signals: dict[str, float]


class Controller:
    """A stateful controller: BS+SMC or PD, by the gain set's ``controller``.

    Parameters
    ----------
    gains : GainSet or str
        A gain set, a preset name or a TOML path.
    vehicle : Vehicle
        Vehicle parameters the laws use.
    dt : float
        Control period [s].
    """

    def __init__(self, gains: GainSet | str, vehicle: Vehicle | None = None,
                 dt: float = CONTROL_PERIOD) -> None:
        self.gains = load_gains(gains) if isinstance(gains, str) else gains
        self.vehicle = vehicle or Vehicle()
        self.dt = dt
        self.name = self.gains.controller
        if self.name == "bs-smc":
            self.kernel, self.params = bs_smc_step, bs_smc_parameters(self.gains, self.vehicle, dt)
        else:
            self.kernel, self.params = pd_step, pd_parameters(self.gains, self.vehicle)
        self.memory = np.zeros(2)
        self.reset()

    @classmethod
    def for_name(cls, controller: str, gains: str | None = None, vehicle: Vehicle | None = None,
                 dt: float = CONTROL_PERIOD) -> Controller:
        """The controller ``bs-smc`` or ``pd`` with the named gains (or its default set)."""
        if controller not in DEFAULT_GAINS:
            raise ConfigError(None, f"unknown controller {controller!r} (bs-smc or pd)")
        obj = cls(gains or DEFAULT_GAINS[controller], vehicle, dt)
        if obj.name != controller:
            raise ConfigError(obj.gains.source, f"gain set is for {obj.name}, not {controller}")
        return obj

    @property
    def signal_names(self) -> tuple[str, ...]:
        """Names of output slots 4-7."""
        return SIGNALS[self.name]

    def reset(self) -> None:
        """Return to the initial state (thrust filter at hover)."""
        self.memory[:] = 0.0
        self.memory[0] = self.vehicle.mass * GRAVITY

    def step(self, t: float, state, reference) -> ControlOutput:
        """One control step.

        Parameters
        ----------
        t : float
            Time [s] (the laws are time-invariant given the reference).
        state : array_like, shape (12,)
            See :data:`STATE_FIELDS`; rounded to float32.
        reference : array_like, shape (12,)
            See :data:`REFERENCE_FIELDS`; rounded to float32.
        """
        out = np.empty(N_OUT)
        self.kernel(as_float32_values(state), as_float32_values(reference), self.params, self.memory, out)
        return ControlOutput(*out[:4], signals=dict(zip(self.signal_names, out[4:])))

    def run(self, states: np.ndarray, references: np.ndarray) -> np.ndarray:
        """Run over rows (one per control period) from the current state; returns (n, 8)."""
        outs = np.empty((len(states), N_OUT))
        run_kernel(self.kernel, as_float32_values(states), as_float32_values(references),
                   self.params, self.memory, outs)
        return outs


def as_float32_values(values) -> np.ndarray:
    """float64 array holding the float32-rounded values (what a flight controller sees)."""
    return np.ascontiguousarray(np.asarray(values, dtype=np.float32), dtype=np.float64)
