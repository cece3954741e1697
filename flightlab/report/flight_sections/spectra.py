"""Spectral sections: the spectrum of the controls and rates, and spectrograms (PSD over time).

Spectra use :func:`flightlab.analysis.spectrum.welch_psd`; a spectrogram is a coarse grid of
short-time PSDs (summed over the three axes, in dB), drawn as an image.
"""
from __future__ import annotations

import numpy as np

from flightlab.io.ulog.topics import RawTopics
from flightlab.report.charts import Chart, Line, Panel, group_style
from flightlab.report.flight_sections.series import seconds
from flightlab.analysis.spectrum import welch_psd

SPECTROGRAM_COLUMNS = 240
"""Time bins of a spectrogram at most (its segments overlap by half where the log is short)."""

SPECTROGRAM_SEGMENT = 256
"""Samples per short-time PSD (frequency resolution: rate / 256)."""


def _axes(raw: RawTopics, alternatives: tuple[tuple[str, tuple[str, str, str]], ...]):
    """(topic, timestamps [us], three axes) of the first alternative the log has, else None."""
    for topic, fields in alternatives:
        table = raw.table(topic)
        if table is not None and len(table["timestamp"]) >= 16 and all(f in table for f in fields):
            return topic, table["timestamp"], [np.asarray(table[f], dtype=np.float64) for f in fields]
    return None


def _section_axes(s, raw: RawTopics, key: str, title: str, alternatives: tuple[tuple[str, tuple[str, str, str]], ...]):
    """Open the section ``title`` and return :func:`_axes`; without data, say so in one line and return None."""
    s.heading(title, key)
    found = _axes(raw, alternatives)
    if found is None:
        s.missing(f"No data for the {title.lower()} in this log ({', '.join(t for t, _ in alternatives)}).")
    return found


def spectrum_section(s, raw: RawTopics, key: str, title: str, unit: str,
                     alternatives: tuple[tuple[str, tuple[str, str, str]], ...], labels: tuple[str, str, str]) -> None:
    """The PSD per axis of the first alternative topic the log has."""
    if (found := _section_axes(s, raw, key, title, alternatives)) is None:
        return
    topic, stamps, axes = found
    columns, lines = {}, []
    for i, (label, values) in enumerate(zip(labels, axes)):
        freq, psd = welch_psd(stamps / 1e6, values)
        columns["f"], columns[f"a{i}"] = freq, 10.0 * np.log10(np.maximum(psd, 1e-20))
        lines.append(Line(f"{key}/psd", "f", f"a{i}", label, *group_style(i)))
    s.book.add(f"{key}/psd", columns)
    s.chart(Chart(key, [Panel(f"PSD [dB ({unit})²/Hz]", lines)], xlabel="frequency [Hz]", panel_height=220),
            title, f"Power spectral density per axis ({topic}, Welch, Hann window).")


def spectrogram(t: np.ndarray, axes: list[np.ndarray], segment: int = SPECTROGRAM_SEGMENT,
                columns: int = SPECTROGRAM_COLUMNS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Short-time PSD of the axes summed, on a coarse grid.

    Parameters
    ----------
    t : ndarray
        Sample times [s] (the median interval sets the rate).
    axes : list of ndarray
        Signals sampled at ``t`` (NaN samples count as 0).
    segment : int
        Samples per short-time PSD (Hann window); shortened to the signal's length.
    columns : int
        Time bins at most.

    Returns
    -------
    times : ndarray
        Centre of each time bin [s], uniformly spaced (to a sample).
    frequency : ndarray
        [Hz], 0 to the Nyquist frequency.
    grid : ndarray
        PSD [dB (unit²/Hz)], shape ``(len(frequency), len(times))``.
    """
    t = np.asarray(t, dtype=np.float64)
    rate = 1.0 / float(np.median(np.diff(t)))
    n = min(segment, 2 ** int(np.log2(len(t))))
    span = len(t) - n
    starts = np.linspace(0, span, min(columns, span // (n // 2) + 1)).astype(np.int64)
    window = np.hanning(n)
    power = np.zeros((len(starts), n // 2 + 1))
    for values in axes:
        blocks = np.nan_to_num(np.asarray(values, dtype=np.float64))[starts[:, None] + np.arange(n)]
        blocks = (blocks - blocks.mean(axis=1, keepdims=True)) * window
        power += np.abs(np.fft.rfft(blocks, axis=1)) ** 2 / (rate * np.sum(window**2))
    power[:, 1:-1] *= 2.0
    times = t[0] + (starts + n / 2) / rate
    return times, np.fft.rfftfreq(n, 1.0 / rate), 10.0 * np.log10(np.maximum(power.T, 1e-20))


def spectrogram_section(s, raw: RawTopics, t0_us: int, key: str, title: str, unit: str,
                        alternatives: tuple[tuple[str, tuple[str, str, str]], ...]) -> None:
    """The spectrogram of the first alternative topic the log has."""
    if (found := _section_axes(s, raw, key, title, alternatives)) is None:
        return
    topic, stamps, axes = found
    times, freq, grid = spectrogram(seconds(stamps, t0_us), axes)
    source = s.book.add(f"{key}/grid", {"t": times, "f": freq, "psd": grid.ravel()})
    s.chart(Chart(key, [Panel("frequency [Hz]", [Line(source, "t", "f", None, kind="image", z="psd", hover=False)])],
                  panel_height=260),
            title, f"Power spectral density over time, summed over x, y and z [dB ({unit})²/Hz] ({topic}, "
            f"{SPECTROGRAM_SEGMENT}-sample Hann segments): a line that stays at one frequency is a vibration, one that "
            "moves with the throttle comes from the motors.")


def fifo_section(s, raw: RawTopics) -> None:
    """The FIFO IMU data (every raw sample of the sensors), which PX4 logs only in its high-rate IMU profile."""
    s.heading("FIFO IMU data", "fifo")
    present = [t for t in ("sensor_accel_fifo", "sensor_gyro_fifo") if raw.table(t) is not None]
    if not present:
        s.missing("No FIFO IMU data in this log (sensor_accel_fifo, sensor_gyro_fifo: logged only with "
                  "SDLOG_PROFILE's high-rate IMU bit).")
        return
    s.missing(f"FIFO IMU topics logged ({', '.join(present)}) but not drawn: their raw samples are not decoded "
              "by flightlab; the spectrograms use sensor_combined and vehicle_angular_velocity.")
