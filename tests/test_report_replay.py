"""The flight report's Controller replay section: PX4's stages, their agreement, findings, motors."""
from __future__ import annotations

import re

from flightlab.report.charts import Book
from flightlab.report.replay_section import replay_section
from flightlab.report.single import _Sections, build_flight_report


def _section(html: str) -> str:
    return html.split("<h2 id='section-controller-replay'>")[1].split("<h2 ")[0]


def test_mixer_era_log_shows_its_attitude_stage_its_findings_and_the_motors(real_logs, tmp_path):
    log = real_logs / "ulog" / "motor_failure.ulg"
    html = build_flight_report(log, tmp_path / "mf.html", command_line="test", interactive=False).read_text()
    section = _section(html)
    table = section.split("<table id='px4-replay'>")[1].split("</table>")[0]
    assert re.search(r"attitude -&gt; rates setpoint</td><td>roll</td><td>\d+</td><td>26\.\d\d %</td>", table)
    # the stages the log cannot feed say why, in the table and in one line each
    for line in ("rates -&gt; torque: inputs not logged: vehicle_angular_velocity.",
                 "allocation -&gt; actuator_motors: not compared: mixer era",
                 "mapping -&gt; actuator_outputs: not compared (protocol): motors driven by UAVCAN."):
        assert f"<p class='missing note'>{line}" in section, line
    assert "<td colspan='6' style='text-align:left'>inputs not logged: vehicle_angular_velocity</td>" in table
    # every attitude channel diverges somewhere: its worst segment is shaded and named
    for axis in ("roll", "pitch", "yaw"):
        assert f"id='px4-attitude-{axis}-worst'" in section, axis
    findings = section.split("<ul class='findings' id='px4-attitude-findings'>")[1].split("</ul>")[0]
    assert findings.count("<li>") == 3 and "roll diverges at 12.1-13.1 s" in findings
    assert "id='px4-motors'" in section and "<li>no motor diverges</li>" in section
    assert "worst: motor 3 at 21.0 s, relative speed 1.09 (within" in section


def test_v1_16_log_shows_the_four_inner_stages_interactive(real_logs, tmp_path):
    log = real_logs / "ulog" / "quadrotor_local.ulg"
    section = _section(build_flight_report(log, tmp_path / "q.html", command_line="test").read_text())
    for stage in ("attitude", "rate", "allocation", "output", "hover_thrust"):
        assert f"id='px4-{stage}'" in section, stage
    table = section.split("<table id='px4-replay'>")[1].split("</table>")[0]
    assert table.count("<tr>") == 1 + 1 + 3 + 3 + 4 + 4 + 2
    # a flight in STAB: position control did not run
    assert ("<p class='missing note'>position -&gt; thrust: not compared: 1 vehicle_local_position_setpoint "
            "samples (position control did not run).") in section
    assert "<td>rates -&gt; torque</td>" not in table  # stage names are in name cells
    assert re.search(r"rates -&gt; torque</td><td>roll</td><td>2684</td><td>0\.36 %</td><td>1\.0000</td>"
                     r"<td>65\.67 %</td>", table)
    # the inner stages within twice their goals: no segment shaded, no finding; the hover thrust
    # estimator's are not (1 in 11 of its local positions logged); no ESC feedback in this log
    inner = section.split("id='px4-hover_thrust'")[0]
    assert "-worst" not in inner and "class='findings'" not in inner
    assert "id='px4-hover_thrust-findings'" in section
    assert "Per-motor divergence: not compared: esc_status (ESC feedback) not logged." in section


def test_an_mcap_log_gets_one_line():
    s = _Sections(Book())
    replay_section(s, "flight.mcap")
    assert s.items[-1] == ("html", "<p class='missing note'>No PX4 stage replay: a PX4 replay reads ULog files "
                                   "(.ulg), not MCAP.</p>")
    assert not s.charts()
