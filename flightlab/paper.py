"""The paper's published numbers and conventions: Table 2, its states and axes, its claim.

"Backstepping and Robust Control for a Quadrotor in Outdoors Environments" compares two
controllers; its Table 2 gives each one's IAE and sigma per axis. This module holds those
constants and imports nothing else from flightlab, so any layer may read them.
"""
from __future__ import annotations

PUBLISHED = {
    "bs-smc": {"iae_x": 1351.63, "iae_y": 1128.32, "iae_z": 493.70, "sigma_x": 0.077, "sigma_y": 0.07, "sigma_z": 0.06},
    "pd": {"iae_x": 1471.82, "iae_y": 1289.06, "iae_z": 662.48, "sigma_x": 0.12, "sigma_y": 0.12, "sigma_z": 0.21},
}
"""The paper's Table 2 per group label (IAE in its convention: sum of abs(e_k) at 100 Hz; sigma in m)."""

PAPER_CLAIM = tuple(PUBLISHED)
"""The paper's claim (Table 2): the first controller has the lower IAE and the lower sigma on every axis."""

STATES = {"estimated": "", "true": "true_"}
"""State -> metric-column prefix: the estimate the controller saw (all logs), the true state
(simulated logs only)."""

TABLE_AXES = ("x", "y", "z")
"""The axes of Table 2."""
