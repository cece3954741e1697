"""The log's text: logged messages, parameter changes in flight, console output and performance counters."""
from __future__ import annotations

from html import escape

from flightlab.io.ulog.topics import RawTopics

LEVELS = {ord("0"): "EMERGENCY", ord("1"): "ALERT", ord("2"): "CRITICAL", ord("3"): "ERROR", ord("4"): "WARNING",
          ord("5"): "NOTICE", ord("6"): "INFO", ord("7"): "DEBUG"}
"""ULog log levels (ASCII digits, syslog order)."""

FOLDED = (("boot_console_output", "Console output"), ("hardfault_plain", "Hard fault"),
          ("perf_top_preflight", "Processes before the flight"), ("perf_top_postflight", "Processes after the flight"),
          ("perf_top_watchdog", "Processes at the watchdog"),
          ("perf_counter_preflight", "Performance counters before the flight"),
          ("perf_counter_postflight", "Performance counters after the flight"))
"""Multi-part info messages shown folded: (key, title)."""


def _value(value) -> str:
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def messages_section(s, raw: RawTopics, t0_us: int, is_mcap: bool) -> None:
    """The logged messages as a table (time [s], level, text), in-flight parameter changes, and folded text."""
    s.heading("Logged messages", "messages")
    if is_mcap:
        s.missing("Logged messages are read from ULog files only (an MCAP file keeps them on /rosout).")
        return
    if raw.log_lines:
        rows = "".join(f"<tr><td>{(stamp - t0_us) / 1e6:.2f}</td><td class='name'>{LEVELS.get(level, str(level))}"
                       f"</td><td style='text-align:left'>{escape(text)}</td></tr>"
                       for level, _, stamp, text in raw.log_lines)
        s.html("<table id='messages'><tr><th>time [s]</th><th class='name'>level</th><th class='name'>message</th></tr>"
               f"{rows}</table>")
    else:
        s.missing("The log holds no logged messages.")
    if raw.changed_parameters:
        rows = "".join(f"<tr><td>{(stamp - t0_us) / 1e6:.2f}</td><td class='name'>{escape(name)}</td>"
                       f"<td>{escape(_value(value))}</td></tr>" for stamp, name, value in raw.changed_parameters)
        s.html("<table id='parameter-changes'><caption>Parameters changed during the log</caption><tr><th>time [s]</th>"
               f"<th class='name'>parameter</th><th>new value</th></tr>{rows}</table>")
    for key, title in FOLDED:
        entries = raw.info_multiple.get(key, [])
        for i, parts in enumerate(entries):
            text = "".join(p if isinstance(p, str) else p.decode("utf-8", "replace") for p in parts)
            ident = key if i == 0 else f"{key}-{i + 1}"   # ids stay unique on the page
            of = f" ({i + 1} of {len(entries)})" if len(entries) > 1 else ""
            s.html(f"<details id='{ident}'><summary>{escape(title)}{of}</summary><pre>{escape(text)}</pre></details>")
