"""A bounded mutation campaign over ULog and MCAP seeds (bench/fuzz.py runs the long one).

Every case is a forked process with a limit of 10 s of CPU time (60 s of wall time) and of 1 GiB; it must end in
a clean load, a load with warnings or a one-line FlightlabError, with no silent wrong data.
The campaign always runs: 80 cases per reader here (500 take about 35 s on an idle two-core machine,
longer on a busy one: the case count is fixed, the time is not); bench/fuzz.py runs any number.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))
import fuzz  # noqa: E402

CASES_PER_READER = 80
REAL_SEEDS = {"ulog": ("sample_appended_multiple.ulg",),
              "mcap": ("talker.mcap", "foxglove_log.mcap", "wbag_0.mcap")}


@pytest.fixture(scope="module")
def seeds(tmp_path_factory) -> dict[str, list[fuzz.Seed]]:
    folder = tmp_path_factory.mktemp("seeds")
    out = {"ulog": [], "mcap": []}
    for seed in fuzz.simulated_seeds(folder):
        out[seed.reader].append(seed)
    real = fuzz.real_logs_dir()
    for reader, names in REAL_SEEDS.items():
        for name in names:
            path = real / reader / name
            if path.is_file():
                out[reader].append(fuzz.make_seed(name, reader, path.read_bytes(), folder))
    return out


def test_seeds_load_and_mutations_are_deterministic(seeds):
    for reader in ("ulog", "mcap"):
        sim = seeds[reader][0]
        assert sim.span_us is not None and sim.warnings == []
        assert (sim.span_us[1] - sim.span_us[0]) / 1e6 == pytest.approx(fuzz.SIM_SECONDS, abs=0.02)
        assert 0 < sim.data_start < len(sim.data) // 4
        for case in range(20):
            assert fuzz.mutate(sim, case) == fuzz.mutate(sim, case)
            assert fuzz.mutate(sim, case)[0] != sim.data


def test_half_the_cases_go_to_seeds_that_load_as_a_flight():
    flights = [fuzz.Seed(f"f{i}", "mcap", b"", 0, 0, span_us=(0, 1)) for i in range(2)]
    others = [fuzz.Seed(f"o{i}", "mcap", b"", 0, 0) for i in range(5)]
    order = fuzz.case_order(others[:3] + flights + others[3:])
    assert [s.name for s in order[:4]] == ["f0", "o0", "f1", "o1"] and len(order) == 10
    assert sum(s.span_us is not None for s in order) == 5 and {s.name for s in order} == {s.name for s in flights + others}
    assert fuzz.case_order(flights) == flights and fuzz.case_order(others) == others


@pytest.mark.parametrize("reader", ["ulog", "mcap"])
def test_mutation_campaign(seeds, reader):
    campaign = fuzz.run_campaign(seeds[reader], CASES_PER_READER, seconds=600.0,
                                 workers=max(2, os.cpu_count() or 2))
    assert len(campaign.results) == CASES_PER_READER, fuzz.report(campaign)
    assert campaign.failures() == [], fuzz.report(campaign)
    assert campaign.data_share() >= 0.5
    outcomes = campaign.distribution()[reader]
    assert outcomes["clean"] + outcomes["warnings"] > 0 and outcomes["error"] > 0


def test_a_case_that_spins_or_blocks_is_a_hang(seeds, monkeypatch):
    def spin(seed, case, folder):
        while True:
            pass

    def block(seed, case, folder):
        os.read(os.pipe()[0], 1)

    monkeypatch.setattr(fuzz, "TIMEOUT_S", 1)
    monkeypatch.setattr(fuzz, "WALL_TIMEOUT_S", 3.0)
    for stuck, detail in ((spin, "CPU time"), (block, "wall time")):
        monkeypatch.setattr(fuzz, "run_case", stuck)
        (result,) = fuzz.run_campaign(seeds["ulog"][:1], 1, seconds=60.0, workers=1).results
        assert result["outcome"] == "hang" and detail in result["detail"]
