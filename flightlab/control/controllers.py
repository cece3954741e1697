"""The compiled controllers behind one interface, as compiled per-step kernels.

The kernels take the measured state and the reference as float64 vectors holding
float32 values (a flight controller's inputs), so a replay of logged float32 data
reproduces the commands exactly.

State vector (paper frame): ``x y z vx vy vz roll pitch yaw p q r`` ([m], [m/s], [rad],
body rates [rad/s]). Reference vector: ``x y z vx vy vz ax ay az yaw yawrate yawacc``.
Output vector: ``thrust [N], tau_roll, tau_pitch, tau_yaw [N m]`` followed by four
controller-specific signals (the registry's ``signals``, :mod:`flightlab.registry`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightlab.jit import jit
from flightlab.control.backstepping import chain_law, lyapunov_weights, yaw_law
from flightlab.control.gains import GainSet, load_gains
from flightlab.control.px4.kernel import K_GYRO_RATE, MEMORY_SIZE, px4_outer, px4_parameters, px4_rate, px4_step
from flightlab.control.sliding_mode import SURFACES, sliding_variable, smc_thrust
from flightlab.errors import ConfigError
from flightlab.registry import BS_SMC_PARAMETERS, CHAIN_FIELDS, PD_PARAMETERS, KernelVector, controller, simulated
from flightlab.vehicle import GRAVITY, Vehicle

STATE_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r")
REFERENCE_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "yaw", "yawrate", "yawacc")

CONTROL_PERIOD = 0.01
"""Controller period [s] (the paper's T = 0.01 s on a Pixhawk)."""

PD_COS_FLOOR = 0.2
"""Floor of cos(roll) cos(pitch) in the PD's thrust compensation."""

# Indices into the parameter vectors: plain ints, frozen into the compiled kernels.
_B = {name: i for i, name in enumerate(BS_SMC_PARAMETERS)}
_P = {name: i for i, name in enumerate(PD_PARAMETERS)}
B_MASS, B_G, B_IXX, B_IYY, B_IZZ, B_DT = (_B[k] for k in ("mass", "gravity", "ixx", "iyy", "izz", "dt"))
B_FILTER, B_FLOOR, B_X, B_Y = _B["thrust_filter_s"], _B["thrust_floor"], _B["x_alpha1"], _B["y_alpha1"]
B_YAW_ALPHA, B_YAW_K, B_TILT, B_LIMIT, B_HEADING = (
    _B[k] for k in ("yaw_alpha", "yaw_k", "tilt_saturation", "angle_limit", "heading_frame"))
B_RHO, B_R, B_GAMMA, B_EPS, B_PHI, B_CC, B_FF, B_SURFACE = (
    _B[k] for k in ("rho", "big_r", "gamma", "eps", "boundary_layer", "cos_floor", "feedforward", "surface"))
B_UMIN, B_UMAX, B_TRP, B_TYAW = (_B[k] for k in ("thrust_min", "thrust_max", "torque_rp_max", "torque_yaw_max"))
B_KI_XY, B_ILIM_XY, B_KI_Z, B_ILIM_Z = (_B[k] for k in ("ki_xy", "integral_limit_xy", "ki_z", "integral_limit_z"))
P_MASS, P_G, P_IXX, P_IYY, P_IZZ = (_P[k] for k in ("mass", "gravity", "ixx", "iyy", "izz"))
P_KP_XY, P_KD_XY, P_KP_Z, P_KD_Z, P_KP_ATT, P_KD_ATT, P_KP_YAW, P_KD_YAW = (
    _P[k] for k in ("kp_xy", "kd_xy", "kp_z", "kd_z", "kp_att", "kd_att", "kp_yaw", "kd_yaw"))
P_TILT, P_CC, P_UMIN, P_UMAX, P_TRP, P_TYAW = (
    _P[k] for k in ("tilt_limit", "cos_floor", "thrust_min", "thrust_max", "torque_rp_max", "torque_yaw_max"))
P_DT, P_KI_XY, P_KI_Z, P_ILIM = (_P[k] for k in ("dt", "ki_xy", "ki_z", "integral_limit"))
M_IX, M_IY, M_IZ = 2, 3, 4
"""Memory slots of the integrators (bs-smc and pd): x and y (world frame) and z."""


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
def _integrate_xy(st, rf, mem, dt, bound, heading):
    """Add this period's x and y errors to their integrals (world frame, each within +- ``bound``
    [m s]) and return the integrals in the frame of :func:`_heading_errors`."""
    mem[M_IX] = _clip(mem[M_IX] + dt * (st[0] - rf[0]), bound)
    mem[M_IY] = _clip(mem[M_IY] + dt * (st[1] - rf[1]), bound)
    c, s = (math.cos(st[8]), math.sin(st[8])) if heading else (1.0, 0.0)
    return c * mem[M_IX] + s * mem[M_IY], -s * mem[M_IX] + c * mem[M_IY]


@jit
def bs_smc_step(st, rf, prm, mem, out):
    """One step of backstepping (x-theta, y-phi, yaw) + sliding-mode altitude control.

    ``prm`` is laid out by :func:`bs_smc_parameters`; ``mem[0]`` holds the low-passed
    thrust [N], ``mem[M_IX]``, ``mem[M_IY]``, ``mem[M_IZ]`` the integrals of the x, y (world
    frame) and z errors [m s] when the integral gains are positive. A missing position or yaw
    reference gives NaN outputs.
    """
    if _reference_missing(rf):
        out[:] = np.nan
        return
    m, g, dt = prm[B_MASS], prm[B_G], prm[B_DT]
    ixx, iyy, izz = prm[B_IXX], prm[B_IYY], prm[B_IZZ]
    roll, pitch = st[6], st[7]
    roll_dot, pitch_dot, yaw_dot = euler_rates(roll, pitch, st[9], st[10], st[11])
    xi1, xi2 = st[2] - rf[2], st[5] - rf[5]
    z_acc = rf[8]
    ki_z, ki_xy = prm[B_KI_Z], prm[B_KI_XY]
    if ki_z > 0.0:   # the integral surface: xi1 + ki int(xi1), its rate xi2 + ki xi1, drift ki xi2
        mem[M_IZ] = _clip(mem[M_IZ] + dt * xi1, prm[B_ILIM_Z] / ki_z)
        xi1, xi2, z_acc = xi1 + ki_z * mem[M_IZ], xi2 + ki_z * xi1, z_acc - ki_z * xi2
    kind = int(prm[B_SURFACE])
    u = smc_thrust(xi1, xi2, z_acc, roll, pitch, m, g, prm[B_R], prm[B_GAMMA], prm[B_RHO], prm[B_EPS],
                   prm[B_PHI], prm[B_CC], prm[B_FF] > 0.5, prm[B_UMIN], prm[B_UMAX], kind)
    mem[0] += dt / (prm[B_FILTER] + dt) * (u - mem[0])
    u_used = max(mem[0], prm[B_FLOOR] * m * g)
    ex, ey, evx, evy, axr, ayr = _heading_errors(st, rf, prm[B_HEADING] > 0.5)
    if ki_xy > 0.0:   # each chain on e + ki int(e), its rate e' + ki e, drift - ki e'
        ix, iy = _integrate_xy(st, rf, mem, dt, prm[B_ILIM_XY] / ki_xy, prm[B_HEADING] > 0.5)
        ex, ey, evx, evy, axr, ayr = (ex + ki_xy * ix, ey + ki_xy * iy, evx + ki_xy * ex, evy + ki_xy * ey,
                                      axr - ki_xy * evx, ayr - ki_xy * evy)
    theta = _clip(pitch, prm[B_LIMIT])
    phi = _clip(roll, prm[B_LIMIT])
    x, y, sat = B_X, B_Y, prm[B_TILT]
    acc_pitch, k1x, _, _ = chain_law(ex, evx, theta, pitch_dot, -u_used / m, -axr, prm[x], prm[x + 1],
                                     prm[x + 2], prm[x + 3], prm[x + 4], prm[x + 5], prm[x + 6], sat)
    acc_roll, k1y, _, _ = chain_law(ey, evy, phi, roll_dot, u_used * math.cos(theta) / m, -ayr, prm[y],
                                    prm[y + 1], prm[y + 2], prm[y + 3], prm[y + 4], prm[y + 5], prm[y + 6], sat)
    acc_yaw = yaw_law(_wrap(st[8] - rf[9]), yaw_dot - rf[10], rf[11], prm[B_YAW_ALPHA], prm[B_YAW_K])
    # Euler's equations I w' = (I w) x w + tau: p' = k3c q r, q' = k2c p r, r' = k1c p q
    # (plus tau / I); the torques cancel these terms. Eq. (15) prints k2c and k1c with the
    # opposite sign, which doubles the pitch coupling instead of cancelling it.
    k1c, k2c, k3c = (ixx - iyy) / izz, (izz - ixx) / iyy, (iyy - izz) / ixx
    out[0] = u
    out[1] = _clip(ixx * (acc_roll - k3c * pitch_dot * yaw_dot), prm[B_TRP])
    out[2] = _clip(iyy * (acc_pitch - k2c * roll_dot * yaw_dot), prm[B_TRP])
    out[3] = _clip(izz * (acc_yaw - k1c * roll_dot * pitch_dot), prm[B_TYAW])
    out[4] = sliding_variable(kind, xi1, xi2, prm[B_R], prm[B_GAMMA], prm[B_EPS])
    out[5] = u_used
    out[6] = k1x
    out[7] = k1y


@jit
def _velocity_integrators(st, rf, prm, mem):
    """PX4-style velocity-loop integrators of the PD: ``I' = ki kd (v_sp - v)`` per axis with
    ``v_sp = v_ref - (kp / kd) e``, each within +- ``integral_limit`` [m/s^2]; x and y are kept in
    the world frame and returned in the heading frame with z."""
    dt, lim = prm[P_DT], prm[P_ILIM]
    kp, kd, kpz, kdz = prm[P_KP_XY], prm[P_KD_XY], prm[P_KP_Z], prm[P_KD_Z]
    for slot, axis in ((M_IX, 0), (M_IY, 1)):
        miss = -(kp / kd) * (st[axis] - rf[axis]) - (st[axis + 3] - rf[axis + 3])
        mem[slot] = _clip(mem[slot] + dt * prm[P_KI_XY] * kd * miss, lim)
    miss_z = -(kpz / kdz) * (st[2] - rf[2]) - (st[5] - rf[5])
    mem[M_IZ] = _clip(mem[M_IZ] + dt * prm[P_KI_Z] * kdz * miss_z, lim)
    c, s = math.cos(st[8]), math.sin(st[8])
    return c * mem[M_IX] + s * mem[M_IY], -s * mem[M_IX] + c * mem[M_IY], mem[M_IZ]


@jit
def pd_step(st, rf, prm, mem, out):
    """One step of the cascaded PD baseline (position -> attitude -> torque).

    ``prm`` is laid out by :func:`pd_parameters`; ``mem[M_IX]``, ``mem[M_IY]``, ``mem[M_IZ]``
    hold the velocity-loop integrators [m/s^2] (x, y in the world frame) when the integral gains
    are positive, else it is stateless.
    """
    if _reference_missing(rf):
        out[:] = np.nan
        return
    m, g = prm[P_MASS], prm[P_G]
    ixx, iyy, izz = prm[P_IXX], prm[P_IYY], prm[P_IZZ]
    kp_att, kd_att, tilt, trp = prm[P_KP_ATT], prm[P_KD_ATT], prm[P_TILT], prm[P_TRP]
    roll, pitch = st[6], st[7]
    roll_dot, pitch_dot, yaw_dot = euler_rates(roll, pitch, st[9], st[10], st[11])
    ex, ey, evx, evy, axr, ayr = _heading_errors(st, rf, True)
    ax = axr - prm[P_KP_XY] * ex - prm[P_KD_XY] * evx
    ay = ayr - prm[P_KP_XY] * ey - prm[P_KD_XY] * evy
    az = rf[8] - prm[P_KP_Z] * (st[2] - rf[2]) - prm[P_KD_Z] * (st[5] - rf[5])
    if prm[P_KI_XY] > 0.0 or prm[P_KI_Z] > 0.0:
        ix, iy, iz = _velocity_integrators(st, rf, prm, mem)
        ax, ay, az = ax + ix, ay + iy, az + iz
    lift = max(g + az, 0.1 * g)
    pitch_d = _clip(-math.atan2(ax, lift), tilt)
    roll_d = _clip(math.atan2(ay * math.cos(pitch_d), lift), tilt)
    cc = max(math.cos(roll) * math.cos(pitch), prm[P_CC])
    out[0] = min(max(m * (g + az) / cc, prm[P_UMIN]), prm[P_UMAX])
    out[1] = _clip(ixx * (kp_att * (roll_d - roll) - kd_att * roll_dot), trp)
    out[2] = _clip(iyy * (kp_att * (pitch_d - pitch) - kd_att * pitch_dot), trp)
    out[3] = _clip(izz * (prm[P_KP_YAW] * _wrap(rf[9] - st[8]) + prm[P_KD_YAW] * (rf[10] - yaw_dot)),
                   prm[P_TYAW])
    out[4] = roll_d
    out[5] = pitch_d
    out[6] = ax
    out[7] = ay


@jit
def step_kernel(kind, st, rf, prm, mem, out):
    """One step of the controller with kernel id ``kind`` (:data:`KERNEL_STEPS`, the registry's
    :class:`~flightlab.registry.KernelVector` ids)."""
    if kind == 0:
        bs_smc_step(st, rf, prm, mem, out)
    elif kind == 1:
        pd_step(st, rf, prm, mem, out)
    else:
        px4_step(st, rf, prm, mem, out)


@jit
def outer_step(kind, st, rf, prm, mem, out):
    """The part of controller ``kind`` run once per control period; True if the rest is an inner
    loop that :func:`inner_step` runs at the gyro (physics) rate, False if ``out`` holds the
    whole command (:func:`step_kernel`)."""
    if kind == 2:
        px4_outer(st, rf, prm, mem)
        return True
    step_kernel(kind, st, rf, prm, mem, out)
    return False


@jit
def inner_rate(kind, prm):
    """Rate [Hz] of controller ``kind``'s inner loop (0: none)."""
    return prm[K_GYRO_RATE] if kind == 2 else 0.0


@jit
def inner_step(kind, gyro, dt, prm, mem, out):
    """The inner loop of controller ``kind`` on one gyro sample (3, FRD [rad/s]) taken every ``dt`` [s]."""
    if kind == 2:
        px4_rate(gyro, dt, prm, mem, out)


@jit
def run_kernel(kind, states, refs, prm, mem, outs):
    """Run controller ``kind`` over rows of states and references (one row per control period)."""
    for k in range(states.shape[0]):
        step_kernel(kind, states[k], refs[k], prm, mem, outs[k])


def _common(vehicle: Vehicle) -> dict[str, float]:
    rp_max, yaw_max = vehicle.max_torques()
    return {"mass": vehicle.mass, "gravity": GRAVITY, "ixx": vehicle.ixx, "iyy": vehicle.iyy,
            "izz": vehicle.izz, "thrust_min": 0.0, "thrust_max": 4.0 * vehicle.thrust_max,
            "torque_rp_max": rp_max, "torque_yaw_max": yaw_max}


def _vector(layout: tuple[str, ...], values: dict[str, float]) -> np.ndarray:
    missing, extra = set(layout) - set(values), set(values) - set(layout)
    if missing or extra:
        raise ValueError(f"parameter layout mismatch: missing {sorted(missing)}, extra {sorted(extra)}")
    return np.array([float(values[name]) for name in layout], dtype=np.float64)


def bs_smc_parameters(gains: GainSet, vehicle: Vehicle, dt: float, plant: Vehicle | None = None) -> np.ndarray:
    """Parameter vector of :func:`bs_smc_step` (layout :data:`BS_SMC_PARAMETERS`); the law is
    designed for ``vehicle`` alone and learns nothing in flight, so ``plant`` is not read."""
    bs, smc = gains.backstepping, gains.sliding_mode
    values = _common(vehicle) | {
        "dt": dt, "thrust_filter_s": bs.thrust_filter_s, "thrust_floor": bs.thrust_floor,
        "yaw_alpha": bs.yaw_alpha, "yaw_k": bs.yaw_k,
        "tilt_saturation": math.sin(math.radians(bs.tilt_saturation_deg)),
        "angle_limit": math.radians(bs.angle_limit_deg), "heading_frame": bs.heading_frame,
        "rho": smc.rho, "big_r": smc.R, "gamma": smc.p / smc.q, "eps": smc.eps,
        "boundary_layer": smc.boundary_layer, "cos_floor": smc.cos_floor,
        "feedforward": smc.form == "feedforward", "surface": SURFACES[smc.surface],
        "ki_xy": bs.ki if gains.integral == "on" else 0.0, "integral_limit_xy": bs.integral_limit,
        "ki_z": smc.ki if gains.integral == "on" else 0.0, "integral_limit_z": smc.integral_limit}
    for axis, chain in (("x", bs.x), ("y", bs.y)):
        beta1, beta2, beta3 = lyapunov_weights(chain.alpha2, chain.alpha3, bs.lyapunov_weights)
        gains_in_order = (chain.alpha1, chain.k1, beta1, chain.k2, beta2, chain.k3, beta3)
        values |= {f"{axis}_{name}": v for name, v in zip(CHAIN_FIELDS, gains_in_order)}
    return _vector(BS_SMC_PARAMETERS, values)


def pd_parameters(gains: GainSet, vehicle: Vehicle, dt: float, plant: Vehicle | None = None) -> np.ndarray:
    """Parameter vector of :func:`pd_step` (layout :data:`PD_PARAMETERS`); the law is designed for
    ``vehicle`` alone and learns nothing in flight, so ``plant`` is not read."""
    g = gains.pd
    values = _common(vehicle) | {
        "kp_xy": g.kp_xy, "kd_xy": g.kd_xy, "kp_z": g.kp_z, "kd_z": g.kd_z, "kp_att": g.kp_att,
        "kd_att": g.kd_att, "kp_yaw": g.kp_yaw, "kd_yaw": g.kd_yaw,
        "tilt_limit": math.radians(g.tilt_limit_deg), "cos_floor": PD_COS_FLOOR, "dt": dt,
        "ki_xy": g.ki_xy if gains.integral == "on" else 0.0, "ki_z": g.ki_z if gains.integral == "on" else 0.0,
        "integral_limit": g.integral_limit}
    return _vector(PD_PARAMETERS, values)


KERNEL_STEPS = (bs_smc_step, pd_step, px4_step)
"""The compiled step functions by kernel id. Compiled loops take the id, not the kernel: numba
cannot reliably cache functions that take another compiled function as an argument."""

KERNEL_PARAMETERS = (bs_smc_parameters, pd_parameters, px4_parameters)
"""By kernel id: ``(gains, vehicle, dt, plant) -> parameter vector`` of that kernel (``plant``: the
vehicle flown, or None for ``vehicle``)."""


def hover_memory(vehicle: Vehicle) -> np.ndarray:
    """Memory of the BS+SMC and PD kernels at hover: the thrust filter at m g [N] (BS+SMC), the
    integrators at 0 (slots :data:`M_IX`, :data:`M_IY`, :data:`M_IZ`)."""
    return np.array([vehicle.mass * GRAVITY, 0.0, 0.0, 0.0, 0.0])


KERNEL_MEMORY = (hover_memory, hover_memory, lambda vehicle: np.zeros(MEMORY_SIZE))
"""By kernel id: ``vehicle -> initial memory`` of that kernel (the PX4 cascade's integrators,
filters and setpoints start at zero)."""


@dataclass(frozen=True)
class ControlOutput:
    """One step's command: collective thrust [N], torques [N m] and logged signals."""

    thrust: float
    tau_roll: float
    tau_pitch: float
    tau_yaw: float
    signals: dict[str, float]


class Controller:
    """A stateful controller, the one the gain set's ``controller`` names (:mod:`flightlab.registry`).

    Parameters
    ----------
    gains : GainSet or str
        A gain set, a preset name or a TOML path.
    vehicle : Vehicle
        Vehicle parameters the laws are designed for.
    dt : float
        Control period [s].
    plant : Vehicle, optional
        The vehicle flown, where it differs from ``vehicle`` (a campaign's drawn mass): what a
        controller learns in flight comes from it (PX4's hover thrust estimate, with MPC_USE_HTE).
    """

    def __init__(self, gains: GainSet | str, vehicle: Vehicle | None = None,
                 dt: float = CONTROL_PERIOD, plant: Vehicle | None = None) -> None:
        self.gains = load_gains(gains) if isinstance(gains, str) else gains
        self.vehicle = vehicle or Vehicle()
        self.dt = dt
        self.name = self.gains.controller
        self.spec = controller(self.name)
        source = self.spec.parameters
        if not isinstance(source, KernelVector):
            raise ConfigError(self.gains.source, f"controller {self.name!r} does not run as a compiled kernel")
        self.kernel_id = source.kernel_id
        self.kernel = KERNEL_STEPS[self.kernel_id]
        self.params = KERNEL_PARAMETERS[self.kernel_id](self.gains, self.vehicle, dt, plant)
        self.memory = KERNEL_MEMORY[self.kernel_id](self.vehicle)
        self.width = 4 + len(self.spec.signals)
        """Output slots of a step: thrust [N], three torques [N m], then the signals."""

    @classmethod
    def for_name(cls, name: str, gains: str | None = None, vehicle: Vehicle | None = None,
                 dt: float = CONTROL_PERIOD, plant: Vehicle | None = None) -> Controller:
        """The controller named ``name`` with the named gains (or its default set), designed for
        ``vehicle`` and flying ``plant`` (see the class)."""
        obj = cls(gains or simulated(name).default_gains, vehicle, dt, plant)
        if obj.name != name:
            raise ConfigError(obj.gains.source, f"gain set is for {obj.name}, not {name}")
        return obj

    @property
    def signal_names(self) -> tuple[str, ...]:
        """Names of output slots 4 on."""
        return self.spec.signals

    def reset(self) -> None:
        """Return to the initial state (:data:`KERNEL_MEMORY`)."""
        self.memory[:] = KERNEL_MEMORY[self.kernel_id](self.vehicle)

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
        out = np.empty(self.width)
        self.kernel(as_float32_values(state), as_float32_values(reference), self.params, self.memory, out)
        return ControlOutput(*out[:4], signals=dict(zip(self.signal_names, out[4:])))

    def run(self, states: np.ndarray, references: np.ndarray) -> np.ndarray:
        """Run over rows (one per control period) from the current state; returns (n, :attr:`width`)."""
        outs = np.empty((len(states), self.width))
        run_kernel(self.kernel_id, as_float32_values(states), as_float32_values(references),
                   self.params, self.memory, outs)
        return outs


def as_float32_values(values) -> np.ndarray:
    """float64 array holding the float32-rounded values (what a flight controller sees)."""
    return np.ascontiguousarray(np.asarray(values, dtype=np.float32), dtype=np.float64)
