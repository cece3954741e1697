"""Draw one run's conditions from a campaign, and the random streams that make runs paired.

Every component (wind, gusts, battery, vehicle, GPS, baro, IMU, magnetometer, take-off) has its
own child of the run's seed, split once more into a stream for the drawn conditions and one for
the component's noise series. Conditions shared by the campaign, or by one of its airframes,
draw from children of the campaign's seed instead. A controller that consumes one series differently cannot shift
another, so run i of every controller flies the same conditions and the same noise.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from flightlab.campaign.spec import SCHEMA, Campaign

COMPONENTS = ("wind", "gusts", "battery", "vehicle", "gps", "baro", "imu", "mag", "takeoff")
"""One random stream pair per component; the campaign sections are named after them."""

RUN_STREAMS, CAMPAIGN_STREAMS, AIRFRAME_STREAMS = 0, 1, 2


def component_streams(seed: int, kind: int = RUN_STREAMS,
                      index: int | None = None) -> dict[str, tuple[np.random.Generator, np.random.Generator]]:
    """(conditions, series) generators per component for a run seed (or the campaign seed, or
    airframe ``index`` of the campaign seed)."""
    root = np.random.SeedSequence(entropy=seed, spawn_key=(kind,) if index is None else (kind, index))
    return {name: tuple(np.random.default_rng(s) for s in child.spawn(2))
            for name, child in zip(COMPONENTS, root.spawn(len(COMPONENTS)))}


def draw_value(spec: Any, size: int, rng: np.random.Generator) -> list[float]:
    """``size`` draws of one condition (a constant or a distribution table)."""
    if not isinstance(spec, dict):
        return [float(spec)] * size
    dist = spec["dist"]
    if dist == "uniform":
        values = rng.uniform(spec["low"], spec["high"], size)
    elif dist == "normal":
        values = spec["mean"] + spec["sigma"] * rng.standard_normal(size)
    elif dist == "lognormal":
        values = spec["median"] * np.exp(spec["sigma"] * rng.standard_normal(size))
    else:
        values = rng.poisson(spec["mean"], size).astype(float)
    return [float(v) for v in values]


def draw_conditions(campaign: Campaign, seed: int, duration: float) -> dict[str, Any]:
    """The drawn conditions of run ``seed``: one JSON-ready dict (logged with the run).

    Parameters
    ----------
    campaign : Campaign
    seed : int
        The run's seed.
    duration : float
        Mission duration [s] (gust start times are drawn over it).
    """
    airframe = airframe_of(campaign, seed)
    streams_of = {"run": component_streams(seed, RUN_STREAMS),
                  "campaign": component_streams(campaign.seed, CAMPAIGN_STREAMS),
                  "airframe": component_streams(campaign.seed, AIRFRAME_STREAMS, airframe)}
    run = streams_of["run"]
    conditions: dict[str, Any] = {"campaign": campaign.name, "seed": seed, "preflight": campaign.preflight}
    if campaign.scenario is not None:
        conditions["scenario"] = campaign.scenario
    if campaign.airframes > 1:
        conditions["airframe"] = airframe
    for section, keys in SCHEMA.items():
        if section == "gusts":
            continue
        given = campaign.sections.get(section, {})
        drawn = {}
        for key, shape in keys.items():
            if key in given:
                spec = given[key]
                streams = streams_of[spec.get("scope", "run") if isinstance(spec, dict) else "run"]
                values = draw_value(spec, shape.size, streams[section][0])
                drawn[key] = values[0] if shape.size == 1 else values
        conditions[section] = drawn
    conditions["gusts"] = _draw_gusts(campaign.sections.get("gusts", {}), conditions["wind"].get("direction", 0.0),
                                      run["gusts"][0], duration)
    conditions["events"] = [dict(e) for e in campaign.events]
    return conditions


def airframe_of(campaign: Campaign, seed: int) -> int:
    """The airframe run ``seed`` flies: ``seed mod K`` of the campaign's K airframes (0 with one)."""
    return seed % campaign.airframes


def _draw_gusts(spec: dict[str, Any], wind_direction: float, rng: np.random.Generator,
                duration: float) -> list[dict[str, float]]:
    """Discrete gusts of one run: a count, then amplitude, length, direction and start per gust."""
    count = int(draw_value(spec.get("count", 0), 1, rng)[0])
    gusts = []
    for _ in range(count):
        gusts.append({"start": float(rng.uniform(0.0, duration)),
                      "amplitude": draw_value(spec.get("amplitude", 0.0), 1, rng)[0],
                      "length": draw_value(spec.get("length", 60.0), 1, rng)[0],
                      "direction": wind_direction + draw_value(spec.get("direction_offset", 0.0), 1, rng)[0]})
    return gusts
