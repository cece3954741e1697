"""A study's cells (one setting of every factor) and its flights (cells x seeds x controllers).

Pair i of every cell flies seed ``seed + i`` with both controllers: within a cell the two
controllers meet the same drawn conditions and noise (paired), and across cells pair i shares
its seed, so the difference between cells is the factor's, not the draw's.

A cell's key is a digest of what it flies (the cell's campaign as data, the mission, the
estimator, the added loop delay), not of the study file: a changed study file changes the keys
of the cells it changes only, and those alone are flown again.
"""
from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from flightlab.campaign.spec import Campaign, campaign_data, parse_campaign
from flightlab.errors import ConfigError
from flightlab.study.spec import AIRFRAMES, CONTROL_DELAY, Study


@dataclass(frozen=True)
class Cell:
    """One setting of every factor.

    Attributes
    ----------
    index : int
        Position in the study's design.
    values : dict
        Factor name -> its value in this cell.
    campaign : Campaign
        The base campaign with the factors' values set.
    control_delay : float
        Added loop delay [s].
    key : str
        Digest of what the cell flies (see the module docstring).
    """

    index: int
    values: dict[str, float]
    campaign: Campaign
    control_delay: float
    key: str

    def label(self) -> str:
        """``wind=4, gps=0.5``."""
        return ", ".join(f"{k}={v:g}" for k, v in self.values.items())


def _set(data: dict[str, Any], quantity: str, value: float) -> None:
    """Set ``quantity`` (``airframes``, ``section.key``, ``section.key.param`` or ``events.TYPE.FIELD``)
    in campaign data."""
    parts = quantity.split(".")
    if quantity == AIRFRAMES:
        data[AIRFRAMES] = int(value)
        return
    if parts[0] == "events":
        for event in data["events"]:
            if event["type"] == parts[1]:
                event[parts[2]] = value
        return
    section = data.setdefault(parts[0], {})
    if len(parts) == 2:
        section[parts[1]] = value
    else:
        section[parts[1]] = {**section[parts[1]], parts[2]: value}


def design_points(study: Study) -> list[dict[str, float]]:
    """Factor values of every cell, in design order."""
    names = [f.name for f in study.factors]
    if study.design == "grid":
        return [dict(zip(names, combo)) for combo in itertools.product(*(f.levels for f in study.factors))]
    if study.design == "levels":
        return [dict(zip(names, combo)) for combo in zip(*(f.levels for f in study.factors))]
    rng = np.random.default_rng(np.random.SeedSequence(study.seed, spawn_key=(7,)))
    n = study.samples
    columns = [f.low + (rng.permutation(n) + rng.uniform(size=n)) / n * (f.high - f.low) for f in study.factors]
    columns = [np.rint(col) if f.integer else col for f, col in zip(study.factors, columns)]
    return [{name: float(col[i]) for name, col in zip(names, columns)} for i in range(n)]


def cell_key(campaign: Campaign, mission: str, estimator: str | None, control_delay: float) -> str:
    """Digest of what a cell flies."""
    data = campaign_data(campaign)
    data.pop("description")
    text = json.dumps([data, mission, estimator, control_delay], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def plan_cells(study: Study) -> list[Cell]:
    """The study's cells, each with its campaign checked.

    Raises
    ------
    ConfigError
        A cell's campaign does not validate (e.g. a distribution's low above its high), naming
        the study file and the factors.
    """
    cells = []
    for index, values in enumerate(design_points(study)):
        data = campaign_data(study.campaign)
        delay = 0.0
        for factor in study.factors:
            if factor.quantity == CONTROL_DELAY:
                delay = values[factor.name]
            else:
                _set(data, factor.quantity, values[factor.name])
        try:
            campaign = parse_campaign(data, study.campaign.source)
        except ConfigError as exc:
            where = ", ".join(f"factors.{f.name}" for f in study.factors)
            label = ", ".join(f"{k}={v:g}" for k, v in values.items())
            raise ConfigError(study.source, f"{where}: the cell {label} makes an invalid campaign "
                                            f"({exc.problem})") from None
        cells.append(Cell(index, values, campaign, delay, cell_key(campaign, study.mission, study.estimator, delay)))
    return cells
