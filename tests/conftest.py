"""Shared fixtures: the real third-party logs and a temporary working folder."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def real_logs_dir() -> Path:
    """Folder of real third-party logs: $FLIGHTLAB_REAL_LOGS or ../shared/real_logs."""
    env = os.environ.get("FLIGHTLAB_REAL_LOGS")
    return Path(env) if env else REPO.parent / "shared" / "real_logs"


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    """Every test gets a parse cache of its own, never the user's."""
    monkeypatch.setenv("FLIGHTLAB_CACHE", str(tmp_path_factory.mktemp("cache")))


@pytest.fixture(scope="session")
def real_logs() -> Path:
    folder = real_logs_dir()
    if not (folder / "ulog").is_dir():
        reason = f"real logs not found at {folder} (set FLIGHTLAB_REAL_LOGS)"
        if os.environ.get("CI") == "true":
            pytest.fail(reason)
        pytest.skip(reason)
    return folder


LONGEST_FIRST = ("test_report_install.py", "test_interrupts.py", "test_os_faults.py", "test_report_single.py",
                 "test_report_flightreview.py", "test_report.py", "test_dataset_commit.py", "test_scale.py",
                 "test_mcap_damage.py", "test_cli_contract.py", "test_remote_faults.py", "test_report_findings.py",
                 "test_concurrency.py", "test_replay_cache.py", "test_tune_protocol.py", "test_damage_cost.py",
                 "test_report_pages.py", "test_study.py", "test_fuzz.py")
"""The test files that take longest, longest first (measured with ``--durations``): the workers
take files in collection order, so these start first and the short ones fill in around them."""


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order
