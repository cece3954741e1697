"""Every claim in the comments of a tuned preset holds: re-evaluated, not copied.

A preset written by ``flightlab tune`` records its objective, conditions, result, delay check
and hover poles in its header; the ``fair`` presets add a step response and the altitude law's
ultimate bound. Each line is parsed here and checked against a fresh evaluation.
"""
from __future__ import annotations

import re
from dataclasses import replace
from importlib import resources

import numpy as np
import pytest

from flightlab.control.gains import DEFAULT_GAINS, INTEGRAL_GAINS, INTEGRAL_SUFFIX, PRESETS, load_gains
from flightlab.control.linear import describe_poles, hover_poles
from flightlab.control.sliding_mode import ultimate_bound
from flightlab.tune.objective import damping_ratios
from flightlab.tune.space import (BoundHit, bound_hits, free_parameters, integral_start, search_bounds, start_values,
                                  widen)
from tuned_headers import NUMBER, claim, header_of, result_holds, steps_hold


def _header(name: str) -> str:
    return header_of((resources.files("flightlab.control") / f"presets/{name}.toml").read_text())


TUNED = [name for name in PRESETS if "Tuned by flightlab tune" in _header(name)]

RESULTS = [(name, name, "Result") for name in TUNED] + [
    (name, name + INTEGRAL_SUFFIX, "Integral result") for name in TUNED if "Integral result:" in _header(name)]
"""(preset, gain set, claim): the tuned result of each preset, and of its integral action where
its header states one (the same objective, constraints and conditions)."""


def test_the_fair_presets_are_the_defaults_and_were_tuned():
    assert DEFAULT_GAINS == {"bs-smc": "fair-bs-smc", "pd": "fair-pd", "px4": "px4-default"}
    assert {DEFAULT_GAINS["bs-smc"], DEFAULT_GAINS["pd"]} <= set(TUNED)
    assert "px4-default" not in TUNED and "PX4's parameter defaults" in _header("px4-default")


def test_the_fair_presets_state_their_integral_action():
    assert [(name, label) for name, _, label in RESULTS if label != "Result"] == [
        ("fair-bs-smc", "Integral result"), ("fair-pd", "Integral result")]


@pytest.mark.parametrize("name, gains, label", RESULTS, ids=[g for _, g, _ in RESULTS])
def test_objective_constraints_and_result_re_evaluate(name, gains, label):
    result_holds(load_gains(gains), _header(name), label)


@pytest.mark.parametrize("name", TUNED)
def test_hover_poles_as_stated(name):
    poles = hover_poles(load_gains(name))
    stated_x, stated_z = claim(r"x loop (.*?); z loop (.*?)\. ", _header(name))
    assert describe_poles(poles["x"]) == stated_x and describe_poles(poles["z"]) == stated_z
    damping, = claim(r"every linearised hover pole damped at least " + NUMBER, _header(name))
    assert damping_ratios(np.concatenate([poles["x"], poles["z"]])).min() >= float(damping)


STEPS = [(name, gains, "Step response" if label == "Result" else "Integral step response")
         for name, gains, label in RESULTS if name.startswith("fair-")]


@pytest.mark.parametrize("name, gains, label", STEPS, ids=[g for _, g, _ in STEPS])
def test_step_response_as_stated(name, gains, label):
    steps_hold(gains, _header(name), label)


def test_altitude_law_and_its_bound_as_stated():
    header = _header("fair-bs-smc")
    smc = load_gains("fair-bs-smc").sliding_mode
    assert "practical terminal sliding mode" in header and smc.surface == "terminal" and smc.boundary_layer > 0
    s_stated, xi1_stated = map(float, claim(r"leaves \|S\| <= " + NUMBER + r" m/s and an altitude error <= "
                                             + NUMBER + " cm", header))
    s_max, xi1_max = ultimate_bound("terminal", smc.R, smc.p / smc.q, smc.eps, smc.rho, smc.boundary_layer, 1.0)
    assert s_max == pytest.approx(s_stated, abs=6e-4) and 100 * xi1_max == pytest.approx(xi1_stated, abs=6e-3)


@pytest.mark.parametrize("name, gains, label", RESULTS, ids=[g for _, g, _ in RESULTS])
def test_no_tuned_gain_is_at_a_bound_of_its_search_box(name, gains, label):
    """Every free gain ends clear (by more than 2 %) of its box, widened where the header says so:
    the box did not decide the gain."""
    header = _header(name)
    tuned = load_gains(gains)
    if label == "Result":
        start = load_gains(claim(r"from the gain set '([^']+)'", header)[0])
        widened = re.findall(r"restart \d+: (\S+) at its (lower|upper) bound x(\d+(?:\.\d+)?)",
                             claim(r"Search: (.*?) Result", header)[0])
    else:   # the integral gains, from INTEGRAL_START each, every other gain held
        start, widened = tuned, []
        for section, gain in INTEGRAL_GAINS[tuned.controller]:
            start = replace(start, **{section: replace(getattr(start, section), **{gain: 0.0})})
        start = integral_start(start)
    names = [p.name for p in free_parameters(start)]
    lower, upper = search_bounds(start)
    for gain, side, factor in widened:
        lower, upper, _ = widen([BoundHit(names.index(gain), -1 if side == "lower" else 1, float(factor))], lower, upper)
    x = np.log(start_values(replace(tuned, integral=start.integral)) / start_values(start))
    assert bound_hits(x, lower, upper) == [], [names[h.index] for h in bound_hits(x, lower, upper)]
