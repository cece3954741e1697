"""A px4 gain set from a ULog's own parameters (``simulate -c px4 --gains LOG.ulg``)."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from flightlab.control.gains import GainSet, load_gains
from flightlab.control.px4.params import Px4Parameters
from flightlab.io.ulog.topics import read_topics
from flightlab.registry import PX4_GAINS

LOG_SUFFIXES = (".ulg", ".ulg.gz")
"""Suffixes of a ``--gains`` value read as a log's parameters."""


def is_log(name: str | None) -> bool:
    """Whether a ``--gains`` value names a ULog file rather than a preset or TOML file."""
    return name is not None and str(name).lower().endswith(LOG_SUFFIXES)


def gains_from_log(path: str | Path) -> GainSet:
    """The px4 gain set of a log: each :data:`~flightlab.registry.PX4_GAINS` parameter at the start
    of the log, px4-default's value where the log lacks it (the firmware's default then).

    Raises
    ------
    LogFormatError
        Not a readable ULog file.
    """
    raw = read_topics(path, ())
    params = Px4Parameters(raw.parameters, raw.changed_parameters)
    default = load_gains("px4-default")
    values = {name: params.get(name) if params.has(name) else getattr(default.px4, name) for name in PX4_GAINS}
    found = sum(params.has(name) for name in PX4_GAINS)
    stem = Path(path).name.split(".")[0]
    return replace(default, name=stem, source=str(path), px4=replace(default.px4, **values),
                   description=f"PX4 parameters of {Path(path).name} ({found} of {len(PX4_GAINS)} in the log, "
                               "the rest px4-default's)")
