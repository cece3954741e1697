"""Identification of the simulator's sensor and vehicle model from real PX4 logs (``flightlab calibrate``).

``allan`` (Allan deviation), ``segments`` (rest, hover, manoeuvres), one module per quantity
group (``imu``, ``baro``, ``gps``, ``thrust``, ``wind``), ``identify`` (a log's raw topics ->
quantities), ``write`` (the campaign TOML). See docs/calibration.md.

Names only here: the command line states them without loading the identification.
"""

BASE = "paper-outdoor"
"""The preset whose values stand where the logs support none."""

SECTIONS = ("imu", "baro", "gps", "vehicle", "wind")
"""The campaign sections a log can calibrate (the first part of every quantity's key)."""
