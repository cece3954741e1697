"""ULog metadata shared by both ULog readers: cleaned info fields and the truncation warning."""
from __future__ import annotations

import numbers
from typing import Any


def release_string(value: Any) -> str | None:
    """Version ``v1.2.3 (RC)`` from a ``ver_sw_release`` integer; None for development builds.

    The integer packs major, minor, patch and type bytes (type >= 64 alpha, >= 128 beta,
    >= 192 release candidate, 255 release), as pyulog decodes it.
    """
    major, minor, patch, kind = (value >> 24) & 0xFF, (value >> 16) & 0xFF, (value >> 8) & 0xFF, value & 0xFF
    if kind < 64:
        return None
    label = "" if kind == 255 else " (RC)" if kind >= 192 else " (beta)" if kind >= 128 else " (alpha)"
    return f"v{major}.{minor}.{patch}{label}"


def info_fields(raw: dict[str, Any]) -> dict[str, Any]:
    """Info fields as the Flight keeps them: no binary values, perf counters or boot console,
    plus ``firmware`` from the release number or the git hash."""
    info: dict[str, Any] = {}
    for key, value in raw.items():
        if isinstance(value, (bytes, bytearray)):
            continue
        if key.startswith("perf_") or key.startswith("boot_console"):
            continue
        info[key] = value.item() if hasattr(value, "item") else value
    value = raw.get("ver_sw_release")
    release = release_string(int(value)) if isinstance(value, numbers.Integral) else None
    if release:
        info["firmware"] = release
    elif "ver_sw" in info:
        version = str(info["ver_sw"])
        is_hash = all(c in "0123456789abcdef" for c in version.lower())
        info["firmware"] = f"git {version[:8]}" if is_hash else version
    return info


def truncation_warning(missing: int) -> str:
    """The warning for a file whose last message is cut off by ``missing`` bytes."""
    return (f"file is truncated: the last message is cut off ({missing} bytes incomplete); "
            "everything recorded after that point is lost")
