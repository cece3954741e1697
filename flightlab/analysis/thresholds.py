"""``--fail-if`` thresholds: ``METRIC OP VALUE`` checked against every group of Table 2."""
from __future__ import annotations

import operator
import re

import pandas as pd

from flightlab.errors import ConfigError

_OPS = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}
_PATTERN = re.compile(r"^\s*([a-z0-9_]+)\s*(>=|<=|>|<)\s*([-+0-9.eE]+)\s*$")


def check_thresholds(table2: pd.DataFrame, rules: list[str]) -> list[str]:
    """The rules that some group breaks, as readable lines (empty if all hold).

    Parameters
    ----------
    table2 : DataFrame
        Table 2 (index: group; columns such as ``iae_x``, ``sigma_z``).
    rules : list of str
        Conditions that mean failure, e.g. ``"iae_x > 1500"``.
    """
    broken = []
    for rule in rules:
        match = _PATTERN.match(rule)
        if not match:
            raise ConfigError(None, f"--fail-if {rule!r}: use METRIC OP VALUE, e.g. 'iae_x > 1500'")
        metric, op, value = match.group(1), match.group(2), float(match.group(3))
        if table2.empty:
            continue
        if metric not in table2.columns:
            raise ConfigError(None, f"--fail-if {rule!r}: unknown metric (one of {', '.join(table2.columns)})")
        for group, actual in table2[metric].items():
            if _OPS[op](actual, value):
                broken.append(f"{group}: {metric} = {actual:.4g} {op} {value:g}")
    return broken
