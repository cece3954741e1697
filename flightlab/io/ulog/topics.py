"""Named raw topics of a ULog file, for analyses that need topics a Flight does not keep.

The Flight's readers parse only the topics flightlab maps (:func:`flightlab.io.px4.all_topics`);
:func:`read_topics` parses the file again for the topics it is asked for, with the same
vectorised reader (pyulog where that reader refuses the file), so the ordinary load stays as
fast as it is.
"""
from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flightlab.io.ulog.definitions import ReaderRefused
from flightlab.io.ulog.file import check_header, read_bytes


@dataclass
class RawTopics:
    """Raw topic tables, info and parameters of one ULog file.

    Attributes
    ----------
    source : str
        The file.
    topics : dict
        Topic name -> list of instance tables (field -> samples, ``timestamp`` [us]), instance 0 first;
        only the topics asked for that hold data.
    info : dict
        Info messages (``ver_sw_release`` ...).
    parameters : dict
        Initial parameter values.
    changed_parameters : list of (int, str, value)
        Parameter changes in the data section: (timestamp [us], name, value), in file order.
    log_lines : list of (int, int, int, str)
        Logged strings: (level, tag or -1, timestamp [us], text), in file order.
    info_multiple : dict
        Multi-part info messages (``boot_console_output``, ``perf_top_preflight`` ...): key -> list of
        messages, each a list of parts.
    """

    source: str
    topics: dict[str, list[dict[str, np.ndarray]]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    changed_parameters: list[tuple[int, str, Any]] = field(default_factory=list)
    log_lines: list[tuple[int, int, int, str]] = field(default_factory=list)
    info_multiple: dict[str, list[list[Any]]] = field(default_factory=dict)

    def table(self, name: str, instance: int = 0) -> dict[str, np.ndarray] | None:
        """One instance of a topic, or None where the log has no such data."""
        tables = self.topics.get(name, [])
        return tables[instance] if instance < len(tables) else None


def read_topics(path: str | Path, names: Collection[str]) -> RawTopics:
    """Read the named topics of a ULog file (``.ulg`` or ``.ulg.gz``).

    Parameters
    ----------
    path : str or Path
    names : collection of str
        Topic names as the file spells them (``vehicle_torque_setpoint`` ...).

    Raises
    ------
    LogFormatError
        Not a readable ULog file.
    """
    path = Path(path)
    data = read_bytes(path)
    check_header(path, data)
    from flightlab.io.ulog.fast import parse_ulog

    try:
        c = parse_ulog(path, data, names)
    except ReaderRefused:
        return _read_with_pyulog(path, data, names)
    return RawTopics(str(path), c.topics, dict(c.info), dict(c.parameters), list(c.changed_parameters),
                     list(c.log_lines), dict(c.info_multiple))


def _read_with_pyulog(path: Path, data: bytes, names: Collection[str]) -> RawTopics:
    from flightlab.io.ulog.reader import parse_ulog as pyulog_parse

    ulog, _ = pyulog_parse(path, list(names), data)
    topics: dict[str, list[dict[str, np.ndarray]]] = {}
    for d in sorted(ulog.data_list, key=lambda d: (d.name, d.multi_id)):
        topics.setdefault(d.name, []).append(d.data)
    changed = [(int(t), k, v) for t, k, v in ulog.changed_parameters]
    lines = [(int(m.log_level), -1, int(m.timestamp), m.message) for m in ulog.logged_messages]
    lines += [(int(m.log_level), int(tag), int(m.timestamp), m.message)
              for tag, messages in ulog.logged_messages_tagged.items() for m in messages]
    lines.sort(key=lambda line: line[2])
    return RawTopics(str(path), topics, dict(ulog.msg_info_dict), dict(ulog.initial_parameters), changed, lines,
                     dict(ulog.msg_info_multiple_dict))
