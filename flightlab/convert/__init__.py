"""Convert logs between PX4 ULog and ROS 2 MCAP, keeping every topic and field.

``convert("flight.ulg", "flight.mcap")`` writes each ULog topic as a CDR channel whose schema is
generated from the ULog's own format definitions; ``convert("bag.mcap", "flight.ulg")`` writes every
fixed-size ROS 2 channel (px4_msgs) back as a ULog topic. The direction follows the file endings.
"""
from __future__ import annotations

from pathlib import Path

from flightlab.convert.result import Conversion
from flightlab.errors import ConfigError

PROFILES = ("foxglove",)
"""Optional additions to a ULog -> MCAP conversion."""


def convert(source: str | Path, target: str | Path, profile: str | None = None) -> Conversion:
    """Convert ``source`` (``.ulg``, ``.ulg.gz`` or ``.mcap``) to ``target`` (``.mcap`` or ``.ulg``).

    Parameters
    ----------
    source, target : str or Path
    profile : str, optional
        ``foxglove``: also write the vehicle pose and path in ENU/FLU and the ``map`` ->
        ``base_link`` transforms (ULog -> MCAP only).

    Raises
    ------
    FlightlabError
        The input cannot be read, or the pair of endings is not a conversion flightlab makes.
    """
    source, target = Path(source), Path(target)
    if profile is not None and profile not in PROFILES:
        raise ConfigError(None, f"unknown profile {profile!r} (choose from {', '.join(PROFILES)})")
    if source.name.endswith((".ulg", ".ulg.gz")) and target.suffix == ".mcap":
        from flightlab.convert.to_mcap import ulog_to_mcap

        return ulog_to_mcap(source, target, profile)
    if source.suffix == ".mcap" and target.suffix == ".ulg":
        if profile is not None:
            raise ConfigError(None, f"--profile {profile} applies to ULog -> MCAP only")
        from flightlab.convert.to_ulog import mcap_to_ulog

        return mcap_to_ulog(source, target)
    raise ConfigError(None, f"cannot convert {source.name} to {target.name}: "
                            "convert .ulg/.ulg.gz to .mcap, or .mcap to .ulg")


__all__ = ["Conversion", "PROFILES", "convert"]
