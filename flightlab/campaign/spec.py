"""Campaign files: the schema, distributions, and loading with one-line errors.

A campaign file is TOML. Every condition is a number (a constant) or a distribution table::

    mean_speed = { dist = "uniform", low = 0.5, high = 3.3 }
    drift = { dist = "normal", mean = 0.0, sigma = 0.002 }
    count = { dist = "poisson", mean = 1.0 }
    resistance = { dist = "lognormal", median = 0.01, sigma = 0.3 }

A distribution may say ``scope = "campaign"``: it is drawn once for the whole campaign (from
the campaign's ``seed``), so every run shares it, as every flight of one airframe shares its
motors; ``scope = "airframe"``: it is drawn once per airframe of a campaign that flies
``airframes = K`` of them (run seed ``s`` flies airframe ``s mod K``). Otherwise it is drawn per run.

``base = "NAME"`` starts from another campaign (a shipped name or a TOML file): its keys and
sections, with this file's keys replacing theirs one by one and its ``[[events]]`` added to
theirs. ``scenario = "NAME"`` labels the runs (logged, and the unit ``analyse`` compares
controllers within). The schema below lists every section and key with its
shape (1, 3 axes or 4 motors) and unit; docs/simulator.md gives the sources of the presets.
"""
from __future__ import annotations

import copy
import difflib
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from flightlab.errors import ConfigError

DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "sigma"), "lognormal": ("median", "sigma"),
                 "poisson": ("mean",)}
"""Known distributions and their parameters."""

SCOPES = ("run", "campaign", "airframe")


@dataclass(frozen=True)
class Key:
    """One condition: its size and unit."""

    size: int
    unit: str


SCHEMA: dict[str, dict[str, Key]] = {
    "wind": {"mean_speed": Key(1, "m/s"), "direction": Key(1, "deg, blowing from")},
    "gusts": {"count": Key(1, "per flight"), "amplitude": Key(1, "m/s"), "length": Key(1, "m"),
              "direction_offset": Key(1, "deg from the mean wind")},
    "battery": {"cells": Key(1, "cells in series"), "capacity": Key(1, "A h"),
                "resting_voltage": Key(1, "V per cell at take-off"), "resistance": Key(1, "ohm per cell"),
                "rotor_radius": Key(1, "m"), "figure_of_merit": Key(1, "-"), "efficiency": Key(1, "-"),
                "compensation": Key(1, "0 or 1: PX4 MC_BAT_SCALE_EN")},
    "vehicle": {"mass_ratio": Key(1, "-"), "inertia_ratio": Key(3, "-"), "motor_spread": Key(4, "relative"),
                "cg_offset": Key(2, "m, forward and right of the rotors' centre"),
                "motor_tau": Key(1, "s, first-order rotor lag")},
    "gps": {"rate": Key(1, "Hz"), "delay": Key(1, "s"), "jitter": Key(1, "m"), "bias": Key(1, "m"),
            "bias_tau": Key(1, "s"), "velocity_noise": Key(1, "m/s"), "velocity_noise_down": Key(1, "m/s"),
            "jitter_down": Key(1, "m, white vertical position error")},
    "baro": {"noise": Key(1, "m"), "drift": Key(1, "m/s")},
    "imu": {"gyro_density": Key(1, "rad/s/sqrt(Hz)"), "accel_density": Key(1, "m/s^2/sqrt(Hz)"),
            "gyro_bias": Key(3, "rad/s"), "accel_bias": Key(3, "m/s^2"),
            "gyro_bias_walk": Key(1, "rad/s^2/sqrt(Hz)"), "accel_bias_walk": Key(1, "m/s^3/sqrt(Hz)")},
    "mag": {"heading_noise": Key(1, "rad")},
    "takeoff": {"offset": Key(2, "m, North and East")},
}
"""Every section and key of a campaign file."""

TOP_LEVEL = {"name": str, "description": str, "seed": int, "preflight": (int, float), "scenario": str,
             "airframes": int, "base": str}
"""Top-level keys: ``preflight`` is the time on the ground before take-off [s], ``airframes``
the number of airframes the runs are spread over, ``base`` the campaign this one extends."""

EVENTS: dict[str, dict[str, type | tuple]] = {
    "gust": {"time": (int, float), "duration": (int, float), "amplitude": (int, float),
             "direction": (int, float)},
    "mass_step": {"time": (int, float), "ratio": (int, float)},
    "motor_loss": {"time": (int, float), "motor": int, "share": (int, float)},
    "delay": {"time": (int, float), "delay": (int, float)},
}
"""Scheduled events: a 1-cosine gust [s, s, m/s, deg blowing from], a mass step (new mass
over old), one motor (1-4, PX4 order) losing a share of its thrust, an added loop delay from
``time`` on [s, s] (whole control periods: rounded to 10 ms)."""


MAX_EVENT_DELAY = 1.0
"""Largest added loop delay an event may ask for [s]."""

MAX_BASE_DEPTH = 8
"""Longest chain of ``base`` campaigns."""


@dataclass(frozen=True)
class Campaign:
    """A loaded, validated campaign."""

    name: str
    description: str
    seed: int
    preflight: float
    sections: dict[str, dict[str, Any]]
    events: tuple[dict[str, Any], ...]
    source: str
    scenario: str | None = None
    airframes: int = 1


def _closest(word: str, options) -> str:
    match = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean {match[0]!r}?)" if match else f" (expected one of: {', '.join(options)})"


def _check_distribution(source: str, where: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, dict)):
        raise ConfigError(source, f"{where}: expected a number or a distribution table, got {value!r}")
    if not isinstance(value, dict):
        if not math.isfinite(value):
            raise ConfigError(source, f"{where}: expected a finite number, got {value!r}")
        return
    dist = value.get("dist")
    if dist not in DISTRIBUTIONS:
        raise ConfigError(source, f"{where}.dist: unknown distribution {dist!r}{_closest(str(dist), DISTRIBUTIONS)}")
    allowed = set(DISTRIBUTIONS[dist]) | {"dist", "scope"}
    for key, v in value.items():
        if key not in allowed:
            raise ConfigError(source, f"{where}.{key}: unknown key for {dist}{_closest(key, sorted(allowed))}")
        if key in ("dist", "scope"):
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(source, f"{where}.{key}: expected a finite number, got {v!r}")
    for key in DISTRIBUTIONS[dist]:
        if key not in value:
            raise ConfigError(source, f"{where}: {dist} needs {key!r}")
    if value.get("scope", "run") not in SCOPES:
        raise ConfigError(source, f"{where}.scope: expected one of {', '.join(SCOPES)}, got {value.get('scope')!r}")
    if "sigma" in value and value["sigma"] < 0:
        raise ConfigError(source, f"{where}.sigma: must not be negative, got {value['sigma']}")
    if dist == "uniform" and value["low"] > value["high"]:
        raise ConfigError(source, f"{where}: low {value['low']} is above high {value['high']}")
    if dist == "poisson" and value["mean"] < 0:
        raise ConfigError(source, f"{where}.mean: a Poisson mean must not be negative")
    if dist == "lognormal" and value["median"] <= 0:
        raise ConfigError(source, f"{where}.median: must be positive")


def _check_events(source: str, events: Any) -> tuple[dict[str, Any], ...]:
    if not isinstance(events, list):
        raise ConfigError(source, "events: expected a list of [[events]] tables")
    out = []
    for i, event in enumerate(events):
        where = f"events[{i}]"
        if not isinstance(event, dict) or event.get("type") not in EVENTS:
            kind = event.get("type") if isinstance(event, dict) else event
            raise ConfigError(source, f"{where}.type: unknown event {kind!r}{_closest(str(kind), EVENTS)}")
        fields = EVENTS[event["type"]]
        for key, v in event.items():
            if key == "type":
                continue
            if key not in fields:
                raise ConfigError(source, f"{where}.{key}: unknown key{_closest(key, fields)}")
            if isinstance(v, bool) or not isinstance(v, fields[key]) or not math.isfinite(v):
                raise ConfigError(source, f"{where}.{key}: expected a number, got {v!r}")
        missing = [k for k in fields if k not in event and k != "direction"]
        if missing:
            raise ConfigError(source, f"{where}: {event['type']} needs {', '.join(missing)}")
        if event["type"] == "motor_loss" and not (1 <= event["motor"] <= 4 and 0 <= event["share"] <= 1):
            raise ConfigError(source, f"{where}: motor must be 1-4 and share within 0-1")
        if event["type"] == "mass_step" and event["ratio"] <= 0:
            raise ConfigError(source, f"{where}.ratio: must be positive")
        if event["type"] == "delay" and not (0 <= event["delay"] <= MAX_EVENT_DELAY):
            raise ConfigError(source, f"{where}.delay: must be within 0-{MAX_EVENT_DELAY} s")
        if event["time"] < 0 or event.get("duration", 1.0) <= 0:
            raise ConfigError(source, f"{where}: time must not be negative and duration must be positive")
        out.append(dict(event))
    return tuple(out)


def parse_campaign(data: dict[str, Any], source: str) -> Campaign:
    """Validate a campaign's TOML content; raises ConfigError naming ``source`` and the key."""
    sections: dict[str, dict[str, Any]] = {}
    for key, value in data.items():
        if key == "events":
            continue
        if key in TOP_LEVEL:
            if isinstance(value, bool) or not isinstance(value, TOP_LEVEL[key]):
                raise ConfigError(source, f"{key}: expected {TOP_LEVEL[key]!r}, got {value!r}")
            continue
        if key not in SCHEMA:
            raise ConfigError(source, f"{key}: unknown section{_closest(key, list(SCHEMA) + list(TOP_LEVEL))}")
        if not isinstance(value, dict):
            raise ConfigError(source, f"{key}: expected a table")
        for name, spec in value.items():
            if name not in SCHEMA[key]:
                raise ConfigError(source, f"{key}.{name}: unknown key{_closest(name, SCHEMA[key])}")
            _check_distribution(source, f"{key}.{name}", spec)
        sections[key] = dict(value)
    preflight = float(data.get("preflight", 10.0))
    if preflight < 0:
        raise ConfigError(source, "preflight: must not be negative")
    airframes = int(data.get("airframes", 1))
    if airframes < 1:
        raise ConfigError(source, "airframes: must be at least 1")
    return Campaign(name=str(data.get("name", Path(source).stem)), description=str(data.get("description", "")),
                    seed=int(data.get("seed", 0)), preflight=preflight, sections=sections,
                    events=_check_events(source, data.get("events", [])), source=source,
                    scenario=data.get("scenario"), airframes=airframes)


def campaign_data(campaign: Campaign) -> dict[str, Any]:
    """A campaign as the TOML data :func:`parse_campaign` takes (every key it reads, so that
    ``parse_campaign(campaign_data(c), c.source) == c``)."""
    data = {"name": campaign.name, "description": campaign.description, "seed": campaign.seed,
            "preflight": campaign.preflight, "airframes": campaign.airframes, **copy.deepcopy(campaign.sections),
            "events": [dict(e) for e in campaign.events]}
    return data if campaign.scenario is None else {**data, "scenario": campaign.scenario}


def preset_names() -> list[str]:
    """The campaigns shipped with flightlab."""
    folder = resources.files("flightlab.campaign").joinpath("presets")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_campaign(name_or_path: str | Path) -> Campaign:
    """A shipped campaign by name (``paper-outdoor``) or a campaign TOML file."""
    source, data = _read_with_base(str(name_or_path), ())
    return parse_campaign(data, source)


def _read_with_base(text: str, chain: tuple[str, ...]) -> tuple[str, dict[str, Any]]:
    """A campaign's source and TOML content, merged over the campaign its ``base`` names."""
    source, data = _read(text)
    base = data.get("base")
    if base is None:
        return source, data
    if not isinstance(base, str):
        raise ConfigError(source, f"base: expected a campaign name or file, got {base!r}")
    if base in chain + (text,) or len(chain) >= MAX_BASE_DEPTH:
        raise ConfigError(source, f"base: {base!r} leads back to itself or past {MAX_BASE_DEPTH} campaigns")
    if base not in preset_names() and not Path(base).is_absolute() and source == text:
        base = str(Path(text).parent / base)   # a file's base: relative to that file
    if base not in preset_names() and not Path(base).is_file():
        raise ConfigError(source, f"base: no such campaign {base!r} (shipped: {', '.join(preset_names())}; "
                                  "or a TOML file)")
    merged = dict(_read_with_base(base, chain + (text,))[1])
    merged.pop("name", None)
    merged.pop("description", None)
    for key, value in data.items():
        if key == "events":
            merged["events"] = list(merged.get("events", [])) + list(value) if isinstance(value, list) else value
        elif isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    merged.pop("base")
    return source, merged


def _read(text: str) -> tuple[str, dict[str, Any]]:
    """A campaign's source name and raw TOML content (no ``base`` applied)."""
    if text in preset_names():
        source = f"campaign {text}"
        raw = resources.files("flightlab.campaign").joinpath(f"presets/{text}.toml").read_bytes()
    else:
        path = Path(text)
        if not path.is_file():
            raise ConfigError(text, f"no such campaign (shipped: {', '.join(preset_names())}; or a TOML file)")
        source, raw = str(path), path.read_bytes()
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(source, "not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, f"not valid TOML: {exc}") from None
    return source, data
