"""The flight path without map tiles: local x-y in metres, and the GPS track in metres from its first fix."""
from __future__ import annotations

import numpy as np

from flightlab.io.ulog.topics import RawTopics
from flightlab.report.charts import REFERENCE_STYLE, Book, Chart, Line, Panel, group_style

EARTH_RADIUS_M = 6_371_000.0
PATH_POINTS = 4000
"""Points of a drawn path at most (every k-th sample beyond)."""


def _path(book: Book, name: str, east: np.ndarray, north: np.ndarray) -> str:
    """Store a path as columns ``t`` (East [m], the x axis) and ``n`` (North [m])."""
    step = max(1, int(np.ceil(len(east) / PATH_POINTS)))
    return book.add(name, {"t": np.asarray(east, np.float64)[::step], "n": np.asarray(north, np.float64)[::step]})


def gps_track_m(table: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """(north, east) [m] of the fixes from the first one (equirectangular; exact to < 0.1 % over a few km),
    or None where the table has no position; samples without a fix (lat = lon = 0) are dropped."""
    if "latitude_deg" in table:
        lat, lon = np.asarray(table["latitude_deg"], np.float64), np.asarray(table["longitude_deg"], np.float64)
    elif "lat" in table:
        lat, lon = np.asarray(table["lat"], np.float64) * 1e-7, np.asarray(table["lon"], np.float64) * 1e-7
    else:
        return None
    fixed = (lat != 0) | (lon != 0)
    if not fixed.any():
        return None
    lat, lon = lat[fixed], lon[fixed]
    north = np.radians(lat - lat[0]) * EARTH_RADIUS_M
    east = np.radians(lon - lon[0]) * EARTH_RADIUS_M * np.cos(np.radians(lat[0]))
    return north, east


def map_section(s, raw: RawTopics) -> None:
    """The local path (East right, North up) with its setpoints, and the GPS track."""
    s.heading("Map", "map")
    local = raw.table("vehicle_local_position")
    if local is not None and len(local["timestamp"]) and {"x", "y"} <= set(local):
        lines = [Line(_path(s.book, "map/local", local["y"], local["x"]), "t", "n",
                      "estimated", group_style(0)[0])]
        setpoint = raw.table("vehicle_local_position_setpoint")
        if setpoint is not None and {"x", "y"} <= set(setpoint):
            lines.append(Line(_path(s.book, "map/setpoint", setpoint["y"], setpoint["x"]),
                              "t", "n", "setpoint", *REFERENCE_STYLE))
        s.chart(Chart("map", [Panel("North [m]", lines)], xlabel="East [m]", equal_aspect=True, panel_height=420),
                "Local position", "The estimated path and its setpoints in the local frame (vehicle_local_position, "
                "vehicle_local_position_setpoint), drawn without map tiles.")
    else:
        s.missing("No local position in this log (vehicle_local_position).")
    gps = raw.table("vehicle_gps_position")
    track = gps_track_m(gps) if gps is not None else None
    if track is None:
        s.missing("No GPS fix in this log (vehicle_gps_position): no GPS track.")
        return
    north, east = track
    s.chart(Chart("gps-track", [Panel("North [m]", [Line(_path(s.book, "map/gps", east, north), "t", "n",
                                                         "GPS", group_style(1)[0])])],
                  xlabel="East [m]", equal_aspect=True, panel_height=420),
            "GPS track", "The receiver's fixes in metres North and East of the first fix (vehicle_gps_position).")
