"""Campaigns: the run-to-run outdoor conditions of a set of flights, drawn from stated distributions.

- :mod:`~flightlab.campaign.spec`: the file format, its schema and validation;
- :mod:`~flightlab.campaign.draw`: one run's conditions and the per-component random streams;
- :mod:`~flightlab.campaign.build`: conditions -> the simulator's vehicle, wind, sensors, battery.

Shipped campaigns live in ``presets/``; docs/simulator.md justifies every distribution.
"""
