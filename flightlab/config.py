"""Configuration files (TOML) checked against a declared schema.

A schema is a dict from key to :class:`Field` (one value), to a nested schema (a sub-table with
fixed keys) or to :class:`TableOf` (a sub-table with free keys, e.g. file -> label). Every
problem raises :class:`~flightlab.errors.ConfigError` naming the file, the dotted key and what
was expected; an unknown key names the closest valid one::

    SCHEMA = {"name": Field(str, required=False), "rate_hz": Field(float),
              "axes": {"x": Field(float), "y": Field(float)},
              "labels": TableOf(Field(str))}
    doc = read_toml(path, SCHEMA)
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

from flightlab.errors import ConfigError

_KIND_NAMES = {str: "a string", int: "an integer", float: "a number", bool: "true or false",
               list: "an array", dict: "a table"}


@dataclass(frozen=True)
class Field:
    """One value of a config file.

    Parameters
    ----------
    kind : type
        ``str``, ``int``, ``float`` (an integer is accepted and kept), ``bool``, ``list`` or ``dict``.
    required : bool
        The key must be present.
    choices : tuple, optional
        The allowed values.
    finite : bool
        For numbers: NaN and infinity are rejected.
    """

    kind: type
    required: bool = True
    choices: tuple | None = None
    finite: bool = True

    def expected(self) -> str:
        """What the value should be, as words."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        return ("a finite number" if self.kind is float and self.finite else _KIND_NAMES[self.kind])

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` (as parsed from TOML) fits this field."""
        if self.kind is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            ok = ok and not (self.finite and not math.isfinite(value))
        elif self.kind is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        else:
            ok = isinstance(value, self.kind)
        return ok and (self.choices is None or value in self.choices)


@dataclass(frozen=True)
class TableOf:
    """A sub-table whose keys are free and whose values all fit ``value``."""

    value: Field
    required: bool = True


Schema = dict[str, Union[Field, TableOf, "Schema"]]


def schema_of(cls: type, **overrides: Field | TableOf | Schema | None) -> Schema:
    """The schema of a dataclass: one required :class:`Field` per field, typed by its annotation.

    Parameters
    ----------
    cls : dataclass type
        Its fields must be annotated ``str``, ``int``, ``float`` or ``bool`` unless overridden.
    **overrides
        A rule replacing a field's (e.g. a nested schema or a Field with choices); ``None`` drops
        the field from the file (it is filled in some other way).
    """
    hints = typing.get_type_hints(cls)
    schema: Schema = {}
    for f in dataclasses.fields(cls):
        if f.name in overrides:
            if overrides[f.name] is not None:
                schema[f.name] = overrides[f.name]
            continue
        schema[f.name] = Field(hints[f.name], required=f.default is dataclasses.MISSING
                               and f.default_factory is dataclasses.MISSING)
    schema.update({k: v for k, v in overrides.items() if k not in schema and v is not None})
    return schema


def build(cls: type, table: dict[str, Any], **extra: Any):
    """A dataclass from a checked table; integers given for ``float`` fields become floats."""
    hints = typing.get_type_hints(cls)
    values = {k: float(v) if hints.get(k) is float and isinstance(v, int) else v for k, v in table.items()}
    return cls(**{**values, **extra})


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def check(doc: dict[str, Any], schema: Schema, source: str | Path, prefix: str = "") -> dict[str, Any]:
    """Raise ConfigError at the first key of ``doc`` that does not fit ``schema``; return ``doc``.

    Parameters
    ----------
    doc : dict
        The parsed document (or sub-table).
    schema : dict
        See the module docstring.
    source : str or Path
        The file, named in errors.
    prefix : str
        Dotted path of ``doc`` inside the file (for nested tables).
    """
    for key in doc:
        if key not in schema:
            close = difflib.get_close_matches(str(key), list(schema), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (valid keys: {', '.join(schema)})"
            raise ConfigError(source, f"{prefix}{key}: unknown key{hint}")
    for key, rule in schema.items():
        where = f"{prefix}{key}"
        if key not in doc:
            if getattr(rule, "required", True):
                expected = rule.expected() if isinstance(rule, Field) else "a table"
                raise ConfigError(source, f"{where}: missing (expected {expected})")
            continue
        value = doc[key]
        if isinstance(rule, Field):
            if not rule.accepts(value):
                raise ConfigError(source, f"{where}: expected {rule.expected()}, got {_describe(value)}")
            continue
        if not isinstance(value, dict):
            raise ConfigError(source, f"{where}: expected a table, got {_describe(value)}")
        if isinstance(rule, TableOf):
            for name, item in value.items():
                if not rule.value.accepts(item):
                    raise ConfigError(source, f"{where}.{name}: expected {rule.value.expected()}, "
                                              f"got {_describe(item)}")
        else:
            check(value, rule, source, where + ".")
    return doc


def parse_toml(text: str, source: str | Path, schema: Schema | None = None) -> dict[str, Any]:
    """Parse TOML text and check it against ``schema`` (if given)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, f"not valid TOML ({exc})") from None
    return doc if schema is None else check(doc, schema, source)


def read_text(path: str | Path, what: str = "config file") -> str:
    """A config file's text, with one-line errors for a missing, unreadable or non-UTF-8 file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(path, f"no such {what}" if not path.exists() else f"{what} is not a regular file")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(path, f"{what} is not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(path, f"cannot read {what} ({exc.strerror})") from None


def read_toml(path: str | Path, schema: Schema, what: str = "config file") -> dict[str, Any]:
    """Read a UTF-8 TOML file and check it against ``schema``."""
    return parse_toml(read_text(path, what), str(path), schema)
