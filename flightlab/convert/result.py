"""What a conversion did: the topics written, the ones left out and why."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Conversion:
    """Summary of one conversion.

    Attributes
    ----------
    source, target : Path
    topics : list of (str, int)
        Topic (ULog name or MCAP channel) and the number of messages written for it.
    skipped : list of (str, str)
        Topics that could not be converted and why.
    log_messages : int
        Logged text messages written (``/rosout`` records or ULog logging messages).
    extra : list of str
        Channels added by a profile (``--profile foxglove``).
    """

    source: Path
    target: Path
    topics: list[tuple[str, int]] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    log_messages: int = 0
    extra: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        """A short human-readable account, one line per fact."""
        messages = sum(n for _, n in self.topics)
        out = [f"wrote {self.target}: {len(self.topics)} topics, {messages} messages, "
               f"{self.log_messages} log messages"]
        if self.extra:
            out.append("added: " + ", ".join(self.extra))
        out.extend(f"not converted: {name}: {reason}" for name, reason in self.skipped)
        return out
