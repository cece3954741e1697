"""Study files: which controllers, which base campaign, which factors swept over which levels.

A study file is TOML, checked by :func:`flightlab.config.check` (an unknown key names the
closest valid one)::

    name = "wind"
    campaign = "paper-outdoor"     # the base campaign: every condition a factor does not set
    runs = 20                      # pairs per cell: run i of every controller shares seed + i
    seed = 0
    design = "grid"                # grid (every combination), levels (level i of every factor), lhs
    metrics = ["iae", "crash"]

    [controllers]                  # controller = gain set ("default": the registry's default set)
    bs-smc = "default"
    pd = "default"

    [factors.wind]
    quantity = "wind.mean_speed"   # a campaign quantity (section.key), a distribution's parameter
    levels = [0, 1, 2, 3, 4, 5, 6, 7, 8]   # (section.key.sigma), an event's (events.mass_step.ratio),
                                           # control_delay [s] or airframes (how many the runs are
                                           # spread over); lhs: low and high instead of levels

Every level is checked against its quantity's domain (:data:`DOMAINS`) here, and every cell's
campaign against the campaign schema when the cells are planned
(:func:`flightlab.study.plan.plan_cells`), so a bad study fails before any flight, with one line
naming the file and the key.
"""
from __future__ import annotations

import difflib
import hashlib
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from flightlab.campaign.spec import DISTRIBUTIONS, EVENTS, SCHEMA, Campaign, load_campaign
from flightlab.config import Field, TableOf, check, parse_toml, read_text
from flightlab.estimator import ONBOARD_NAMES
from flightlab.errors import ConfigError
from flightlab.registry import SIMULATED

DESIGNS = ("grid", "levels", "lhs")
"""``grid``: every combination of the factors' levels; ``levels``: cell i takes level i of every
factor; ``lhs``: a Latin hypercube of ``samples`` cells over each factor's [low, high]."""

METRICS = ("iae", "chattering", "delay_margin", "crash")
"""``iae``: IAE per axis (x, y, z), of the true and of the estimated state; ``chattering``: the
summed chattering index of the four Fig. 7 channels [%/s]; ``delay_margin``: the largest extra
loop delay a flight tolerates [s] (:func:`flightlab.study.run.delay_margin`); ``crash``: the
crash share (always kept)."""

CONTROL_DELAY = "control_delay"
"""The factor quantity of an added loop delay between the controller and the motors [s]."""

AIRFRAMES = "airframes"
"""The factor quantity of the number of airframes a cell's runs are spread over (the campaign's
top-level ``airframes``: run seed s flies airframe s mod K; a whole number, rounded in a Latin
hypercube)."""

UNITS = {CONTROL_DELAY: "s", AIRFRAMES: ""}


@dataclass(frozen=True)
class Domain:
    """Allowed values of a quantity: ``low <= v <= high`` (``low < v`` when ``open_low``), whole
    numbers only when ``integer``."""

    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False
    integer: bool = False

    def holds(self, value: float) -> bool:
        """Whether ``value`` lies in the domain."""
        above = value > self.low if self.open_low else value >= self.low
        whole = not self.integer or float(value).is_integer()
        return math.isfinite(value) and above and value <= self.high and whole

    def text(self) -> str:
        """The domain in words, e.g. ``>= 0``, ``within 0 to 1`` or ``a whole number >= 1``."""
        whole = "a whole number " if self.integer else ""
        if math.isinf(self.high):
            return f"{whole}{'>' if self.open_low else '>='} {self.low:g}"
        return f"{whole}within {self.low:g} to {self.high:g}"


_NONNEG, _POSITIVE = Domain(0.0), Domain(0.0, open_low=True)
DOMAINS: dict[str, Domain] = {
    "wind.mean_speed": Domain(0.0, 30.0), "gusts.count": _NONNEG, "gusts.amplitude": _NONNEG,
    "gusts.length": _POSITIVE, "battery.cells": Domain(1.0, 12.0), "battery.capacity": _POSITIVE,
    "battery.resting_voltage": Domain(3.0, 4.35), "battery.resistance": _NONNEG, "battery.rotor_radius": _POSITIVE,
    "battery.figure_of_merit": Domain(0.0, 1.0, True), "battery.efficiency": Domain(0.0, 1.0, True),
    "battery.compensation": Domain(0.0, 1.0), "vehicle.mass_ratio": _POSITIVE, "vehicle.inertia_ratio": _POSITIVE,
    "vehicle.motor_spread": Domain(-0.5, 0.5), "gps.rate": Domain(0.0, 100.0, True), "gps.delay": Domain(0.0, 1.0),
    "gps.jitter": _NONNEG, "gps.bias": _NONNEG, "gps.bias_tau": _POSITIVE, "gps.velocity_noise": _NONNEG,
    "gps.velocity_noise_down": _NONNEG, "gps.jitter_down": _NONNEG, "baro.noise": _NONNEG, "imu.gyro_density": _NONNEG,
    "imu.accel_density": _NONNEG, "imu.gyro_bias_walk": _NONNEG, "imu.accel_bias_walk": _NONNEG,
    "mag.heading_noise": _NONNEG, CONTROL_DELAY: Domain(0.0, 0.5), AIRFRAMES: Domain(1.0, integer=True),
    "events.mass_step.ratio": _POSITIVE, "events.mass_step.time": _NONNEG, "events.motor_loss.share": Domain(0.0, 1.0),
    "events.motor_loss.time": _NONNEG, "events.gust.amplitude": _NONNEG, "events.gust.time": _NONNEG,
    "events.gust.duration": _POSITIVE,
}
"""Allowed values per quantity (others: any finite number). A distribution's parameter takes
its quantity's domain (``low``, ``high``, ``mean``, ``median``), or >= 0 (``sigma``)."""

FACTOR_SCHEMA = {"quantity": Field(str), "levels": Field(list, required=False), "low": Field(float, required=False),
                 "high": Field(float, required=False), "label": Field(str, required=False)}

SCHEMA_STUDY = {
    "name": Field(str, required=False), "description": Field(str, required=False),
    "campaign": Field(str, required=False), "mission": Field(str, required=False),
    "estimator": Field(str, required=False, choices=(*ONBOARD_NAMES, "ideal")),
    "design": Field(str, required=False, choices=DESIGNS), "samples": Field(int, required=False),
    "runs": Field(int), "seed": Field(int, required=False), "metrics": Field(list, required=False),
    "controllers": TableOf(Field(str)), "factors": TableOf(Field(dict)),
}
"""The study file's keys (see the module docstring)."""


@dataclass(frozen=True)
class Factor:
    """One swept quantity.

    Attributes
    ----------
    name : str
        Its name in the study file (``[factors.NAME]``).
    quantity : str
        What it sets (see the module docstring).
    unit : str
    levels : tuple of float
        Its levels (grid and levels designs; empty for lhs).
    low, high : float
        Its range (lhs; the levels' range otherwise).
    label : str
        Axis label of the report.
    integer : bool
        The quantity takes whole numbers only (a Latin hypercube rounds its draws).
    """

    name: str
    quantity: str
    unit: str
    levels: tuple[float, ...]
    low: float
    high: float
    label: str
    integer: bool = False


@dataclass(frozen=True)
class Study:
    """A loaded, validated study."""

    name: str
    description: str
    source: str
    text: str
    campaign: Campaign
    mission: str
    estimator: str | None
    design: str
    samples: int
    runs: int
    seed: int
    metrics: tuple[str, ...]
    controllers: tuple[tuple[str, str | None], ...]
    factors: tuple[Factor, ...]

    @property
    def digest(self) -> str:
        """SHA-256 of the study file's text (provenance)."""
        return hashlib.sha256(self.text.encode()).hexdigest()

    @property
    def seeds(self) -> list[int]:
        """The seeds of pairs 0 .. runs-1 of every cell."""
        return [self.seed + i for i in range(self.runs)]


def _quantity(source: str, where: str, quantity: str, campaign: Campaign) -> tuple[str, Domain]:
    """The unit and domain of ``quantity``, which must exist in (or be applicable to) ``campaign``."""
    if quantity in (CONTROL_DELAY, AIRFRAMES):
        return UNITS[quantity], DOMAINS[quantity]
    parts = quantity.split(".")
    known = [CONTROL_DELAY, AIRFRAMES, *(f"{s}.{k}" for s, keys in SCHEMA.items() for k in keys),
             *(f"events.{e}.{f}" for e, fields in EVENTS.items() for f in fields)]
    if parts[0] == "events" and len(parts) == 3 and parts[1] in EVENTS and parts[2] in EVENTS[parts[1]]:
        if not any(e["type"] == parts[1] for e in campaign.events):
            raise ConfigError(source, f"{where}: the campaign {campaign.name!r} has no {parts[1]} event to vary")
        return "", DOMAINS.get(quantity, Domain())
    if len(parts) in (2, 3) and parts[0] in SCHEMA and parts[1] in SCHEMA[parts[0]]:
        base = f"{parts[0]}.{parts[1]}"
        unit, domain = SCHEMA[parts[0]][parts[1]].unit, DOMAINS.get(base, Domain())
        if len(parts) == 2:
            return unit, domain
        given = campaign.sections.get(parts[0], {}).get(parts[1])
        params = DISTRIBUTIONS[given["dist"]] if isinstance(given, dict) else ()
        if parts[2] not in params:
            what = f"a {given['dist']} distribution ({', '.join(params)})" if params else "a constant"
            raise ConfigError(source, f"{where}: {base} is {what} in the campaign {campaign.name!r}; "
                                      f"it has no parameter {parts[2]!r}")
        return unit, (_NONNEG if parts[2] == "sigma" else domain)
    close = difflib.get_close_matches(quantity, known, n=1)
    hint = (f" (did you mean {close[0]!r}?)" if close
            else " (a campaign section.key, events.TYPE.FIELD, control_delay or airframes)")
    raise ConfigError(source, f"{where}: unknown quantity {quantity!r}{hint}")


def _number(source: str, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(source, f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _factor(source: str, name: str, table: dict, campaign: Campaign, design: str) -> Factor:
    prefix = f"factors.{name}."
    check(table, FACTOR_SCHEMA, source, prefix)
    unit, domain = _quantity(source, prefix + "quantity", table["quantity"], campaign)
    if design == "lhs":
        for key in ("low", "high"):
            if key not in table:
                raise ConfigError(source, f"{prefix}{key}: missing (a Latin hypercube needs low and high)")
        if "levels" in table:
            raise ConfigError(source, f"{prefix}levels: a Latin hypercube takes low and high, not levels")
        low, high = float(table["low"]), float(table["high"])
        for key, value in (("low", low), ("high", high)):
            if not domain.holds(value):
                raise ConfigError(source, f"{prefix}{key}: {value:g} is outside the domain of {table['quantity']} "
                                          f"({domain.text()})")
        if not low < high:
            raise ConfigError(source, f"{prefix}: low {low:g} must be below high {high:g}")
        levels: tuple[float, ...] = ()
    else:
        for key in ("low", "high"):
            if key in table:
                raise ConfigError(source, f"{prefix}{key}: only a Latin hypercube (design = \"lhs\") "
                                          "takes low and high")
        if "levels" not in table:
            raise ConfigError(source, f"{prefix}levels: missing (expected a list of numbers)")
        if not table["levels"]:
            raise ConfigError(source, f"{prefix}levels: empty (expected at least one level)")
        levels = tuple(_number(source, f"{prefix}levels[{i}]", v) for i, v in enumerate(table["levels"]))
        for i, value in enumerate(levels):
            if not domain.holds(value):
                raise ConfigError(source, f"{prefix}levels[{i}]: {value:g} is outside the domain of "
                                          f"{table['quantity']} ({domain.text()})")
        if len(set(levels)) != len(levels):
            raise ConfigError(source, f"{prefix}levels: a level is repeated")
        low, high = min(levels), max(levels)
    label = table.get("label", f"{table['quantity']}" + (f" [{unit}]" if unit else ""))
    return Factor(name, table["quantity"], unit, levels, low, high, label, domain.integer)


def parse_study(text: str, source: str) -> Study:
    """Validate a study's TOML text; raises ConfigError naming ``source`` and the key."""
    doc = parse_toml(text, source, SCHEMA_STUDY)
    design = doc.get("design", "grid")
    if doc["runs"] < 2:
        raise ConfigError(source, f"runs: at least 2 pairs per cell are needed for a paired test, got {doc['runs']}")
    seed = doc.get("seed", 0)
    if seed < 0:
        raise ConfigError(source, f"seed: must not be negative, got {seed}")
    metrics = doc.get("metrics", ["iae", "crash"])
    for i, m in enumerate(metrics):
        if m not in METRICS:
            close = difflib.get_close_matches(str(m), METRICS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (expected one of: {', '.join(METRICS)})"
            raise ConfigError(source, f"metrics[{i}]: unknown metric {m!r}{hint}")
    if "crash" not in metrics:
        metrics = [*metrics, "crash"]
    if len(doc["controllers"]) != 2:
        raise ConfigError(source, "controllers: a study compares exactly two controllers, "
                                  f"got {len(doc['controllers'])}")
    controllers = []
    for name, gains in doc["controllers"].items():
        if name not in SIMULATED:
            close = difflib.get_close_matches(name, SIMULATED, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (simulated: {', '.join(SIMULATED)})"
            raise ConfigError(source, f"controllers.{name}: unknown controller{hint}")
        controllers.append((name, None if gains == "default" else gains))
    try:
        campaign = load_campaign(doc.get("campaign", "paper-outdoor"))
    except ConfigError as exc:
        raise ConfigError(source, f"campaign: {exc}") from None
    if not doc["factors"]:
        raise ConfigError(source, "factors: empty (expected at least one [factors.NAME] table)")
    factors = tuple(_factor(source, name, table, campaign, design) for name, table in doc["factors"].items())
    samples = doc.get("samples", 0)
    if design == "lhs" and samples < 2:
        raise ConfigError(source, f"samples: a Latin hypercube needs at least 2 samples, got {samples}")
    if design != "lhs" and "samples" in doc:
        raise ConfigError(source, "samples: only a Latin hypercube (design = \"lhs\") takes samples")
    if design == "levels" and len({len(f.levels) for f in factors}) > 1:
        raise ConfigError(source, "factors: design \"levels\" needs the same number of levels in every factor")
    study = Study(name=doc.get("name", Path(source).stem), description=doc.get("description", ""), source=source,
                  text=text, campaign=campaign, mission=doc.get("mission", "paper-smooth"),
                  estimator=doc.get("estimator"), design=design, samples=samples, runs=doc["runs"], seed=seed,
                  metrics=tuple(metrics), controllers=tuple(controllers), factors=factors)
    _check_flyable(study)
    return study


def _check_flyable(study: Study) -> None:
    """The mission and the gain sets load (every cell's campaign is checked by
    :func:`flightlab.study.plan.plan_cells`, before any flight)."""
    from flightlab.control.controllers import Controller
    from flightlab.mission import get_mission

    try:
        get_mission(study.mission)
    except ConfigError as exc:
        raise ConfigError(study.source, f"mission: {exc.problem}") from None
    for name, gains in study.controllers:
        try:
            Controller.for_name(name, gains)
        except ConfigError as exc:
            raise ConfigError(study.source, f"controllers.{name}: {exc}") from None


def example_names() -> list[str]:
    """The studies shipped with flightlab."""
    folder = resources.files("flightlab.study").joinpath("examples")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_study(name_or_path: str | Path) -> Study:
    """A shipped study by name (``wind``) or a study TOML file."""
    text = str(name_or_path)
    if text in example_names():
        return parse_study(resources.files("flightlab.study").joinpath(f"examples/{text}.toml").read_text(),
                           f"study {text}")
    return parse_study(read_text(name_or_path, "study file"), str(name_or_path))
