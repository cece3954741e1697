"""The claims in the header of a gain file written by ``flightlab tune``, parsed and re-evaluated
(tests/test_fair_presets.py for the shipped presets, tests/test_tune_protocol.py for examples)."""
from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

from flightlab.control.gains import GainSet, load_gains
from flightlab.mission import STEP, Mission
from flightlab.sim.runner import simulate
from flightlab.tune.delay_margin import delay_margin, margin_of
from flightlab.tune.objective import Objective
from flightlab.tune.search import Evaluator

NUMBER = r"(-?[\d.]+)"


def header_of(text: str) -> str:
    """A gain file's comment lines, joined into one line."""
    return " ".join(line[1:].strip() for line in text.splitlines() if line.startswith("#"))


def claim(pattern: str, header: str) -> tuple[str, ...]:
    """The groups of ``pattern``'s first match in ``header`` (a failed assertion if none)."""
    found = re.search(pattern, header)
    assert found, f"no claim matching {pattern!r}"
    return found.groups()


def objective_of(header: str) -> Objective:
    """The objective a tuned preset's header states (either protocol's wording)."""
    state, weight, measure = claim(r"of the (true|estimated)-state IAE .*?\+ " + NUMBER
                                    + r" x (summed chattering|mean motor-command power)", header)
    max_sat, damping, delay_ms = claim(r"saturation share <= " + NUMBER + r"; every linearised hover pole damped at "
                                        r"least " + NUMBER + r"; stable with " + NUMBER + r" ms of added loop delay", header)
    campaign, scenarios, mission, first, last = claim(
        r"Conditions: campaign (\S+?)(?: and scenarios ([\w, -]+?))?, estimator default, mission (\S+); "
        r"seeds (\d+)-(\d+)", header)
    options = {}
    if "body-rate power in 1-10 Hz" in header:
        options["delay_check"] = "oscillation"
    else:
        options["delay_iae_ratio"] = float(claim(r"IAE at most " + NUMBER + " x", header)[0])
    if "delay margin by bisection >=" in header:
        margin, seed0, seed1 = claim(r"delay margin by bisection >= " + NUMBER + r" ms \(seeds (\d+)-(\d+)\)", header)
        options.update(min_margin=float(margin) / 1000, margin_seeds=int(seed1) - int(seed0) + 1)
    if "Result on seeds" in header:
        final0, final1 = claim(r"Result on seeds (\d+)-(\d+)", header)
        options["final_runs"] = int(final1) - int(final0) + 1
    protocol = re.search(r"Protocol (\S+) \(docs/tuning.md\)", header)
    if protocol:
        options["protocol"] = protocol.group(1)
    box = re.search(r"widened by x[\d.]+ up to x" + NUMBER, header)
    if box:
        options["max_box"] = float(box.group(1))
    return Objective(runs=int(last) - int(first) + 1, first_seed=int(first), weight=float(weight),
                     max_saturation=float(max_sat), min_damping=float(damping), delay=float(delay_ms) / 1000,
                     campaign=campaign, mission=mission, state=state,
                     chattering="variation" if measure == "summed chattering" else "spectral",
                     scenarios=tuple(scenarios.split(", ")) if scenarios else (), **options)


def result_holds(gains: GainSet, header: str, label: str = "Result", mission: Mission | None = None) -> None:
    """The objective's ``label`` claim (objective, IAE, chattering, saturation) re-evaluated:
    flown again on the stated seeds, conditions and constraints (on ``mission`` in place of the
    stated one's name, where given)."""
    objective = objective_of(header)
    if mission is not None:
        objective = replace(objective, mission=mission)
    value, ix, iy, iz, chat, sat = map(float, claim(
        label + r"(?: on seeds \d+-\d+)?: objective " + NUMBER + r" \(IAE x " + NUMBER + ", y " + NUMBER + ", z "
        + NUMBER + "; chattering " + NUMBER + r" (?:%/s|%\^2); saturation share " + NUMBER + "; feasible True", header))
    judged = replace(objective, runs=max(objective.runs, objective.final_runs))
    evaluator = Evaluator(gains.controller, judged, jobs=2)
    try:
        ev = evaluator([gains])[0]
    finally:
        evaluator.close()
    assert ev.feasible and ev.delay_stable
    assert ev.value == pytest.approx(value, abs=0.006)
    np.testing.assert_allclose(ev.iae, (ix, iy, iz), atol=0.06)
    assert ev.chattering == pytest.approx(chat, abs=0.06 if objective.chattering == "variation" else 6e-5)
    assert ev.saturation == pytest.approx(sat, abs=6e-5) and ev.saturation <= objective.max_saturation


def margin_holds(gains: GainSet, header: str, mission: Mission | None = None) -> None:
    """The result's delay margin by bisection, over the stated seeds, is the one stated for its
    restart and meets the bound (flown on ``mission`` where given, as :func:`result_holds`)."""
    objective = objective_of(header)
    if mission is not None:
        objective = replace(objective, mission=mission)
    value, = claim(r"Result on seeds \d+-\d+: objective " + NUMBER, header)
    judged = claim(r"Restarts' best judged again on seeds \d+-\d+: (.*?)\. Restarts'", header)[0]
    values = [float(v.split(" ")[0]) for v in judged.split(", ") if re.match(r"^[\d.]+( |$)", v)]
    stated = claim(r"delay margins by bisection: (.*?)\.(?: |$)", header)[0].split(", ")
    margins = [float(m.split(" ")[0]) if m.endswith(" ms") else np.nan for m in stated]   # by restart
    assert len(margins) == len(values)
    seeds = range(objective.first_seed, objective.first_seed + objective.margin_seeds)
    found = margin_of(delay_margin(gains.controller, gains, seeds, campaign=objective.campaign,
                                   mission=objective.mission))
    assert 1000 * found == pytest.approx(margins[values.index(float(value))]) and found >= objective.min_margin


def step_response(gains: GainSet | str) -> tuple[np.ndarray, np.ndarray]:
    """True position moved on the 1 m step in x and z at t = 1 s, without wind or noise: (t [s from
    the step], moved (n, 3) [m])."""
    controller = gains.controller if isinstance(gains, GainSet) else load_gains(gains).controller
    result = simulate(controller, gains, mission=STEP, wind="none", noise="none")
    return result.t - 1.0, result.true[:, :3] - result.true[0, :3]


def steps_hold(gains: GainSet | str, header: str, label: str = "Step response") -> None:
    """The ``label`` claim: overshoot and 2 % settling time of the 1 m steps in x and z (or that
    a step does not settle within the step mission)."""
    t, moved = step_response(gains)
    for axis, k in (("x", 0), ("z", 2)):
        overshoot, settle, window = claim(
            rf"{label} \(full simulator[^)]*\): .*?1 m step in {axis}: overshoot {NUMBER} %, "
            rf"(?:2 % settling {NUMBER} s|not settled within {NUMBER} s)", header)
        x = moved[:, k]
        assert max(0.0, 100 * (x.max() - 1.0)) == pytest.approx(float(overshoot), abs=0.06)   # 0: never reached
        outside = np.nonzero(np.abs(x - 1.0) > 0.02)[0]
        if window is not None:
            assert outside[-1] == len(x) - 1 and t[-1] == pytest.approx(float(window), abs=0.015)
        else:
            assert t[outside[-1]] == pytest.approx(float(settle), abs=0.015)
