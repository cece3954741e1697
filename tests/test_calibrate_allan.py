"""The overlapping Allan deviation recovers the noise terms of synthetic IMU noise."""
from __future__ import annotations

import numpy as np
import pytest

from flightlab.calibrate.allan import allan_deviation, edf_overlapping, noise_terms

RATE = 100.0
DENSITY = 1e-3   # rad/s/sqrt(Hz)
WALK = 1e-3      # rad/s^2/sqrt(Hz): the walk dominates from tau = sqrt(3) DENSITY / WALK = 1.7 s


def synthetic(seconds: float, seed: int, density: float = DENSITY, walk: float = WALK) -> np.ndarray:
    """White rate noise of ``density`` plus a rate random walk of ``walk``, sampled at RATE."""
    rng = np.random.default_rng(seed)
    n = int(seconds * RATE)
    return density * np.sqrt(RATE) * rng.standard_normal(n) + np.cumsum(walk / np.sqrt(RATE) * rng.standard_normal(n))


@pytest.mark.parametrize("seed", [0, 1])
def test_white_noise_and_random_walk_recovered_within_10_percent(seed):
    terms = noise_terms(allan_deviation(synthetic(1800.0, seed), 1.0 / RATE))
    assert terms.density == pytest.approx(DENSITY, rel=0.10)
    assert terms.walk == pytest.approx(WALK, rel=0.10)
    assert terms.density_ci[0] <= DENSITY <= terms.density_ci[1]
    assert terms.walk_ci[0] <= WALK <= terms.walk_ci[1]


def test_white_noise_alone_has_slope_minus_half_and_no_walk():
    dev = allan_deviation(synthetic(600.0, 3, walk=0.0), 1.0 / RATE)
    slope = np.polyfit(np.log(dev.tau[:6]), np.log(dev.adev[:6]), 1)[0]
    assert slope == pytest.approx(-0.5, abs=0.05)
    terms = noise_terms(dev, samples=10)
    assert terms.walk < 0.05 * DENSITY
    assert terms.bias_instability is None  # the deviation still falls at the longest tau


def test_interval_narrows_with_degrees_of_freedom_and_covers_the_estimate():
    dev = allan_deviation(synthetic(200.0, 4), 1.0 / RATE)
    assert np.all(np.diff(dev.edf[:5]) < 0)
    assert np.all((dev.low < dev.adev) & (dev.adev < dev.high))
    assert np.all(np.diff((dev.high - dev.low)[:5] / dev.adev[:5]) > 0)


def test_edf_white_noise_at_m_1_is_about_the_sample_count():
    # NIST SP 1065 Table 5: 3(N-1)/2 - 2(N-2)/N, times 4/9, for m = 1
    assert edf_overlapping(1001, np.array([1]), np.array([0]))[0] == pytest.approx(
        (1.5 * 1000 - 2 * 999 / 1001) * 4 / 9)


def test_bias_instability_needs_ten_times_the_minimum_tau():
    long = noise_terms(allan_deviation(synthetic(1800.0, 5, walk=1e-4), 1.0 / RATE), samples=5)
    assert long.bias_instability is not None and long.tau_min * 10 <= 1800.0
    short = noise_terms(allan_deviation(synthetic(40.0, 5, walk=2e-4), 1.0 / RATE), samples=5)
    assert short.bias_instability is None
