"""``--fail-if`` thresholds: ``METRIC OP VALUE`` checked against every group of Table 2.

Rules are parsed (and their metrics checked) with :func:`parse_rule` before any log is read, so a
typo fails at once rather than after the analysis.
"""
from __future__ import annotations

import math
import operator
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

from flightlab.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd

_OPS = {">": operator.gt, ">=": operator.ge, "<": operator.lt, "<=": operator.le}
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_PATTERN = re.compile(rf"^\s*([a-z0-9_]+)\s*(>=|<=|>|<)\s*({_NUMBER})\s*$")


@dataclass(frozen=True)
class Threshold:
    """One failure condition: ``metric op value`` (e.g. ``iae_x > 1500``)."""

    metric: str
    op: str
    value: float

    def broken_by(self, table2: pd.DataFrame) -> list[str]:
        """The groups of Table 2 that meet the condition (or where the metric is undefined), as lines."""
        broken = []
        for group, actual in table2[self.metric].items():
            if not math.isfinite(actual):
                broken.append(f"{group}: {self.metric} is undefined (too few runs), cannot check {self}")
            elif _OPS[self.op](actual, self.value):
                broken.append(f"{group}: {self.metric} = {actual:.4g} {self.op} {self.value:g}")
        return broken

    def __str__(self) -> str:
        return f"{self.metric} {self.op} {self.value:g}"


def parse_rule(rule: str) -> Threshold:
    """A ``--fail-if`` rule; ConfigError if it is malformed, its number is not finite or its metric unknown."""
    match = _PATTERN.match(rule)
    if not match:
        raise ConfigError(None, f"rule {rule!r}: use METRIC OP NUMBER, e.g. 'iae_x > 1500'")
    metric, op, text = match.groups()
    value = float(text)
    if not math.isfinite(value):
        raise ConfigError(None, f"rule {rule!r}: {text} is not a finite number")
    from flightlab.analysis.analyse import TABLE2_METRICS

    if metric not in TABLE2_METRICS:
        raise ConfigError(None, f"rule {rule!r}: unknown metric (one of {', '.join(TABLE2_METRICS)})")
    return Threshold(metric, op, value)


def check_thresholds(table2: pd.DataFrame, rules: list[str | Threshold]) -> list[str]:
    """The rules that some group breaks, as readable lines (empty if all hold).

    Parameters
    ----------
    table2 : DataFrame
        Table 2 (index: group; columns :data:`~flightlab.analysis.analyse.TABLE2_METRICS`).
    rules : list of str or Threshold
        Conditions that mean failure, e.g. ``"iae_x > 1500"``.
    """
    parsed = [rule if isinstance(rule, Threshold) else parse_rule(rule) for rule in rules]
    if table2.empty:
        return []
    return [line for rule in parsed for line in rule.broken_by(table2)]
