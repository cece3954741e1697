"""Identification of the simulator's sensor and vehicle model from real PX4 logs (``flightlab calibrate``).

``allan`` (Allan deviation), ``segments`` (rest, hover, manoeuvres), one module per quantity
group (``imu``, ``baro``, ``gps``, ``thrust``, ``wind``), ``identify`` (a log's raw topics ->
quantities), ``write`` (the campaign TOML). See docs/calibration.md.
"""
