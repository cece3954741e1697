"""Closed-loop flights of the bundled simulator, the logs it writes and sample_logs/."""
from __future__ import annotations

import gzip
import hashlib

import numpy as np
import pytest
from typer.testing import CliRunner

import flightlab
from flightlab.cli import app
from flightlab.mission import STEP
from flightlab.io.simlog import write_sim_ulog
from flightlab.sim.runner import simulate

from conftest import REPO


def _max_error(result):
    return np.max(np.abs(result.true[:, :3] - result.reference[:, :3]), axis=0)


@pytest.mark.parametrize("controller, gains, bound", [("bs-smc", "tuned", (0.10, 0.08, 0.04)),
                                                     ("pd", "pd", (0.10, 0.08, 0.13))])
def test_smooth_mission_without_disturbances(controller, gains, bound):
    result = simulate(controller, gains, mission="paper-smooth", wind="none", noise="none")
    assert result.crashed_at is None
    assert np.all(_max_error(result) < bound)


def test_printed_mission_jumps():
    """The printed reference jumps 10 m at t = 10 s: tuned BS+SMC and PD survive it, Table 1 does not."""
    for controller, gains in (("bs-smc", "tuned"), ("pd", "pd")):
        result = simulate(controller, gains, mission="paper", wind="none", noise="none")
        assert result.crashed_at is None
        assert _max_error(result)[0] == pytest.approx(10.0, abs=0.01)   # the jump itself
        late = result.t > 50
        assert np.max(np.abs(result.true[late, 0] - result.reference[late, 0])[:700]) < 0.15
    tilt = np.degrees(np.max(np.abs(simulate("bs-smc", "tuned", mission="paper", wind="none", noise="none").true[:, 7])))
    assert 45 < tilt < 60  # the tuned set tilts about 51 degrees on the jump
    paper = simulate("bs-smc", gains="paper", mission="paper", wind="none", noise="none")
    assert paper.crashed_at == pytest.approx(10.12, abs=0.05)


def test_paper_gains_fly_the_smooth_mission_without_disturbances():
    result = simulate("bs-smc", gains="paper", mission="paper-smooth", wind="none", noise="none")
    assert result.crashed_at is None and np.all(_max_error(result) < 0.1)


def test_pd_step_response():
    """Overshoot 0.02 % (x), 0.006 % (z) on a 1 m step; 2 % settling 4.1 s (x), 2.9 s (z): pd.toml's claims."""
    result = simulate("pd", "pd", mission=STEP, wind="none", noise="none")
    t = result.t - 1.0
    for axis, settle, overshoot_pct in ((0, 4.08, 0.020), (2, 2.91, 0.006)):
        x = result.true[:, axis] - result.true[0, axis]
        assert 100 * (x.max() - 1.0) == pytest.approx(overshoot_pct, abs=0.0006)
        outside = np.nonzero(np.abs(x - 1.0) > 0.02)[0]
        assert t[outside[-1]] == pytest.approx(settle, abs=0.05)


def test_deterministic_from_seed():
    a, b = simulate("pd", seed=5), simulate("pd", seed=5)
    np.testing.assert_array_equal(a.seen, b.seen)
    assert not np.array_equal(a.seen, simulate("pd", seed=6).seen)


@pytest.mark.parametrize("suffix", [".ulg", ".ulg.gz"])
def test_ulog_round_trip(tmp_path, suffix):
    result = simulate("bs-smc", seed=2)
    path = write_sim_ulog(result, tmp_path / f"run{suffix}")
    flight = flightlab.load(path)
    table = flight.table()
    assert flight.meta.controller == "bs-smc" and flight.meta.info["flightlab_seed"] == 2
    assert flight.meta.duration_s == pytest.approx(73.0)
    for col, k in (("x", 0), ("y", 1), ("z", 2), ("vz", 5), ("p", 9)):
        np.testing.assert_array_equal(table[col].to_numpy(), result.seen[:, k])
    np.testing.assert_allclose(table[["roll", "pitch", "yaw"]].to_numpy(), result.seen[:, 6:9], atol=1e-6)
    for col, k in (("x_ref", 0), ("z_ref", 2), ("vx_ref", 3), ("az_ref", 8)):
        np.testing.assert_array_equal(table[col].to_numpy(), result.reference[:, k])
    np.testing.assert_allclose(table["x_true"].to_numpy()[::2], result.true[::2, 0], atol=1e-5)
    assert np.nanmax(np.abs(table["pwm_1"] - flight.streams["pwm"]["pwm_1"].to_numpy())) == 0


def _readme_regeneration_command() -> list[str]:
    """The command the README gives for regenerating sample_logs/, as arguments."""
    text = (REPO / "README.md").read_text()
    block = text[text.index("Regenerate them exactly with"):].split("```")[1]
    command = block.strip().split()
    assert command[0] == "flightlab" and command[-2:] == ["--out", "sample_logs"]
    return command[1:-1]


def test_sample_logs_regenerate_exactly_with_the_readme_command(tmp_path):
    committed = sorted((REPO / "sample_logs").glob("*.ulg.gz"))
    assert len(committed) == 20
    result = CliRunner().invoke(app, _readme_regeneration_command() + [str(tmp_path)])
    assert result.exit_code == 0, result.output
    for original in committed:
        fresh = tmp_path / original.name
        assert hashlib.sha256(gzip.decompress(fresh.read_bytes())).digest() == \
            hashlib.sha256(gzip.decompress(original.read_bytes())).digest(), original.name
    assert sum(p.stat().st_size for p in committed) < 30e6


def test_the_reference_holds_the_standing_point_then_blends_into_the_mission():
    from flightlab.mission import TAKEOFF_BLEND_S, TAKEOFF_HOLD_S, get_mission, takeoff_end, with_takeoff

    plan = get_mission("paper-smooth")
    t = np.arange(7301) / 100.0
    mission = plan.reference(t)
    refs = with_takeoff(plan, mission, t, (0.4, -1.2))
    end = takeoff_end(plan)
    assert end == TAKEOFF_HOLD_S + TAKEOFF_BLEND_S == 6.0 and takeoff_end(STEP) == 0.0
    hold = t < TAKEOFF_HOLD_S
    np.testing.assert_array_equal(refs[hold, :2], np.tile([0.4, -1.2], (hold.sum(), 1)))
    np.testing.assert_array_equal(refs[hold, 3:5], 0.0)
    np.testing.assert_array_equal(refs[:, 2], mission[:, 2])            # the altitude is the mission's
    np.testing.assert_allclose(refs[t >= end], mission[t >= end], atol=1e-12)
    for axis in range(2):   # velocity and acceleration are the position's derivatives through the blend
        np.testing.assert_allclose(np.gradient(refs[:, axis], t)[1:-1], refs[1:-1, 3 + axis], atol=2e-4)
        np.testing.assert_allclose(np.gradient(refs[:, 3 + axis], t)[1:-1], refs[1:-1, 6 + axis], atol=1e-2)


@pytest.mark.parametrize("controller", ["bs-smc", "pd"])
def test_take_off_climbs_level_and_the_log_says_so(controller, tmp_path):
    """Climbing above the standing point keeps the first second within PX4's 12 deg (seeds 0-2;
    tracking x = y = 0 from the ground tilts these runs by 24-38 deg in their first 0.5 s)."""
    from flightlab.io import load

    for seed in (0, 1, 2):
        result = simulate(controller, seed=seed, campaign="paper-outdoor")
        first = result.t <= 1.0
        assert np.degrees(np.abs(result.true[first, 6:8]).max()) < 12.0
    path = write_sim_ulog(result, tmp_path / "run.ulg")
    modes = [(m.name, m.start, m.end) for m in load(path).meta.modes]
    assert modes == [("AUTO_TAKEOFF", 0.0, 6.0), ("OFFBOARD", 6.0, 73.0)]
