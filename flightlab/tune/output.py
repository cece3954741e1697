"""Write a tuned gain set as a gain TOML file, with its provenance as comments."""
from __future__ import annotations

from dataclasses import replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

import flightlab
from flightlab.atomic import write_atomic
from flightlab.control.gains import GainSet
from flightlab.control.linear import describe_poles, hover_poles
from flightlab.control.sliding_mode import ultimate_bound
from flightlab.mission import STEP
from flightlab.tune.delay_margin import GROWTH
from flightlab.tune.objective import CHATTERING, Objective
from flightlab.tune.search import RESTART_AGREEMENT, TuneResult
from flightlab.tune.space import NEAR_BOUND, SEARCH_FACTOR, free_parameters


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def _inline(obj, names) -> str:
    return "{ " + ", ".join(f"{n} = {_value(getattr(obj, n))}" for n in names) + " }"


def gains_toml(gains: GainSet, header: list[str]) -> str:
    """A gain-set TOML document (the format of control/presets/*.toml) with comment lines first."""
    lines = [f"# {h}" if h else "#" for h in header]
    lines += [f"name = {_value(gains.name)}", f"controller = {_value(gains.controller)}",
              f"description = {_value(gains.description)}"]
    lines += ([f"integral = {_value(gains.integral)}"] if gains.integral != "off" else []) + [""]
    for flat in ("pd", "px4"):   # sections of plain values
        section = getattr(gains, flat)
        if section is not None:
            lines.append(f"[{flat}]")
            lines += [f"{k} = {_value(v)}" for k, v in vars(section).items()]
            return "\n".join(lines) + "\n"
    bs, smc = gains.backstepping, gains.sliding_mode
    chain = ("alpha1", "k1", "alpha2", "k2", "alpha3", "k3")
    lines += ["[backstepping]", f"lyapunov_weights = {_value(bs.lyapunov_weights)}",
              f"x = {_inline(bs.x, chain)}", f"y = {_inline(bs.y, chain)}",
              f"yaw = {{ alpha = {_value(bs.yaw_alpha)}, k = {_value(bs.yaw_k)} }}"]
    lines += [f"{k} = {_value(getattr(bs, k))}" for k in
              ("tilt_saturation_deg", "thrust_filter_s", "thrust_floor", "angle_limit_deg", "heading_frame",
               "ki", "integral_limit")]
    lines += ["", "[sliding_mode]"] + [f"{k} = {_value(v)}" for k, v in vars(smc).items()]
    return "\n".join(lines) + "\n"


def _chattering(value: float, unit: str) -> str:
    """A chattering figure: %/s to 0.1, motor power [%^2] to 4 significant digits."""
    return f"{value:.1f}" if unit == "%/s" else f"{value:.4g}"


def _objective_line(objective: Objective) -> str:
    over = "the runs and scenarios" if objective.scenarios else "the runs"
    measure = ("summed chattering of the four Fig. 7 channels [%/s]" if objective.chattering == "variation"
               else "mean motor-command power in 10-50 Hz [%^2]")
    return (f"Protocol {objective.protocol} (docs/tuning.md). Objective: mean over {over} of the "
            f"{objective.state}-state IAE x + y + z (sum of |e_k| at 100 Hz) + {objective.weight:g} x {measure}.")


def _constraints_line(objective: Objective) -> str:
    delay = f"{1000 * objective.delay:.0f} ms of added loop delay"
    if objective.delay <= 0:
        check = "no delay check"
    elif objective.delay_check == "iae-ratio":
        check = (f"stable with {delay} (every run completes, its true-state IAE at most "
                 f"{objective.delay_iae_ratio:g} x the IAE without the delay)")
    else:
        check = (f"stable with {delay} on run 0 (it completes, its body-rate power in 1-10 Hz at most "
                 f"{GROWTH:g} x that without the delay)")
    if objective.min_margin > 0:
        last = objective.first_seed + objective.margin_seeds - 1
        check += (f"; each restart's best: delay margin by bisection >= {1000 * objective.min_margin:.0f} ms "
                  f"(seeds {objective.first_seed}-{last})")
    return (f"Constraints: no crash; motor saturation share <= {objective.max_saturation:g}; every linearised "
            f"hover pole damped at least {objective.min_damping:g}; {check}.")


def _box_lines(result: TuneResult, start: GainSet, objective: Objective) -> list[str]:
    """What the search box did (protocols that widen it) and which gains ended at its bound."""
    names = [p.name for p in free_parameters(start)]
    side = {-1: "lower", 1: "upper"}
    lines = []
    if objective.max_box > SEARCH_FACTOR:
        grown = "; ".join(f"restart {r + 1}: {names[h.index]} at its {side[h.side]} bound x{h.factor ** h.side:g}"
                          for r, h in result.widened) or "none"
        lines.append(f"Box widened (a gain within {100 * NEAR_BOUND:g} % of a bound): {grown}.")
    if result.at_bound:
        lines.append(f"At a bound of the final box (within {100 * NEAR_BOUND:g} %, the box at most "
                     f"x{objective.max_box:g}): " + "; ".join(
                         f"{names[h.index]} at x{h.factor ** h.side:g} of the start" for h in result.at_bound)
                     + " (a finding, not a tuned value).")
    return lines


def margin_text(margin: float) -> str:
    """A restart's delay margin [s] as text ("not bisected (infeasible)" where NaN)."""
    return f"{1000 * margin:.0f} ms" if np.isfinite(margin) else "not bisected (infeasible)"


def provenance(result: TuneResult, objective: Objective, start: GainSet, seed: int) -> list[str]:
    """Comment lines saying how the gain set was made and what it achieved."""
    ev = result.evaluation
    rec = objective.record()
    free = ", ".join(p.name for p in free_parameters(start))
    scenarios = f" and scenarios {', '.join(objective.scenarios)}" if objective.scenarios else ""
    unit = CHATTERING[objective.chattering]
    judged = (f" on seeds {objective.first_seed}-{objective.first_seed + max(objective.runs, objective.final_runs) - 1}"
              if objective.final_runs else "")
    box = (f", a side widened by x{SEARCH_FACTOR:g} up to x{objective.max_box:g} where a restart's best is at it"
           if objective.max_box > SEARCH_FACTOR else "")
    lines = [
        f"Tuned by flightlab tune {flightlab.__version__} on {datetime.now(timezone.utc).date().isoformat()} "
        f"from the gain set {start.name!r}.",
        _objective_line(objective),
        _constraints_line(objective),
        f"Conditions: campaign {rec['campaign']}{scenarios}, estimator {rec['estimator'] or 'default'}, mission "
        f"{rec['mission']}; seeds {rec['seeds'][0]}-{rec['seeds'][-1]} (common random numbers).",
        f"Search: CMA-ES on log gains (within x{SEARCH_FACTOR:g} of the start{box}), free: {free}; {result.budget_per_restart} "
        f"evaluations per restart x {len(result.restart_values)} restarts"
        + (f" (+ {result.continuations} after a widening)" if result.continuations else "")
        + f" = {result.evaluations}, seed {seed} "
        f"(restarts run until the {result.agreeing} best agree).",
        *_box_lines(result, start, objective),
        f"Result{judged}: objective {ev.value:.2f} (IAE x {ev.iae[0]:.1f}, y {ev.iae[1]:.1f}, z {ev.iae[2]:.1f}; "
        f"chattering {_chattering(ev.chattering, unit)} {unit}; saturation share {ev.saturation:.4f}; "
        f"feasible {ev.feasible}).",
        "Linearised hover poles [1/s] (rigid body, no motor lag or delay): x loop "
        f"{describe_poles(hover_poles(result.gains)['x'])}; z loop {describe_poles(hover_poles(result.gains)['z'])}.",
        "Restarts' best objectives: " + ", ".join(f"{v:.2f}" for v in result.restart_values)
        + f" (the {result.agreeing} best spread {100 * result.spread:.2f} %; agree within {100 * RESTART_AGREEMENT:.0f} %: "
        f"{'yes' if result.restarts_agree else 'no'}).",
    ]
    if result.final:
        lines.append(f"Restarts' best judged again{judged}: " + ", ".join(
            f"{e.value:.2f}" + ("" if e.feasible else f" (infeasible: {e.reason})") for e in result.final) + ".")
    if result.margins:
        lines.append("Restarts' best delay margins by bisection: " + ", ".join(
            margin_text(m) for m in result.margins) + ".")
    return lines


def step_response(gains: GainSet) -> dict[str, tuple[float, float | None]]:
    """Overshoot [%] and 2 % settling time [s] of the x and z position loops on the 1 m step of
    :data:`flightlab.mission.STEP` (full simulator, no wind, no sensor errors); the settling time
    is None where the last sample is still outside the 2 % band (not settled in the mission)."""
    from flightlab.sim.runner import simulate

    result = simulate(gains.controller, gains, mission=STEP, wind="none", noise="none")
    t = result.t - STEP.starts[0]
    out = {}
    for axis, k in (("x", 0), ("z", 2)):
        moved = result.true[:, k] - result.true[0, k]
        outside = np.nonzero(np.abs(moved - 1.0) > 0.02)[0]
        settled = not len(outside) or outside[-1] < len(moved) - 1
        out[axis] = (max(0.0, 100.0 * (moved.max() - 1.0)),
                     (float(t[outside[-1]]) if len(outside) else 0.0) if settled else None)
    return out


def _settling(settle: float | None) -> str:
    window = STEP.duration - STEP.starts[0]
    return f"2 % settling {settle:.2f} s" if settle is not None else f"not settled within {window:.2f} s"


def response_claims(gains: GainSet) -> list[str]:
    """Comment lines on the closed loop's behaviour: the step response, and for BS+SMC the
    altitude law's form and its ultimate bound under a constant 1 m/s^2 disturbance."""
    steps = step_response(gains)
    lines = ["Step response (full simulator, no wind or sensor errors): " + "; ".join(
        f"1 m step in {axis}: overshoot {over:.2f} %, {_settling(settle)}"
        for axis, (over, settle) in steps.items()) + "."]
    if gains.sliding_mode is not None:
        smc = gains.sliding_mode
        kind = "practical" if smc.boundary_layer > 0 else "ideal"
        line = f"Altitude: {kind} {smc.surface} sliding mode"
        if smc.boundary_layer > 0:
            s_max, xi1_max = ultimate_bound(smc.surface, smc.R, smc.p / smc.q, smc.eps, smc.rho,
                                            smc.boundary_layer, 1.0)
            line += (f" (boundary layer Phi = {smc.boundary_layer:.3f} m/s), not finite-time: a constant 1 m/s^2 "
                     f"disturbance leaves |S| <= {s_max:.3f} m/s and an altitude error <= {100 * xi1_max:.2f} cm.")
        lines.append(line)
    return lines


def write_tuned(path: str | Path, result: TuneResult, objective: Objective, start: GainSet, seed: int,
                name: str | None = None) -> Path:
    """Write the tuned gain set of ``result`` to ``path`` (atomically)."""
    gains = replace(result.gains, name=name or Path(path).name.split(".")[0],
                    description=f"{start.controller} gains tuned by CMA-ES from {start.name!r} "
                                f"(objective {result.evaluation.value:.2f}; see the header)")
    text = gains_toml(gains, provenance(result, objective, start, seed) + response_claims(gains))
    return write_atomic(Path(path), lambda p: p.write_text(text, encoding="utf-8"))
