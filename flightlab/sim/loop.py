"""The compiled closed loop: sensors -> controller (100 Hz, zero-order hold) -> mixer -> RK4 (1 kHz)."""
from __future__ import annotations

import math

import numpy as np

from flightlab.control._jit import jit
from flightlab.control.controllers import step_kernel
from flightlab.sim.dynamics import (STATE_SIZE, V_LEVER, V_TMAX, V_YPN, euler_to_quat, quat_to_euler,
                                    rk4_step, true_state)
from flightlab.vehicle import allocate

CRASH_ALTITUDE = -2.0
"""Below this altitude [m] the vehicle has hit the ground: the run stops."""

CRASH_DISTANCE = 100.0
"""Further than this [m] from the reference the run is lost: it stops."""


@jit
def _f32(v):
    return np.float64(np.float32(v))


@jit
def fly(model, s, kind, ctrl_params, ctrl_mem, refs, noise, wind, veh, substeps, dt,
        out_true, out_truth, out_seen, out_q, out_ref, out_ctrl, out_motor):
    """Fly ``len(refs)`` control periods from state ``s`` (modified in place).

    Parameters
    ----------
    model : int
        MODEL_FULL or MODEL_PAPER.
    s : ndarray (17,)
        Initial state.
    kind, ctrl_params, ctrl_mem
        Controller kernel id (:data:`flightlab.control.controllers.KERNELS`), its parameters and memory.
    refs, noise : ndarray (n, 12)
        Reference and estimate error per control period.
    wind : ndarray (n, 3)
        Wind (NED) per control period [m/s], held over its physics steps (turbulence and gusts
        vary far slower than 100 Hz).
    veh : ndarray
        Vehicle parameters (:func:`flightlab.sim.dynamics.physics_parameters`).
    substeps : int
        Physics steps per control period.
    dt : float
        Physics step [s].
    out_* : ndarray
        Per control period: true paper state (12), NED truth (13), the float32 estimate the
        controller saw (12), its attitude quaternion (4), the float32 reference (12), controller
        outputs (8), motor thrust commands (4) [N].

    Returns
    -------
    steps : int
        Control periods flown (fewer than n if it crashed).
    crashed : bool
    """
    k1, k2, k3, k4, stage = (np.zeros(STATE_SIZE), np.zeros(STATE_SIZE), np.zeros(STATE_SIZE),
                             np.zeros(STATE_SIZE), np.zeros(STATE_SIZE))
    paper = np.zeros(12)
    truth = np.zeros(13)
    est = np.zeros(12)
    qe = np.zeros(4)
    rf = np.zeros(12)
    cmd = np.zeros(4)
    lever, ypn, tmax = veh[V_LEVER], veh[V_YPN], veh[V_TMAX]
    n = refs.shape[0]
    for k in range(n):
        true_state(model, s, paper, truth)
        tilt = math.cos(paper[6]) * math.cos(paper[7])
        ok = True
        for i in range(12):
            if not math.isfinite(paper[i]):
                ok = False
        dist = math.sqrt((paper[0] - refs[k, 0]) ** 2 + (paper[1] - refs[k, 1]) ** 2)
        if not ok or paper[2] < CRASH_ALTITUDE or tilt < 0.0 or dist > CRASH_DISTANCE:
            return k, True
        for i in range(12):
            est[i] = paper[i] + noise[k, i]
        euler_to_quat(est[6], est[7], est[8], qe)
        for i in range(4):
            qe[i] = _f32(qe[i])
        est[6], est[7], est[8] = quat_to_euler(qe[0], qe[1], qe[2], qe[3])
        for i in range(12):
            est[i] = _f32(est[i])
            rf[i] = _f32(refs[k, i])
        step_kernel(kind, est, rf, ctrl_params, ctrl_mem, out_ctrl[k])
        allocate(out_ctrl[k, 0], out_ctrl[k, 1], out_ctrl[k, 2], out_ctrl[k, 3], lever, ypn, tmax, cmd)
        for i in range(12):
            out_true[k, i] = paper[i]
            out_seen[k, i] = est[i]
            out_ref[k, i] = rf[i]
        for i in range(13):
            out_truth[k, i] = truth[i]
        for i in range(4):
            out_q[k, i] = qe[i]
            out_motor[k, i] = cmd[i]
        gust = wind[k]
        for j in range(substeps):
            rk4_step(model, s, cmd, gust, veh, dt, k1, k2, k3, k4, stage)
    return n, False
