"""PX4's multicopter cascade as one compiled kernel (kernel id 2), for the simulator.

The laws are those of the numpy stages beside this module, written per sample: the attitude
law of :mod:`.attitude`, the rate PID and integrator of :mod:`.rate`, the normalised mixing and
sequential desaturation of :mod:`.allocation` (tests/test_px4_sim.py checks that they agree to
1e-9). Before them runs mc_pos_control's PositionControl (v1.14-v1.16):

- position: ``v_sp = v_ff + P (p_sp - p)``, horizontal part limited to MPC_XY_VEL_MAX keeping the
  position term first, vertical to [-MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN] (NED);
- velocity: ``a_sp = a_ff + P e + I - D v'`` (v' the velocity's derivative through the
  MPC_VELD_LP low-pass), the vertical integral within +-g;
- acceleration -> thrust: body z along (-a_x, -a_y, g), tilt limited to MPC_TILTMAX_AIR, collective
  thrust ``(a_z T_h / g - T_h) / cos`` (T_h the hover thrust) capped at -MPC_THR_MIN, vertical
  priority keeping MPC_THR_XY_MARG for the horizontal, MPC_THR_MAX on the norm;
- anti-windup: vertical integration stopped at a thrust limit, horizontal tracking anti-windup
  with gain 2 / MPC_XY_VEL_P_ACC;
- attitude setpoint from the thrust direction and the yaw setpoint (ControlMath::bodyzToAttitude).

The position, velocity and thrust laws are those of :mod:`.position` (plain Python, which the
stage replay of a log runs without compiling), compiled here.

The rate loop reads the gyro through IMU_GYRO_CUTOFF's second-order Butterworth low-pass and
its derivative through IMU_DGYRO_CUTOFF's (PX4's LowPassFilter2p, at the rate it is called).
The vehicle is always in the air (the integrator is never held as landed).
"""
from __future__ import annotations

import math

import numpy as np

from flightlab.control.px4 import position as position_law
from flightlab.control.px4.allocation import YAW_HEADROOM, effectiveness, mixing_matrix
from flightlab.control.px4.rate import I_FACTOR_RATE
from flightlab.jit import jit, jit_inline
from flightlab.registry import PX4_GAINS, PX4_PARAMETERS, PX4_SIGNALS
from flightlab.rotations import euler_to_quat
from flightlab.vehicle import GRAVITY, Vehicle

_K = {name: i for i, name in enumerate(PX4_PARAMETERS)}
K_DT, K_HOVER, K_MIX, K_ALLOC, K_WRENCH = (_K[k] for k in ("dt", "hover_thrust", "mix_0_0", "allocated_0_0",
                                                         "wrench_0_0"))
K_XY_P, K_Z_P, K_XY_VP, K_XY_VI, K_XY_VD, K_Z_VP, K_Z_VI, K_Z_VD = (_K[k] for k in (
    "MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "MPC_XY_VEL_I_ACC", "MPC_XY_VEL_D_ACC", "MPC_Z_VEL_P_ACC",
    "MPC_Z_VEL_I_ACC", "MPC_Z_VEL_D_ACC"))
K_VXY_MAX, K_VUP, K_VDN, K_TILT, K_THR_MIN, K_THR_MAX, K_XY_MARG, K_DECOUPLE, K_VELD_LP = (_K[k] for k in (
    "MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MPC_TILTMAX_AIR", "MPC_THR_MIN", "MPC_THR_MAX",
    "MPC_THR_XY_MARG", "MPC_ACC_DECOUPLE", "MPC_VELD_LP"))
K_ATT_P, K_YAW_WEIGHT, K_RATE_MAX = _K["MC_ROLL_P"], _K["MC_YAW_WEIGHT"], _K["MC_ROLLRATE_MAX"]
K_RATE = (_K["MC_ROLLRATE_P"], _K["MC_PITCHRATE_P"], _K["MC_YAWRATE_P"])
"""Start of each axis' P, I, D, FF, K, integrator limit."""
K_YAW_TQ, K_AIRMODE, K_GYRO_RATE, K_GYRO_LP, K_DGYRO_LP = (_K[k] for k in (
    "MC_YAW_TQ_CUTOFF", "MC_AIRMODE", "IMU_GYRO_RATEMAX", "IMU_GYRO_CUTOFF", "IMU_DGYRO_CUTOFF"))

_O = {name: 4 + i for i, name in enumerate(PX4_SIGNALS)}
O_RATE_SP, O_THRUST, O_QUAT_SP, O_RATE_INT, O_VEL_SP, O_ACC_SP, O_THRUST_SP, O_GYRO, O_DGYRO, O_TORQUE = (
    _O[k] for k in ("roll_rate_setpoint", "thrust_setpoint", "attitude_setpoint_w", "rate_integral_roll",
                    "velocity_setpoint_n", "acceleration_setpoint_n", "thrust_n", "gyro_filtered_roll",
                    "gyro_derivative_roll", "torque_setpoint_roll"))
"""Output slots of the signals (:data:`~flightlab.registry.PX4_SIGNALS`, after thrust and torques):
the first of each group of three (four for the quaternion)."""

M_VEL_INT, M_VEL_PREV, M_VEL_DOT, M_RATE_SP, M_THRUST, M_RATE_INT = 0, 3, 6, 9, 12, 13
M_GYRO_LP, M_DGYRO_LP, M_GYRO_PREV, M_YAW_TQ, M_SAT_POS, M_SAT_NEG = 16, 22, 28, 31, 32, 35
M_CONTROL, M_ROTORS, M_LOW, M_HIGH, M_QUAT, M_QUAT_SP, M_VECTORS, M_FILTER_DT, M_FILTERS = (
    38, 44, 48, 52, 56, 60, 64, 79, 80)
M_VEL_SP, M_ACC_SP, M_THRUST_SP, M_RATE_FILT, M_ACCEL_FILT, M_VEL_STARTED = 90, 93, 96, 99, 102, 105
MEMORY_SIZE = 106
"""Memory of the kernel: velocity integral [m/s^2] (NED), previous velocity, its filtered
derivative, rates setpoint [rad/s], collective thrust [normalised], rate integral, the two
low-passes' delay elements (2 per axis), the previous gyro sample, the filtered yaw torque and
the allocator's saturation flags per axis; then working space (control vector, rotor commands
and bounds, attitude and its setpoint, five 3-vectors), the gyro filters' coefficients with the
sample period they are for, so that a step allocates nothing; and what the last steps computed
for the log: the position loop's velocity setpoint [m/s], acceleration setpoint [m/s^2] and thrust
vector [normalised] (NED), the filtered gyro [rad/s] and its filtered derivative [rad/s^2]; last,
whether the velocity derivative has a previous velocity (1) or starts at this step (0)."""


FLT_EPSILON = float(np.finfo(np.float32).eps)


def vehicle_rotors(vehicle: Vehicle) -> np.ndarray:
    """(4, 8) rotors of the bundled quad-X as PX4's CA_ROTORi_* (PX, PY, PZ [m], AX, AY, AZ, CT [N], KM [m]).

    In the order of :func:`flightlab.vehicle.mixer_matrix` (front right, rear left, front left,
    rear right), CT is the motor's maximum thrust and KM its yaw moment per newton of thrust
    (positive for the counter-clockwise rotors 1 and 2), so that one rotor command gives the
    vehicle's own force and torque.
    """
    lever, ypn, ct = vehicle.lever, vehicle.yaw_per_newton, vehicle.thrust_max
    xy = ((lever, lever), (-lever, -lever), (lever, -lever), (-lever, lever))
    return np.array([[x, y, 0.0, 0.0, 0.0, -1.0, ct, km] for (x, y), km in zip(xy, (ypn, ypn, -ypn, -ypn))])


@jit
def lowpass2_coefficients(sample_hz, cutoff_hz):
    """PX4's LowPassFilter2p (2nd-order Butterworth) as (b0, b1, b2, a1, a2); a pass-through
    (1, 0, 0, 0, 0) where the cutoff is 0 or not below the Nyquist frequency [Hz]."""
    if cutoff_hz <= 0.0 or sample_hz <= 2.0 * cutoff_hz:
        return 1.0, 0.0, 0.0, 0.0, 0.0
    ohm = math.tan(math.pi * cutoff_hz / sample_hz)
    c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    return b0, 2.0 * b0, b0, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c


@jit_inline
def _lowpass2(x, mem, i, b0, b1, b2, a1, a2):
    """One sample through a LowPassFilter2p whose delay elements are mem[i], mem[i + 1]."""
    d0 = x - mem[i] * a1 - mem[i + 1] * a2
    y = d0 * b0 + mem[i] * b1 + mem[i + 1] * b2
    mem[i + 1] = mem[i]
    mem[i] = d0
    return y


@jit
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3):
    return (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


@jit
def _qinv(w, x, y, z):
    n = w * w + x * x + y * y + z * z
    return w / n, -x / n, -y / n, -z / n


@jit
def _canonical(w, x, y, z):
    first = w if w != 0.0 else (x if x != 0.0 else (y if y != 0.0 else z))
    s = -1.0 if first < 0.0 else 1.0
    return s * w, s * x, s * y, s * z


@jit
def _dcm_z(w, x, y, z):
    return 2.0 * (w * y + x * z), 2.0 * (y * z - w * x), w * w - x * x - y * y + z * z


@jit
def _between(sx, sy, sz, dx, dy, dz):
    """Shortest rotation from vector s to vector d, as :func:`.attitude.between`."""
    cx, cy, cz = sy * dz - sz * dy, sz * dx - sx * dz, sx * dy - sy * dx
    dot = sx * dx + sy * dy + sz * dz
    w = dot + math.sqrt((sx * sx + sy * sy + sz * sz) * (dx * dx + dy * dy + dz * dz))
    if math.sqrt(cx * cx + cy * cy + cz * cz) < 1e-5 and dot < 0.0:
        ax, ay, az = abs(sx), abs(sy), abs(sz)
        pick = (0 if ax < az else 2) if ax < ay else (1 if ay < az else 2)
        ex, ey, ez = (1.0 if pick == 0 else 0.0), (1.0 if pick == 1 else 0.0), (1.0 if pick == 2 else 0.0)
        cx, cy, cz = sy * ez - sz * ey, sz * ex - sx * ez, sx * ey - sy * ex
        w = 0.0
    n = math.sqrt(w * w + cx * cx + cy * cy + cz * cz)
    return w / n, cx / n, cy / n, cz / n


@jit
def attitude_rates(q, q_d, yawspeed_sp, gains, yaw_weight, rate_max, out):
    """Body rates setpoint [rad/s] into ``out`` (3): :func:`.attitude.rates_setpoint` for one sample.

    ``q``, ``q_d`` (4) attitude and its setpoint (w, x, y, z; FRD to NED), ``yawspeed_sp`` the yaw
    rate feed-forward [rad/s] (NaN: none), ``gains`` (3) MC_ROLL_P, MC_PITCH_P, MC_YAW_P [1/s],
    ``rate_max`` (3) [rad/s].
    """
    w = min(max(yaw_weight, 0.0), 1.0)
    k_yaw = gains[2] / w if w > 1e-4 else gains[2]
    ez = _dcm_z(q[0], q[1], q[2], q[3])
    ezd = _dcm_z(q_d[0], q_d[1], q_d[2], q_d[3])
    r = _between(ez[0], ez[1], ez[2], ezd[0], ezd[1], ezd[2])
    if abs(r[1]) > 1.0 - 1e-5 or abs(r[2]) > 1.0 - 1e-5:
        r = (q_d[0], q_d[1], q_d[2], q_d[3])
    else:
        r = _qmul(r[0], r[1], r[2], r[3], q[0], q[1], q[2], q[3])
    ri = _qinv(r[0], r[1], r[2], r[3])
    mix = _qmul(ri[0], ri[1], ri[2], ri[3], q_d[0], q_d[1], q_d[2], q_d[3])
    mix = _canonical(mix[0], mix[1], mix[2], mix[3])
    c0, c3 = min(max(mix[0], -1.0), 1.0), min(max(mix[3], -1.0), 1.0)
    t = _qmul(r[0], r[1], r[2], r[3], math.cos(w * math.acos(c0)), 0.0, 0.0, math.sin(w * math.asin(c3)))
    qi = _qinv(q[0], q[1], q[2], q[3])
    e = _qmul(qi[0], qi[1], qi[2], qi[3], t[0], t[1], t[2], t[3])
    e = _canonical(e[0], e[1], e[2], e[3])
    zb = _dcm_z(qi[0], qi[1], qi[2], qi[3])
    ff = yawspeed_sp if math.isfinite(yawspeed_sp) else 0.0
    for a in range(3):
        k = k_yaw if a == 2 else gains[a]
        v = 2.0 * e[a + 1] * k + ff * zb[a]
        out[a] = min(max(v, -rate_max[a]), rate_max[a])


@jit_inline
def rate_torque_axis(rate_sp, rate, accel, integ, p, d, ff):
    """:func:`.rate.rate_torque` for one axis: normalised torque from K-scaled gains."""
    return p * (rate_sp - rate) + integ - d * accel + ff * rate_sp


@jit_inline
def integrator_axis(integ, error, dt, gain_i, limit, sat_positive, sat_negative):
    """:func:`.rate.integrator_step` for one axis of a vehicle in the air."""
    e = min(error, 0.0) if sat_positive else error
    e = max(e, 0.0) if sat_negative else e
    i_factor = max(0.0, 1.0 - (e / I_FACTOR_RATE) ** 2)
    return min(max(integ + i_factor * gain_i * e * dt, -limit), limit)


@jit_inline
def _desaturation_gain(mix, col, u, lo, hi, headroom):
    kmin, kmax = 0.0, 0.0
    for i in range(u.shape[0]):
        d = mix[i, col]
        if abs(d) < FLT_EPSILON:
            continue
        k = 0.0
        top = hi[i] + headroom * (hi[i] - lo[i])
        if u[i] < lo[i]:
            k = (lo[i] - u[i]) / d
        elif u[i] > top:
            k = (top - u[i]) / d
        kmin, kmax = min(kmin, k), max(kmax, k)
    return kmin + kmax


@jit_inline
def _desaturate(mix, col, u, lo, hi, headroom, increase_only):
    """:func:`.allocation.desaturate` along mixing column ``col``; the upper bound raised by
    ``headroom`` times the range."""
    gain = _desaturation_gain(mix, col, u, lo, hi, headroom)
    if gain == 0.0 or (increase_only and gain < 0.0):
        return
    for i in range(u.shape[0]):
        u[i] += gain * mix[i, col]
    gain = _desaturation_gain(mix, col, u, lo, hi, headroom)
    for i in range(u.shape[0]):
        u[i] += 0.5 * gain * mix[i, col]


@jit
def allocate_rotors(mix, control, airmode, lo, hi, u):
    """:func:`.allocation.allocate` for one control vector (6: torque xyz, thrust xyz, normalised,
    FRD) into rotor commands ``u`` (n), clipped to [lo, hi]."""
    n = u.shape[0]
    for i in range(n):
        u[i] = 0.0
        for j in range(6):
            if j != 2 or airmode == 2:
                u[i] += mix[i, j] * control[j]
    if airmode == 2:
        _desaturate(mix, 5, u, lo, hi, 0.0, False)
        _desaturate(mix, 2, u, lo, hi, 0.0, False)
    else:
        if airmode == 1:
            _desaturate(mix, 5, u, lo, hi, 0.0, False)
        else:
            _desaturate(mix, 5, u, lo, hi, 0.0, True)
            _desaturate(mix, 0, u, lo, hi, 0.0, False)
            _desaturate(mix, 1, u, lo, hi, 0.0, False)
        for i in range(n):
            u[i] += control[2] * mix[i, 2]
        _desaturate(mix, 2, u, lo, hi, YAW_HEADROOM, False)
        _desaturate(mix, 5, u, lo, hi, 0.0, True)
    for i in range(n):
        u[i] = min(max(u[i], lo[i]), hi[i])


@jit
def _bodyz_to_quaternion(zx, zy, zz, yaw, q):
    """ControlMath::bodyzToAttitude: the attitude whose body z axis is z and whose heading is ``yaw``."""
    n = math.sqrt(zx * zx + zy * zy + zz * zz)
    if n * n < FLT_EPSILON:
        zx, zy, zz, n = 0.0, 0.0, 1.0, 1.0
    zx, zy, zz = zx / n, zy / n, zz / n
    yx, yy = -math.sin(yaw), math.cos(yaw)
    xx, xy, xz = yy * zz, -yx * zz, yx * zy - yy * zx
    if zz < 0.0:
        xx, xy, xz = -xx, -xy, -xz
    if abs(zz) < 1e-6:
        xx, xy, xz = 0.0, 0.0, 1.0
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / n, xy / n, xz / n
    wx, wy, wz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
    # rotation matrix columns x, y=w, z -> quaternion (largest-component branch)
    r00, r11, r22 = xx, wy, zz
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q[0], q[1], q[2], q[3] = 0.25 * s, (wz - zy) / s, (zx - xz) / s, (xy - wx) / s
    elif r00 > r11 and r00 > r22:
        s = math.sqrt(1.0 + r00 - r11 - r22) * 2.0
        q[0], q[1], q[2], q[3] = (wz - zy) / s, 0.25 * s, (wx + xy) / s, (zx + xz) / s
    elif r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22) * 2.0
        q[0], q[1], q[2], q[3] = (zx - xz) / s, (wx + xy) / s, 0.25 * s, (zy + wz) / s
    else:
        s = math.sqrt(1.0 + r22 - r00 - r11) * 2.0
        q[0], q[1], q[2], q[3] = (xy - wx) / s, (zx + xz) / s, (zy + wz) / s, 0.25 * s


velocity_setpoint = jit(position_law.velocity_setpoint)
acceleration_to_thrust = jit(position_law.acceleration_to_thrust)


@jit
def px4_outer(st, rf, prm, mem):
    """Position, velocity and attitude control, once per control period: the rates setpoint
    and the collective thrust into ``mem`` (NaN for a missing altitude or yaw reference, or a
    horizontal reference with neither position nor acceleration).

    A horizontal reference that is an acceleration alone (x and y position NaN, as a manual mode's
    attitude setpoint: :func:`flightlab.mission.attitude_mission`) is flown as PositionControl flies
    NaN velocity setpoints: the acceleration feed-forward is the horizontal acceleration setpoint,
    no velocity term is added and the horizontal integrator holds."""
    horizontal = not (math.isnan(rf[0]) or math.isnan(rf[1]))
    tilted = not (math.isnan(rf[6]) or math.isnan(rf[7]))
    if math.isnan(rf[2]) or math.isnan(rf[9]) or not (horizontal or tilted):
        for a in range(3):
            mem[M_RATE_SP + a] = math.nan
            mem[M_VEL_SP + a] = math.nan
            mem[M_ACC_SP + a] = math.nan
            mem[M_THRUST_SP + a] = math.nan
        for a in range(4):
            mem[M_QUAT_SP + a] = math.nan
        mem[M_THRUST] = math.nan
        mem[M_VEL_STARTED] = 0.0   # position control stops: its derivative starts afresh
        return
    dt, g, hover = prm[K_DT], GRAVITY, prm[K_HOVER]
    pos = (st[0], st[1], -st[2])
    vel = (st[3], st[4], -st[5])
    if horizontal:
        pos_sp = (rf[0], rf[1], -rf[2])
        vel_ff = (rf[3], rf[4], -rf[5])
    else:  # no horizontal position term: its velocity setpoint is not used below
        pos_sp = (st[0], st[1], -rf[2])
        vel_ff = (0.0, 0.0, -rf[5])
    acc_ff = (rf[6], rf[7], -rf[8])
    kp = (prm[K_XY_P], prm[K_XY_P], prm[K_Z_P])
    vp = (prm[K_XY_VP], prm[K_XY_VP], prm[K_Z_VP])
    vi = (prm[K_XY_VI], prm[K_XY_VI], prm[K_Z_VI])
    vd = (prm[K_XY_VD], prm[K_XY_VD], prm[K_Z_VD])
    vel_sp = velocity_setpoint(pos[0], pos[1], pos[2], pos_sp[0], pos_sp[1], pos_sp[2], vel_ff[0], vel_ff[1],
                               vel_ff[2], kp[0], kp[2], prm[K_VXY_MAX], prm[K_VUP], prm[K_VDN])
    cutoff = prm[K_VELD_LP]
    alpha = dt / (dt + 1.0 / (2.0 * math.pi * cutoff)) if cutoff > 0.0 else 1.0
    mem[M_VEL_INT + 2] = min(max(mem[M_VEL_INT + 2], -g), g)
    err = mem[M_VECTORS:M_VECTORS + 3]
    acc = mem[M_VECTORS + 3:M_VECTORS + 6]
    # BlockDerivative: no derivative before a previous velocity; reset by a velocity that is not finite
    started = mem[M_VEL_STARTED] > 0.5
    finite = math.isfinite(vel[0]) and math.isfinite(vel[1]) and math.isfinite(vel[2])
    mem[M_VEL_STARTED] = 1.0 if finite else 0.0
    for a in range(3):
        if finite:
            slope = (vel[a] - mem[M_VEL_PREV + a]) / dt if started else 0.0
            mem[M_VEL_DOT + a] += alpha * (slope - mem[M_VEL_DOT + a])
            mem[M_VEL_PREV + a] = vel[a]
        else:
            mem[M_VEL_DOT + a] = 0.0
        if horizontal or a == 2:
            err[a] = vel_sp[a] - vel[a]
            acc[a] = acc_ff[a] + vp[a] * err[a] + mem[M_VEL_INT + a] - vd[a] * mem[M_VEL_DOT + a]
        else:  # a NaN velocity setpoint: the feed-forward alone, the integrator held
            err[a] = 0.0
            acc[a] = acc_ff[a]
    thr_min, thr_max = prm[K_THR_MIN], prm[K_THR_MAX]
    tx, ty, tz, tz_free = acceleration_to_thrust(acc[0], acc[1], acc[2], hover, prm[K_TILT], thr_min, thr_max,
                                                 prm[K_XY_MARG], prm[K_DECOUPLE])
    if (tz_free >= -thr_min and err[2] >= 0.0) or (tz_free <= -thr_max and err[2] <= 0.0):
        err[2] = 0.0
    px, py = tx * g / hover, ty * g / hover
    if horizontal and acc[0] * acc[0] + acc[1] * acc[1] > px * px + py * py:
        arw = 2.0 / vp[0]
        err[0] -= arw * (acc[0] - px)
        err[1] -= arw * (acc[1] - py)
    for a in range(3):
        mem[M_VEL_INT + a] += err[a] * vi[a] * dt
        mem[M_VEL_SP + a] = vel_sp[a] if horizontal or a == 2 else math.nan
        mem[M_ACC_SP + a] = acc[a]
    mem[M_THRUST_SP], mem[M_THRUST_SP + 1], mem[M_THRUST_SP + 2] = tx, ty, tz
    q_d, q = mem[M_QUAT_SP:M_QUAT_SP + 4], mem[M_QUAT:M_QUAT + 4]
    _bodyz_to_quaternion(-tx, -ty, -tz, rf[9], q_d)
    euler_to_quat(st[6], st[7], st[8], q)
    gains = mem[M_VECTORS + 6:M_VECTORS + 9]
    rate_max = mem[M_VECTORS + 9:M_VECTORS + 12]
    rates = mem[M_VECTORS + 12:M_VECTORS + 15]
    for a in range(3):
        gains[a] = prm[K_ATT_P + a]
        rate_max[a] = prm[K_RATE_MAX + a]
    attitude_rates(q, q_d, rf[10], gains, prm[K_YAW_WEIGHT], rate_max, rates)
    for a in range(3):
        mem[M_RATE_SP + a] = rates[a]
    mem[M_THRUST] = math.sqrt(tx * tx + ty * ty + tz * tz)


@jit
def px4_rate(gyro, dt, prm, mem, out):
    """Rate control and allocation for one gyro sample ``gyro`` (3, FRD [rad/s]) taken every ``dt`` [s].

    Writes ``out``: thrust [N], torques [N m] the rotor commands give, and the signals of
    :data:`~flightlab.registry.PX4_SIGNALS` from slot 4 on.
    """
    c = M_FILTERS
    if mem[M_FILTER_DT] != dt:
        mem[M_FILTER_DT] = dt
        mem[c], mem[c + 1], mem[c + 2], mem[c + 3], mem[c + 4] = lowpass2_coefficients(1.0 / dt, prm[K_GYRO_LP])
        mem[c + 5], mem[c + 6], mem[c + 7], mem[c + 8], mem[c + 9] = lowpass2_coefficients(1.0 / dt, prm[K_DGYRO_LP])
    gb0, gb1, gb2, ga1, ga2 = mem[c], mem[c + 1], mem[c + 2], mem[c + 3], mem[c + 4]
    db0, db1, db2, da1, da2 = mem[c + 5], mem[c + 6], mem[c + 7], mem[c + 8], mem[c + 9]
    control = mem[M_CONTROL:M_CONTROL + 6]
    for a in range(3):
        accel_raw = (gyro[a] - mem[M_GYRO_PREV + a]) / dt
        mem[M_GYRO_PREV + a] = gyro[a]
        rate = _lowpass2(gyro[a], mem, M_GYRO_LP + 2 * a, gb0, gb1, gb2, ga1, ga2)
        accel = _lowpass2(accel_raw, mem, M_DGYRO_LP + 2 * a, db0, db1, db2, da1, da2)
        mem[M_RATE_FILT + a], mem[M_ACCEL_FILT + a] = rate, accel
        b = K_RATE[a]
        k = prm[b + 4]
        sp = mem[M_RATE_SP + a]
        control[a] = rate_torque_axis(sp, rate, accel, mem[M_RATE_INT + a], k * prm[b], k * prm[b + 2], prm[b + 3])
        mem[M_RATE_INT + a] = integrator_axis(mem[M_RATE_INT + a], sp - rate, dt, k * prm[b + 1], prm[b + 5],
                                              mem[M_SAT_POS + a] > 0.5, mem[M_SAT_NEG + a] > 0.5)
    cutoff = prm[K_YAW_TQ]
    if cutoff > 0.0:
        mem[M_YAW_TQ] += dt / (dt + 1.0 / (2.0 * math.pi * cutoff)) * (control[2] - mem[M_YAW_TQ])
        control[2] = mem[M_YAW_TQ]
    control[3], control[4], control[5] = 0.0, 0.0, -mem[M_THRUST]
    mix = prm[K_MIX:K_MIX + 24].reshape((4, 6))
    u, lo, hi = mem[M_ROTORS:M_ROTORS + 4], mem[M_LOW:M_LOW + 4], mem[M_HIGH:M_HIGH + 4]
    lo[:] = 0.0
    hi[:] = 1.0
    allocate_rotors(mix, control, int(prm[K_AIRMODE]), lo, hi, u)
    for j in range(3):
        achieved = 0.0
        for i in range(4):
            achieved += prm[K_ALLOC + 4 * j + i] * u[i]
        unallocated = control[j] - achieved
        mem[M_SAT_POS + j] = 1.0 if unallocated > FLT_EPSILON else 0.0
        mem[M_SAT_NEG + j] = 1.0 if unallocated < -FLT_EPSILON else 0.0
    for j in range(4):
        w = 0.0
        for i in range(4):
            w += prm[K_WRENCH + 4 * j + i] * u[i]
        out[0 if j == 3 else j + 1] = w
    for a in range(3):
        out[O_RATE_SP + a] = mem[M_RATE_SP + a]
        out[O_RATE_INT + a] = mem[M_RATE_INT + a]
        out[O_VEL_SP + a] = mem[M_VEL_SP + a]
        out[O_ACC_SP + a] = mem[M_ACC_SP + a]
        out[O_THRUST_SP + a] = mem[M_THRUST_SP + a]
        out[O_GYRO + a] = mem[M_RATE_FILT + a]
        out[O_DGYRO + a] = mem[M_ACCEL_FILT + a]
        out[O_TORQUE + a] = control[a]
    out[O_THRUST] = mem[M_THRUST]
    for a in range(4):
        out[O_QUAT_SP + a] = mem[M_QUAT_SP + a]


@jit
def px4_step(st, rf, prm, mem, out):
    """One step of the whole cascade at the control period: :func:`px4_outer`, then one rate step
    on the state's body rates (what a replay or a linearisation runs)."""
    px4_outer(st, rf, prm, mem)
    px4_rate(st[9:12], prm[K_DT], prm, mem, out)


def px4_parameters(gains, vehicle: Vehicle, dt: float, plant: Vehicle | None = None) -> np.ndarray:
    """Parameter vector of :func:`px4_step` (layout :data:`~flightlab.registry.PX4_PARAMETERS`).

    PX4's thrust and torques are normalised; on the bundled vehicle a rotor command u in [0, 1]
    gives u times its maximum thrust, so collective thrust 1 is ``4 thrust_max`` [N], roll or pitch
    torque 1 is ``2 sqrt(2) lever thrust_max`` [N m] and yaw torque 1 is ``4 yaw_per_newton
    thrust_max`` [N m] (see docs/simulator.md). With MPC_USE_HTE (PX4's default) the position loop's
    hover thrust is that of the vehicle flown, ``plant`` (``vehicle`` where None), ``m g / (4
    thrust_max)``: what the hover thrust estimator converges to; without it MPC_THR_HOVER. The
    mixing and the rotors are ``vehicle``'s (the CA_ROTOR* parameters).
    """
    g = gains.px4
    values = {name: float(getattr(g, name)) for name in PX4_GAINS}
    values["MPC_TILTMAX_AIR"] = math.radians(values["MPC_TILTMAX_AIR"])
    for name in ("MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX"):
        values[name] = math.radians(values[name])
    flown = plant or vehicle
    trim = flown.mass * GRAVITY / (4.0 * flown.thrust_max)
    values["hover_thrust"] = trim if values["MPC_USE_HTE"] > 0.5 else values["MPC_THR_HOVER"]
    values["dt"] = dt
    effect = effectiveness(vehicle_rotors(vehicle))
    mix = mixing_matrix(effect)
    allocated = np.linalg.pinv(mix)[0:3]
    wrench = np.vstack([effect[0:3], -effect[5]])
    values |= {f"mix_{i}_{j}": mix[i, j] for i in range(4) for j in range(6)}
    values |= {f"allocated_{j}_{i}": allocated[j, i] for j in range(3) for i in range(4)}
    values |= {f"wrench_{j}_{i}": wrench[j, i] for j in range(4) for i in range(4)}
    return np.array([values[name] for name in PX4_PARAMETERS], dtype=np.float64)
