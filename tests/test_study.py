"""`flightlab study`: study files and their one-line errors, a small study flown with paired
seeds, its resumption after a kill, and the per-cell statistics."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from flightlab.analysis.dataset import KILL_ENV, RowStore
from flightlab.campaign.draw import airframe_of
from flightlab.cli import app
from flightlab.study.effects import factor_curve, mcnemar_p, study_effects
from flightlab.study.plan import plan_cells
from flightlab.study.run import DATASET, PROVENANCE, fly_study, read_study_rows
from flightlab.study.spec import example_names, load_study, parse_study

REPO = Path(__file__).resolve().parent.parent

SMALL = """
name = "small"
runs = 3
seed = 5
metrics = ["iae", "chattering"]

[controllers]
bs-smc = "default"
pd = "default"

[factors.wind]
quantity = "wind.mean_speed"
levels = [0, 6]
"""
"""The suite's study: 2 levels x 3 pairs x 2 controllers = 12 flights."""


def write(tmp_path: Path, text: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


BAD = {
    "unknown factor quantity": (SMALL.replace('"wind.mean_speed"', '"wind.mean_sped"'),
                                "factors.wind.quantity: unknown quantity 'wind.mean_sped' (did you mean 'wind.mean_speed'?)"),
    "empty level list": (SMALL.replace("levels = [0, 6]", "levels = []"), "factors.wind.levels: empty"),
    "level outside the domain": (SMALL.replace("levels = [0, 6]", "levels = [0, -2]"),
                                 "factors.wind.levels[1]: -2 is outside the domain of wind.mean_speed (within 0 to 30)"),
    "runs below 2": (SMALL.replace("runs = 3", "runs = 1"), "runs: at least 2 pairs per cell"),
    "unknown key": (SMALL.replace("seed = 5", "sed = 5"), "sed: unknown key (did you mean 'seed'?)"),
    "unknown factor key": (SMALL.replace("levels = [0, 6]", "levels = [0, 6]\nlevel = 3"),
                           "factors.wind.level: unknown key (did you mean 'levels'?)"),
    "unknown controller": (SMALL.replace('pd = "default"', 'pdd = "default"'), "controllers.pdd: unknown controller"),
    "distribution parameter of a constant": (SMALL.replace('"wind.mean_speed"', '"gps.rate.sigma"'),
                                             "factors.wind.quantity: gps.rate is a constant"),
    "invalid cell campaign": (SMALL.replace('"wind.mean_speed"', '"gps.jitter.low"'),
                              "factors.wind: the cell wind=6 makes an invalid campaign (gps.jitter: low 6.0 is above high 0.5)"),
    "unknown metric": (SMALL.replace('"chattering"]', '"chatering"]'), "metrics[1]: unknown metric 'chatering'"),
    "airframe count not whole": (SMALL.replace('"wind.mean_speed"', '"airframes"').replace("[0, 6]", "[1, 2.5]"),
                                 "factors.wind.levels[1]: 2.5 is outside the domain of airframes "
                                 "(a whole number >= 1)"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_study_file_is_one_line_naming_file_and_key(tmp_path, case):
    text, expected = BAD[case]
    path = write(tmp_path, text)
    result = CliRunner().invoke(app, ["study", str(path), "-o", str(tmp_path / "out")])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert lines[0].startswith(f"flightlab: error: {path}: ") and expected in lines[0], lines[0]
    assert not (tmp_path / "out").exists()


def test_examples_load_with_their_cells():
    assert example_names() == ["airframes", "wind", "wind-gps"]
    assert [c.campaign.airframes for c in plan_cells(load_study("airframes"))] == [1, 2, 3, 5, 10]
    wind, both = load_study("wind"), load_study("wind-gps")
    assert [c.values["wind"] for c in plan_cells(wind)] == list(np.arange(9.0))
    assert wind.runs * len(plan_cells(wind)) * 2 == 360
    cells = plan_cells(both)
    assert len(cells) == 15 and cells[4].values == {"wind": 2.0, "gps": 1.0}
    assert cells[4].campaign.sections["gps"]["bias"] == 1.0 and cells[4].campaign.sections["wind"]["mean_speed"] == 2.0
    # the base campaign's other draws are untouched
    assert cells[4].campaign.sections["gps"]["jitter"] == {"dist": "uniform", "low": 0.2, "high": 0.5}


def test_cell_keys_change_only_with_what_a_cell_flies(tmp_path):
    keys = [c.key for c in plan_cells(parse_study(SMALL, "a"))]
    renamed = SMALL.replace('name = "small"', 'name = "other"\ndescription = "same cells"').replace("runs = 3", "runs = 4")
    assert [c.key for c in plan_cells(parse_study(renamed, "b"))] == keys
    moved = [c.key for c in plan_cells(parse_study(SMALL.replace("[0, 6]", "[0, 5]"), "c"))]
    assert moved[0] == keys[0] and moved[1] != keys[1]


AIRFRAMES = SMALL.replace('name = "small"', 'name = "airframes"\ncampaign = "paper-outdoor-airframes"').replace(
    "[factors.wind]", "[factors.fleet]").replace('"wind.mean_speed"', '"airframes"').replace("[0, 6]", "[1, 2, 5]")


def test_airframe_count_is_a_factor_and_a_base_campaigns_airframes_are_kept():
    cells = plan_cells(parse_study(AIRFRAMES, "airframes.toml"))
    assert [c.values["fleet"] for c in cells] == [1.0, 2.0, 5.0]
    assert [c.campaign.airframes for c in cells] == [1, 2, 5] and len({c.key for c in cells}) == 3
    # run seed s of a cell flies airframe s mod K
    assert [[airframe_of(c.campaign, seed) for seed in range(5, 8)] for c in cells] == [[0, 0, 0], [1, 0, 1], [0, 1, 2]]
    unswept = plan_cells(parse_study(AIRFRAMES.replace('"airframes"', '"wind.mean_speed"').replace("[1, 2, 5]", "[0]"),
                                     "wind.toml"))
    assert unswept[0].campaign.airframes == 5   # the base campaign's five airframes, not one
    lhs = AIRFRAMES.replace("levels = [1, 2, 5]", "low = 1.0\nhigh = 6.0").replace("seed = 5", 'seed = 5\ndesign = "lhs"\nsamples = 5')
    drawn = [c.values["fleet"] for c in plan_cells(parse_study(lhs, "lhs"))]
    assert all(v.is_integer() and 1 <= v <= 6 for v in drawn) and len(set(drawn)) >= 4


def test_latin_hypercube_covers_every_stratum():
    text = SMALL.replace('levels = [0, 6]', 'low = 0.0\nhigh = 8.0').replace('seed = 5', 'seed = 5\ndesign = "lhs"\nsamples = 8')
    values = sorted(c.values["wind"] for c in plan_cells(parse_study(text, "lhs")))
    assert [int(v) for v in values] == list(range(8))   # one sample in each eighth of [0, 8]


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """The small study flown once, uninterrupted."""
    root = tmp_path_factory.mktemp("study")
    study = parse_study(SMALL, str(root / "small.toml"))
    result = fly_study(study, root / "out")
    return study, root / "out", result


def test_small_study_flies_paired_rows_with_provenance(flown):
    study, out, result = flown
    assert (result.flown, result.reused, len(result.rows)) == (6, 0, 12)
    rows = pd.DataFrame(result.rows)
    assert sorted(rows.seed.unique()) == [5, 6, 7]
    assert set(rows.study_sha256) == {study.digest} and rows.code_digest.nunique() == 1
    assert (rows.iae_true_x > 0).all() and (rows.chattering > 0).all()
    # the pair shares its conditions: at one seed the two controllers fly different IAEs in the same cell
    a, b = (rows[rows.controller == c].set_index(["cell", "seed"]).sort_index() for c in ("bs-smc", "pd"))
    assert not np.allclose(a.iae_true_x, b.iae_true_x)
    provenance = json.loads((out / PROVENANCE).read_text())
    assert provenance["study_sha256"] == study.digest and provenance["seeds"] == [5, 6, 7]
    assert (out / "study.toml").read_text() == SMALL
    again = fly_study(study, out)
    assert (again.flown, again.reused) == (0, 6)
    pd.testing.assert_frame_equal(pd.DataFrame(again.rows), rows)


def test_changed_study_flies_only_its_new_cells(flown, tmp_path):
    study, out, _ = flown
    import shutil

    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    changed = parse_study(SMALL.replace("[0, 6]", "[0, 3]"), "changed.toml")
    result = fly_study(changed, copy)
    assert (result.flown, result.reused) == (3, 3)
    assert len(RowStore(copy / DATASET, "controller").read()) == 12   # the wind 6 cell's rows dropped


def test_killed_study_resumes_without_flying_a_pair_twice(flown, tmp_path):
    """Killed (SIGKILL) after its third commit, the study's next run flies only the pairs not
    committed, and its rows equal those of the uninterrupted run."""
    study, reference, _ = flown
    path = write(tmp_path, SMALL, "small.toml")
    out = tmp_path / "out"
    code = ("from flightlab.study.run import _Committer; _Committer.MIN_INTERVAL_S = 0; "
            "from flightlab.cli import run; run()")
    env = {**os.environ, "PYTHONPATH": str(REPO), KILL_ENV: "record-renamed:3"}
    args = [sys.executable, "-c", code, "study", str(path), "-o", str(out), "--jobs", "1"]
    killed = subprocess.run(args, env=env, capture_output=True, text=True, timeout=300)
    assert killed.returncode == -9, killed.stderr
    assert len(RowStore(out / DATASET, "controller").read()) == 6    # three pairs committed
    env.pop(KILL_ENV)
    resumed = subprocess.run(args, env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "flew 3 pairs (6 flights), reused 3" in resumed.stdout
    key = ["cell", "seed", "controller"]
    got = pd.DataFrame(read_study_rows(out)).sort_values(key).reset_index(drop=True)
    want = pd.DataFrame(read_study_rows(reference)).sort_values(key).reset_index(drop=True)
    pd.testing.assert_frame_equal(got.drop(columns="study_sha256"), want.drop(columns="study_sha256"))


def test_a_study_on_dask_flies_the_local_pools_rows(flown, tmp_path):
    pytest.importorskip("distributed")
    from flightlab.analysis.task import TaskSettings

    study, _, result = flown
    on_dask = fly_study(study, tmp_path / "dask", TaskSettings(engine="dask", jobs=2))
    assert (on_dask.flown, on_dask.reused) == (6, 0)
    key = ["cell", "seed", "controller"]
    got = pd.DataFrame(on_dask.rows).sort_values(key).reset_index(drop=True)
    want = pd.DataFrame(result.rows).sort_values(key).reset_index(drop=True)
    pd.testing.assert_frame_equal(got, want)


def test_effects_per_cell_with_holm_and_band(flown):
    study, _, result = flown
    effects = study_effects(result.rows, study, resamples=200)
    cells = effects.cells
    assert len(cells) == 2 * 7 and cells["shown"].all()       # 2 cells x (6 IAE + chattering)
    # Holm over the 14 tests: never below the raw p, and at least the smallest p times 14
    assert (cells.p_holm >= cells.p - 1e-15).all()
    assert np.isclose(cells.p_holm.min(), min(1.0, 14 * cells.p.min()))
    # the simultaneous band contains the cell's own 95 % interval
    assert (cells.band_low <= cells.pct_low + 1e-9).all() and (cells.band_high >= cells.pct_high - 1e-9).all()
    rows = pd.DataFrame(result.rows)
    a = rows[(rows.controller == "bs-smc") & (rows.cell == 0)].sort_values("seed").iae_true_x.to_numpy()
    b = rows[(rows.controller == "pd") & (rows.cell == 0)].sort_values("seed").iae_true_x.to_numpy()
    pct = cells[(cells.cell == 0) & (cells.metric == "IAE x") & (cells.state == "true")].pct.item()
    assert np.isclose(pct, 100 * (np.exp(np.mean(np.log(a / b))) - 1))
    assert (effects.crashes.crash_a == 0).all() and len(effects.curves) == 7


def test_a_latin_hypercube_study_flies_its_cells_and_fits_a_curve_per_factor(tmp_path):
    text = SMALL.replace("levels = [0, 6]", "low = 0.0\nhigh = 8.0").replace(
        "seed = 5", 'seed = 5\ndesign = "lhs"\nsamples = 4').replace("runs = 3", "runs = 2").replace(
        '"chattering"]', '"crash"]') + '\n[factors.gps]\nquantity = "gps.bias"\nlow = 0.25\nhigh = 2.0\n'
    study = parse_study(text, str(tmp_path / "lhs.toml"))
    result = fly_study(study, tmp_path / "out")
    rows = pd.DataFrame(result.rows)
    assert (result.flown, len(rows)) == (8, 16) and sorted(rows.cell.unique()) == [0, 1, 2, 3]
    cells = plan_cells(study)
    for cell in cells:   # each cell flew its own sampled conditions
        flown = rows[rows.cell == cell.index]
        assert (flown.f_wind == cell.values["wind"]).all() and (flown.f_gps == cell.values["gps"]).all()
    effects = study_effects(result.rows, study, resamples=100)
    assert len(effects.cells) == 4 * 6   # 4 cells x 6 IAE
    assert sorted({c["factor"] for c in effects.curves}) == ["gps", "wind"] and len(effects.curves) == 2 * 6


def synthetic_pairs(levels, seeds: int, effect, noise: float = 0.02, crash=None) -> pd.DataFrame:
    """Pairs whose log-ratio is effect(level) plus a per-seed offset shared by every level and noise."""
    rng = np.random.default_rng(1)
    offset = rng.normal(0, noise, seeds)
    rows = []
    for cell, x in enumerate(levels):
        for seed in range(seeds):
            r = effect(x) + offset[seed] + rng.normal(0, noise)
            rows.append({"cell": cell, "pair": seed, "seed": seed, "f_wind": x, "crashed_a": bool(crash and crash(x, seed)),
                         "crashed_b": False, "m_a": 100.0 * np.exp(r), "m_b": 100.0})
    return pd.DataFrame(rows)


def test_crossover_found_where_the_effect_changes_sign():
    pairs = synthetic_pairs(np.arange(9.0), 30, lambda x: 0.05 * (x - 3.5))
    curve = factor_curve(pairs, "wind", "m", resamples=400)
    assert abs(curve["crossover"] - 3.5) < 0.3
    lo, hi = curve["crossover_ci"]
    assert lo < 3.5 < hi and hi - lo < 1.5 and curve["crossover_share"] > 0.95
    flat = factor_curve(synthetic_pairs(np.arange(9.0), 30, lambda x: 0.1), "wind", "m", resamples=400)
    assert flat["crossover"] is None and flat["crossover_share"] < 0.05


def test_crashed_pairs_leave_the_effect_and_hide_a_cell():
    """3 of 10 pairs of the wind 8 cell crash (bs-smc only): its crash shares differ by McNemar's
    count, and with 70 % of its pairs flown its IAE effect is not shown."""
    pairs = synthetic_pairs([0.0, 8.0], 10, lambda x: -0.1, crash=lambda x, s: x > 4 and s < 3)
    study = parse_study(SMALL.replace('metrics = ["iae", "chattering"]', 'metrics = ["iae"]'), "s")
    rows = []
    for _, p in pairs.iterrows():
        for c, suffix in (("bs-smc", "_a"), ("pd", "_b")):
            crashed = bool(p["crashed" + suffix])
            rows.append({"controller": c, "cell": p.cell, "pair": p.pair, "seed": p.seed, "f_wind": p.f_wind,
                         "crashed": crashed, **{f"iae_{s}_{x}": None if crashed else p["m" + suffix]
                                                for s in ("true", "est") for x in "xyz"}})
    effects = study_effects(rows, study, resamples=100)
    crashes = effects.crashes.set_index("cell")
    assert crashes.loc[1, "crash_a"] == pytest.approx(0.3) and crashes.loc[0, "crash_a"] == 0
    assert crashes.loc[1, "mcnemar_p"] == pytest.approx(0.25)     # 3 discordant pairs: 2 x 0.5^3
    assert mcnemar_p(0, 0) == 1.0
    cells = effects.cells.set_index("cell")
    assert cells.loc[0, "shown"].all() and not cells.loc[1, "shown"].any()
    assert (cells.loc[1, "verdict"] == "not shown").all() and cells.loc[1, "pct"].isna().all()
    assert np.allclose(cells.loc[0, "pct"], 100 * np.expm1(np.mean(np.log(pairs[pairs.cell == 0].m_a / 100.0))))
    assert "only 7 of 10 pairs flew" in cells.loc[1, "finding"].iloc[0]


def test_delay_margin_is_the_last_rung_the_flight_tolerates():
    from flightlab.sim.runner import fly_run, prepare_run
    from flightlab.study.run import AXES, DELAY_IAE_RATIO, DELAY_LADDER, _reduce, delay_margin

    run = prepare_run(seed=3, campaign="paper-outdoor")
    nominal = _reduce(fly_run("pd", None, run))
    margin = delay_margin("pd", None, run, 0.0, nominal)
    assert margin in DELAY_LADDER
    reference = sum(nominal[f"iae_true_{a}"] for a in AXES)
    held = _reduce(fly_run("pd", None, run, margin))
    assert not held["crashed"] and sum(held[f"iae_true_{a}"] for a in AXES) <= DELAY_IAE_RATIO * reference
    rung = DELAY_LADDER.index(margin)
    if rung + 1 < len(DELAY_LADDER):
        failed = _reduce(fly_run("pd", None, run, DELAY_LADDER[rung + 1]))
        assert failed["crashed"] or sum(failed[f"iae_true_{a}"] for a in AXES) > DELAY_IAE_RATIO * reference


def test_a_failing_pair_keeps_the_pairs_flown_before_it(tmp_path, monkeypatch):
    """A pair that fails stops the study with one error naming it; the pairs flown before it are
    committed, and the next run flies only the others."""
    import flightlab.study.run as run_module
    from flightlab.analysis.task import TaskSettings
    from flightlab.errors import FlightlabError, MissingDataError

    fly = run_module.fly_pair
    calls = []

    def failing(job, study):
        calls.append(job.pair)
        if len(calls) == 3:
            raise MissingDataError(None, "the simulator refused")
        return fly(job, study)

    monkeypatch.setattr(run_module, "fly_pair", failing)
    study = parse_study(SMALL, "small.toml")
    with pytest.raises(FlightlabError, match=r"small.toml: pair \d of cell wind=\d+: the simulator refused"):
        fly_study(study, tmp_path / "out", TaskSettings(jobs=1))
    assert len(RowStore(tmp_path / "out" / DATASET, "controller").read()) == 4
    monkeypatch.setattr(run_module, "fly_pair", fly)
    again = fly_study(study, tmp_path / "out", TaskSettings(jobs=1))
    assert (again.flown, again.reused) == (4, 2)
