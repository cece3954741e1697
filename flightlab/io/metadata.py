"""Keep only metadata of the types flightlab can use; say what was ignored.

Parameters are numbers (PX4 has int32 and float parameters); info fields are strings,
numbers or lists of strings. A damaged or unusual log can carry anything else: bytes
from an unknown parameter type, NaN or infinity where an integer is expected, an
integer where a label is expected. Such values are left out with a warning instead of
crashing the code that reads them.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

LABEL_FIELDS = ("flightlab_controller", "ver_hw", "ver_sw", "firmware")
"""Info fields read as text labels: integers are turned into text, other types ignored."""


def _number(value: Any) -> int | float | None:
    kind = type(value)
    if kind is int or (kind is float and math.isfinite(value)):  # nearly every parameter
        return value
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _info_value(key: str, value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if key in LABEL_FIELDS:
        if isinstance(value, str):
            return value
        if isinstance(value, int) and not isinstance(value, bool):
            return str(value)
        return None
    if isinstance(value, str) or _number(value) is not None:
        return value
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return list(value)
    return None


def _summary(kind: str, names: list[str]) -> str:
    shown = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
    return f"{len(names)} {kind} of unexpected type or non-finite value ignored: {shown}"


def clean_metadata(info: Mapping[str, Any], parameters: Mapping[str, Any]
                   ) -> tuple[dict[str, Any], dict[str, int | float], list[str]]:
    """Usable info fields and parameters, and a warning per kind that lost entries.

    Parameters
    ----------
    info : mapping
        Info fields as the reader found them.
    parameters : mapping
        Initial parameter values as the reader found them.

    Returns
    -------
    info, parameters : dict
        Entries of usable type (labels as text, parameters finite numbers).
    warnings : list of str
    """
    good_info, bad_info = {}, []
    for key, value in info.items():
        usable = _info_value(str(key), value)
        if usable is None:
            bad_info.append(str(key))
        else:
            good_info[str(key)] = usable
    good_params, bad_params = {}, []
    for key, value in parameters.items():
        number = _number(value)
        if number is None:
            bad_params.append(str(key))
        else:
            good_params[str(key)] = number
    warnings = []
    if bad_params:
        warnings.append(_summary("parameters", sorted(bad_params)))
    if bad_info:
        warnings.append(_summary("info fields", sorted(bad_info)))
    return good_info, good_params, warnings
