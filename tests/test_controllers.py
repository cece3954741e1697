"""Controller interface, actuator limits over the flight envelope, compiled == Python."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flightlab.control.controllers import (Controller, as_float32_values, bs_smc_step,
                                           pd_step)
from flightlab.errors import ConfigError
from flightlab.vehicle import GRAVITY, Vehicle

VEHICLE = Vehicle()
RP_MAX, YAW_MAX = VEHICLE.max_torques()
CONTROLLERS = {name: Controller(name) for name in ("tuned", "paper", "pd")}

angle = st.floats(-np.pi / 4, np.pi / 4)
error = st.floats(-20, 20)
near_zero = st.one_of(st.just(0.0), st.floats(-1e-9, 1e-9), st.floats(-20, 20))


@settings(max_examples=400, deadline=None)
@given(name=st.sampled_from(sorted(CONTROLLERS)), ex=error, ey=error, ez=near_zero,
       vel=st.tuples(*[st.floats(-10, 10)] * 3), roll=angle, pitch=angle, yaw=st.floats(-np.pi, np.pi),
       rates=st.tuples(*[st.floats(-5, 5)] * 3), filtered=st.floats(0.0, 40.0),
       ref_acc=st.tuples(*[st.floats(-3, 3)] * 3))
def test_outputs_finite_and_within_limits(name, ex, ey, ez, vel, roll, pitch, yaw, rates, filtered, ref_acc):
    ctrl = CONTROLLERS[name]
    ctrl.memory[0] = filtered
    state = np.array([ex, ey, 5 + ez, *vel, roll, pitch, yaw, *rates])
    ref = np.array([0, 0, 5, 0, 0, 0, *ref_acc, 0, 0, 0])
    out = ctrl.step(0.0, state, ref)
    values = np.array([out.thrust, out.tau_roll, out.tau_pitch, out.tau_yaw, *out.signals.values()])
    assert np.all(np.isfinite(values))
    assert 0.0 <= out.thrust <= 4 * VEHICLE.thrust_max
    assert abs(out.tau_roll) <= RP_MAX and abs(out.tau_pitch) <= RP_MAX and abs(out.tau_yaw) <= YAW_MAX


@pytest.mark.parametrize("name", ["tuned", "pd"])
def test_hover_equilibrium(name):
    ctrl = Controller(name)
    state = np.array([1, 2, 5, 0, 0, 0, 0, 0, 0.3, 0, 0, 0.0])
    ref = np.array([1, 2, 5, 0, 0, 0, 0, 0, 0, 0.3, 0, 0.0])
    out = ctrl.step(0.0, state, ref)
    assert out.thrust == pytest.approx(VEHICLE.mass * GRAVITY, rel=1e-6)
    assert max(abs(out.tau_roll), abs(out.tau_pitch), abs(out.tau_yaw)) < 1e-6


def test_missing_reference_gives_nan():
    out = Controller("tuned").step(0.0, np.zeros(12), np.full(12, np.nan))
    assert np.isnan(out.thrust)


@pytest.mark.parametrize("kernel, name", [(bs_smc_step, "tuned"), (pd_step, "pd")])
def test_compiled_equals_python(kernel, name):
    ctrl = Controller(name)
    rng = np.random.default_rng(3)
    mem_c, mem_p = ctrl.memory.copy(), ctrl.memory.copy()
    for _ in range(300):
        state = as_float32_values(rng.normal(0, [3, 3, 3, 2, 2, 2, 0.3, 0.3, 2, 1, 1, 1]))
        ref = as_float32_values(rng.normal(0, [3, 3, 3, 1, 1, 1, 0.5, 0.5, 0.5, 1, 0.2, 0]))
        out_c, out_p = np.empty(ctrl.width), np.empty(ctrl.width)
        kernel(state, ref, ctrl.params, mem_c, out_c)
        getattr(kernel, "py_func", kernel)(state, ref, ctrl.params, mem_p, out_p)
        np.testing.assert_allclose(out_c, out_p, rtol=1e-12, atol=1e-12)


def test_batch_run_equals_steps():
    rng = np.random.default_rng(4)
    states = rng.normal(0, 1, (50, 12))
    refs = rng.normal(0, 1, (50, 12))
    a, b = Controller("tuned"), Controller("tuned")
    batch = a.run(states, refs)
    single = [b.step(0.01 * k, states[k], refs[k]) for k in range(50)]
    np.testing.assert_array_equal(batch[:, 0], [o.thrust for o in single])


def test_gain_sets_and_errors(tmp_path):
    assert Controller.for_name("pd").name == "pd"
    with pytest.raises(ConfigError, match="gain set is for pd, not bs-smc"):
        Controller.for_name("bs-smc", "pd")
    with pytest.raises(ConfigError, match="unknown controller"):
        Controller.for_name("lqr")
    bad = tmp_path / "bad.toml"
    bad.write_text('controller = "bs-smc"\n[backstepping]\nx = { alpha1 = 1 }\n')
    with pytest.raises(ConfigError, match=r"bad.toml: backstepping.x.k1: missing \(expected a finite number\)"):
        Controller(str(bad))
    paper = Controller("paper").gains
    assert (paper.sliding_mode.rho, paper.sliding_mode.R, paper.sliding_mode.p, paper.sliding_mode.q) == (18, 34, 1, 3)
    assert paper.backstepping.x.k3 == 57.7 and paper.backstepping.y.alpha1 == 6.31


@pytest.mark.parametrize("model", ["full", "paper"])
@pytest.mark.parametrize("axis, rates", [(0, (0.0, 0.875, -1.75)), (1, (1.125, 0.0, 1.625)), (2, (-0.75, 1.25, 0.0))])
def test_closed_loop_cancels_gyroscopic_coupling(model, axis, rates):
    """Hovering at the reference with the other two body rates non-zero, the law commands zero
    angular acceleration on ``axis``; plant + controller must give exactly that, with three
    unequal inertias (the uncancelled term would be the coupling, e.g. (Iz - Ix)/Iy p r).
    The rates are exact in float32, the precision the controller sees."""
    from flightlab.sim.dynamics import (MODELS, STATE_SIZE, derivative_full, derivative_paper,
                                        initial_state, physics_parameters)
    from flightlab.vehicle import allocate

    vehicle = Vehicle(ixx=0.0020, iyy=0.0031, izz=0.0054, motor_tau=0.0)
    ctrl = Controller("tuned", vehicle)
    state = np.array([0, 0, 5, 0, 0, 0, 0, 0, 0, *rates])
    ref = np.array([0, 0, 5, 0, 0, 0, 0, 0, 0, 0, rates[2], 0.0])
    out = ctrl.step(0.0, state, ref)
    s = initial_state(MODELS[model], vehicle.hover_thrust, (0.0, 0.0, 5.0))
    s[10 if model == "full" else 9:][:3] = rates
    allocate(out.thrust, out.tau_roll, out.tau_pitch, out.tau_yaw, vehicle.lever, vehicle.yaw_per_newton,
             vehicle.thrust_max, s[13:17])
    ds = np.zeros(STATE_SIZE)
    (derivative_full if model == "full" else derivative_paper)(s, s[13:17].copy(), np.zeros(3),
                                                                physics_parameters(vehicle), ds)
    p, q, r = rates
    inertia = (vehicle.ixx, vehicle.iyy, vehicle.izz)
    coupling = ((vehicle.iyy - vehicle.izz) * q * r, (vehicle.izz - vehicle.ixx) * p * r,
                (vehicle.ixx - vehicle.iyy) * p * q)[axis] / inertia[axis]
    assert abs(coupling) > 0.1  # the term to cancel is not small
    angular_acc = ds[(10 if model == "full" else 9) + axis]
    assert abs(angular_acc) < 1e-9 * abs(coupling) + 1e-9


def test_hover_poles_of_the_shipped_sets():
    """Linearised through the whole kernel: BS x loop at its designed poles, PD against its
    state matrix; z loops: PD s^2 + 3.2 s + 3, the tuned SMC inside its boundary layer
    a = -(rho/Phi) R eps^-gamma xi1 - (R eps^-gamma + rho/Phi) xi2 (about -54 xi1 - 15 xi2)."""
    from flightlab.control.linear import describe_poles, hover_poles

    tuned, pd = hover_poles(Controller("tuned").gains), hover_poles(Controller("pd").gains)
    np.testing.assert_allclose(np.sort(tuned["x"].real), [-25.04, -6.00, -1.58, -1.21], atol=0.01)
    g = Controller("pd").gains.pd
    a = np.array([[0, 1, 0, 0], [0, 0, -GRAVITY, 0], [0, 0, 0, 1],
                  [g.kp_att * g.kp_xy / GRAVITY, g.kp_att * g.kd_xy / GRAVITY, -g.kp_att, -g.kd_att]])
    np.testing.assert_allclose(pd["x"], np.sort_complex(np.linalg.eigvals(a)), rtol=1e-5)
    np.testing.assert_allclose(pd["z"], np.sort_complex(np.roots([1, 3.2, 3.0])), rtol=1e-6)
    smc = Controller("tuned").gains.sliding_mode
    slope = smc.R * smc.eps ** (-smc.p / smc.q)
    k1, k2 = smc.rho / smc.boundary_layer * slope, slope + smc.rho / smc.boundary_layer
    assert (k1, k2) == pytest.approx((54.3, 15.4), abs=0.05)
    np.testing.assert_allclose(tuned["z"], np.sort_complex(np.roots([1, k2, k1])), rtol=1e-4)
    assert describe_poles(pd["z"]) == "-1.60 +- 0.66j"
    paper = hover_poles(Controller("paper").gains)   # sign(S): no linearisation of z
    assert np.isnan(paper["z"]).all() and np.isfinite(paper["x"]).all()
