"""Metrics that see the controller: spectral chattering of the motor commands, the sliding regime."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import flightlab
from flightlab.analysis.control_metrics import (CHATTER_BAND_HZ, command_chattering, controller_metrics,
                                                sliding_regime)
from flightlab.analysis.spectrum import band_power

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


def test_spectral_chattering_of_a_20_hz_sinusoid_is_its_analytic_power():
    """A^2 / 2 in the band for a 20 Hz sinusoid of amplitude A %, nothing for a 3 Hz one."""
    t = np.arange(7300) / 100.0
    amplitude = np.array([2.0, 0.5, 0.0, 3.0])   # [% of the PWM range]
    pct = 40.0 + amplitude * np.sin(2 * np.pi * 20.0 * t[:, None] + 0.7) + 5.0 * np.sin(2 * np.pi * 3.0 * t)[:, None]
    out = command_chattering(t, 1000.0 + 10.0 * pct)
    for i, a in enumerate(amplitude):
        assert out[f"chatter_motor_{i + 1}"] == pytest.approx(a**2 / 2.0, rel=1e-6, abs=1e-6)
    assert out["chatter_motors"] == pytest.approx(np.mean(amplitude**2 / 2.0), rel=1e-6)
    assert CHATTER_BAND_HZ == (10.0, 50.0)
    assert band_power(t, 5.0 * np.sin(2 * np.pi * 3.0 * t), 1.0, 10.0) == pytest.approx(12.5, rel=1e-6)


def test_sliding_regime_counts_the_boundary_layer_and_sign_changes():
    rate = 100.0
    s = np.tile([0.5, -0.5, 2.0, 2.0], 250)   # 1000 samples: sign changes at 0.5->-0.5 and -0.5->2.0
    out = sliding_regime(s, boundary_layer=1.0, rate_hz=rate)
    assert out["smc_outside_share"] == pytest.approx(0.5)
    changes = 2 * 250   # the 2.0 -> 0.5 step at each period boundary keeps the sign
    assert out["smc_sign_changes_per_s"] == pytest.approx(changes * rate / 1000)
    assert sliding_regime(s, 0.0, rate)["smc_outside_share"] == 1.0   # sign(S) acts at every sample
    assert sliding_regime(np.zeros(5), 1.0, rate)["smc_sign_changes_per_s"] == 0.0


def test_sample_bs_smc_log_stays_inside_its_boundary_layer():
    """The shipped fair BS+SMC set never leaves its boundary layer on a sample log (replayed S), and
    its motor commands carry more power above 10 Hz than the PD's."""
    bs = controller_metrics(flightlab.load(SAMPLES / "bs-smc_paper-calibrated_run00.ulg.gz"))
    pd_ = controller_metrics(flightlab.load(SAMPLES / "pd_paper-calibrated_run00.ulg.gz"))
    assert bs["smc_boundary_layer"] == pytest.approx(0.8758173396619835)
    assert bs["smc_outside_share"] == 0.0 and bs["smc_sign_changes_per_s"] > 0.0
    assert "smc_outside_share" not in pd_
    assert bs["chatter_motors"] > 5.0 * pd_["chatter_motors"] > 0.0
