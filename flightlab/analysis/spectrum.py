"""Power spectral density of a sampled signal (Welch's method with a Hann window)."""
from __future__ import annotations

import numpy as np


def welch_psd(t: np.ndarray, values: np.ndarray, segment: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD of ``values`` sampled at times ``t`` [s].

    Parameters
    ----------
    t : ndarray
        Sample times [s] (the median interval sets the rate).
    values : ndarray
        Samples (NaN samples are dropped).
    segment : int
        Samples per segment (halved overlap); shortened for short signals.

    Returns
    -------
    frequency : ndarray
        [Hz], 0 to the Nyquist frequency.
    psd : ndarray
        [unit^2/Hz].
    """
    ok = np.isfinite(values)
    t, values = np.asarray(t)[ok], np.asarray(values, dtype=np.float64)[ok]
    if len(values) < 16:
        return np.zeros(0), np.zeros(0)
    rate = 1.0 / float(np.median(np.diff(t)))
    n = min(segment, 2 ** int(np.log2(len(values))))
    starts = np.arange(0, len(values) - n + 1, n // 2)
    window = np.hanning(n)
    blocks = values[starts[:, None] + np.arange(n)]
    blocks = (blocks - blocks.mean(axis=1, keepdims=True)) * window
    power = np.mean(np.abs(np.fft.rfft(blocks, axis=1)) ** 2, axis=0) / (rate * np.sum(window**2))
    power[1:-1] *= 2.0
    return np.fft.rfftfreq(n, 1.0 / rate), power


def band_power(t: np.ndarray, values: np.ndarray, low_hz: float, high_hz: float | None = None,
               segment: int = 512) -> float:
    """Power of ``values`` in the band ``low_hz`` <= f <= ``high_hz`` [unit^2]: the integral of
    :func:`welch_psd` over the band (a sinusoid of amplitude A inside it gives A^2 / 2).

    Parameters
    ----------
    t : ndarray
        Sample times [s].
    values : ndarray
        Samples.
    low_hz, high_hz : float
        Band edges [Hz]; ``high_hz`` None: up to the Nyquist frequency.
    segment : int
        Welch segment length [samples].

    Returns
    -------
    float
        [unit^2]; NaN for fewer than 16 finite samples.
    """
    frequency, psd = welch_psd(t, values, segment)
    if len(frequency) < 2:
        return float("nan")
    high = frequency[-1] if high_hz is None else high_hz
    band = (frequency >= low_hz) & (frequency <= high)
    return float(psd[band].sum() * (frequency[1] - frequency[0]))
