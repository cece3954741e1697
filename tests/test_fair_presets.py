"""Every claim in the comments of a tuned preset holds: re-evaluated, not copied.

A preset written by ``flightlab tune`` records its objective, conditions, result, delay check
and hover poles in its header; the ``fair`` presets add a step response and the altitude law's
ultimate bound. Each line is parsed here and checked against a fresh evaluation.
"""
from __future__ import annotations

import re
from importlib import resources

import numpy as np
import pytest

from flightlab.control.gains import DEFAULT_GAINS, INTEGRAL_SUFFIX, PRESETS, load_gains
from flightlab.control.linear import describe_poles, hover_poles
from flightlab.control.sliding_mode import ultimate_bound
from flightlab.mission import STEP
from flightlab.sim.runner import simulate
from flightlab.tune.objective import Objective, damping_ratios
from flightlab.tune.search import Evaluator

NUMBER = r"(-?[\d.]+)"


def _header(name: str) -> str:
    text = (resources.files("flightlab.control") / f"presets/{name}.toml").read_text()
    return " ".join(line[1:].strip() for line in text.splitlines() if line.startswith("#"))


TUNED = [name for name in PRESETS if "Tuned by flightlab tune" in _header(name)]

RESULTS = [(name, name, "Result") for name in TUNED] + [
    (name, name + INTEGRAL_SUFFIX, "Integral result") for name in TUNED if "Integral result:" in _header(name)]
"""(preset, gain set, claim): the tuned result of each preset, and of its integral action where
its header states one (the same objective, constraints and conditions)."""


def _claim(pattern: str, header: str) -> tuple[str, ...]:
    found = re.search(pattern, header)
    assert found, f"no claim matching {pattern!r}"
    return found.groups()


def test_the_fair_presets_are_the_defaults_and_were_tuned():
    assert DEFAULT_GAINS == {"bs-smc": "fair-bs-smc", "pd": "fair-pd", "px4": "px4-default"}
    assert {DEFAULT_GAINS["bs-smc"], DEFAULT_GAINS["pd"]} <= set(TUNED)
    assert "px4-default" not in TUNED and "PX4's parameter defaults" in _header("px4-default")


def test_the_fair_presets_state_their_integral_action():
    assert [(name, claim) for name, _, claim in RESULTS if claim != "Result"] == [
        ("fair-bs-smc", "Integral result"), ("fair-pd", "Integral result")]


@pytest.mark.parametrize("name, gains, claim", RESULTS, ids=[g for _, g, _ in RESULTS])
def test_objective_constraints_and_result_re_evaluate(name, gains, claim):
    header = _header(name)
    gains = load_gains(gains)
    weight, = _claim(r"\+ " + NUMBER + r" x summed chattering", header)
    max_sat, damping, delay_ms, ratio = _claim(
        r"saturation share <= " + NUMBER + r"; every linearised hover pole damped at least " + NUMBER
        + r"; stable with " + NUMBER + r" ms of added loop delay .*?IAE at most " + NUMBER + " x", header)
    campaign, mission, first, last = _claim(r"Conditions: campaign (\S+), estimator default, mission (\S+); "
                                            r"seeds (\d+)-(\d+)", header)
    value, ix, iy, iz, chat, sat = map(float, _claim(
        claim + r": objective " + NUMBER + r" \(IAE x " + NUMBER + ", y " + NUMBER + ", z " + NUMBER
        + "; chattering " + NUMBER + r" %/s; saturation share " + NUMBER + "; feasible True", header))
    objective = Objective(runs=int(last) - int(first) + 1, first_seed=int(first), weight=float(weight),
                          max_saturation=float(max_sat), min_damping=float(damping), delay=float(delay_ms) / 1000,
                          delay_iae_ratio=float(ratio), campaign=campaign, mission=mission)
    ev = Evaluator(gains.controller, objective, jobs=1)([gains])[0]
    assert ev.feasible and ev.delay_stable
    assert ev.value == pytest.approx(value, abs=0.006)
    np.testing.assert_allclose(ev.iae, (ix, iy, iz), atol=0.06)
    assert ev.chattering == pytest.approx(chat, abs=0.06)
    assert ev.saturation == pytest.approx(sat, abs=6e-5) and ev.saturation <= float(max_sat)


@pytest.mark.parametrize("name", TUNED)
def test_hover_poles_as_stated(name):
    poles = hover_poles(load_gains(name))
    stated_x, stated_z = _claim(r"x loop (.*?); z loop (.*?)\. ", _header(name))
    assert describe_poles(poles["x"]) == stated_x and describe_poles(poles["z"]) == stated_z
    damping, = _claim(r"every linearised hover pole damped at least " + NUMBER, _header(name))
    assert damping_ratios(np.concatenate([poles["x"], poles["z"]])).min() >= float(damping)


def _step_response(gains: str):
    """True position moved on the 1 m step in x and z at t = 1 s, without wind or noise."""
    result = simulate(load_gains(gains).controller, gains, mission=STEP, wind="none", noise="none")
    return result.t - 1.0, result.true[:, :3] - result.true[0, :3]


STEPS = [(name, gains, "Step response" if claim == "Result" else "Integral step response")
         for name, gains, claim in RESULTS if name.startswith("fair-")]


@pytest.mark.parametrize("name, gains, claim", STEPS, ids=[g for _, g, _ in STEPS])
def test_step_response_as_stated(name, gains, claim):
    header = _header(name)
    t, moved = _step_response(gains)
    for axis, k in (("x", 0), ("z", 2)):
        overshoot, settle = map(float, _claim(
            rf"{claim} \(full simulator[^)]*\): .*?1 m step in {axis}: overshoot {NUMBER} %, 2 % settling {NUMBER} s",
            header))
        x = moved[:, k]
        assert 100 * (x.max() - 1.0) == pytest.approx(overshoot, abs=0.06)
        outside = np.nonzero(np.abs(x - 1.0) > 0.02)[0]
        assert t[outside[-1]] == pytest.approx(settle, abs=0.015)


def test_altitude_law_and_its_bound_as_stated():
    header = _header("fair-bs-smc")
    smc = load_gains("fair-bs-smc").sliding_mode
    assert "practical terminal sliding mode" in header and smc.surface == "terminal" and smc.boundary_layer > 0
    s_stated, xi1_stated = map(float, _claim(r"leaves \|S\| <= " + NUMBER + r" m/s and an altitude error <= "
                                             + NUMBER + " cm", header))
    s_max, xi1_max = ultimate_bound("terminal", smc.R, smc.p / smc.q, smc.eps, smc.rho, smc.boundary_layer, 1.0)
    assert s_max == pytest.approx(s_stated, abs=6e-4) and 100 * xi1_max == pytest.approx(xi1_stated, abs=6e-3)
