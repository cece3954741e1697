"""Delay margin by bisection: the search on synthetic predicates, a loop with an analytic margin,
and one simulated case."""
from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from flightlab.cli import app

from flightlab.tune.delay_margin import TOLERANCE, bisect_margin, delay_margin, margin_of


def test_bisection_finds_a_threshold_within_its_tolerance():
    calls = []

    def stable(d):
        calls.append(d)
        return d <= 0.0734

    margin = bisect_margin(stable)
    assert 0.0734 - TOLERANCE <= margin <= 0.0734
    assert len(calls) <= 10 and max(calls) == 0.2
    assert bisect_margin(lambda d: True) == 0.2


def test_a_pass_beyond_an_unstable_gap_is_rechecked():
    """Stable up to 50 ms and again in a narrow pocket around 100 ms: the first bisection lands in
    the pocket, the check 2 ms below it fails, and the search below finds the true margin."""
    margin = bisect_margin(lambda d: d <= 0.05 or 0.0995 < d < 0.1005)
    assert 0.05 - TOLERANCE <= margin <= 0.05


def _delayed_integrator_stable(gain: float, delay: float, dt: float = 5e-4, duration: float = 20.0) -> bool:
    """x' = -gain x(t - delay) (the loop gain/s with a delay) flown by Euler from x = 1: stable when the
    last quarter's energy is below the first's. Its delay margin is (pi / 2) / gain."""
    lag, n = int(round(delay / dt)), int(duration / dt)
    x = np.ones(n + lag + 1)
    for k in range(lag, n + lag):
        x[k + 1] = x[k] - dt * gain * x[k - lag]
    q = n // 4
    return float(np.sum(x[-q:] ** 2)) < float(np.sum(x[lag:lag + q] ** 2))


def test_bisection_finds_the_analytic_margin_of_a_delayed_integrator():
    gain = 10.0   # crossover 10 rad/s, phase margin 90 deg: margin pi / 20 s = 157.1 ms
    margin = bisect_margin(lambda d: _delayed_integrator_stable(gain, d))
    assert margin == pytest.approx(np.pi / 2 / gain, abs=0.005)


def test_fair_pd_margin_on_one_simulated_seed():
    """Seed 0 of the reference campaign: the PD's body-rate power stays within 4x up to 33 ms of
    added delay (the delay 2 ms below re-checked), not beyond."""
    (seed,) = delay_margin("pd", "fair-pd", [0], campaign="paper-outdoor", mission="paper-smooth")
    assert seed.margin == pytest.approx(0.033) and seed.reference_power > 0.0 and 2 <= seed.flights <= 10
    assert margin_of([seed]) == seed.margin


def test_the_added_delay_is_resolved_to_the_millisecond():
    """Seed 0 of fair-bs-smc stays within 4x of its body-rate power up to 27 ms: a delay between
    two control periods reaches the motors as such (physics steps of 1 ms), not rounded to 20 or 30 ms."""
    (seed,) = delay_margin("bs-smc", "fair-bs-smc", [0], campaign="paper-outdoor", mission="paper-smooth")
    assert seed.margin == pytest.approx(0.027)


def test_margin_command_json():
    result = CliRunner().invoke(app, ["margin", "-c", "pd", "--seeds", "1", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["gains"] == "fair-pd" and out["margin_s"] == pytest.approx(0.033)
    assert [s["seed"] for s in out["seeds"]] == [0]
    bad = CliRunner().invoke(app, ["margin", "-c", "nope"])
    assert bad.exit_code == 2 and "unknown controller" in bad.output
