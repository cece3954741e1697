"""The sample campaign: the conditions of sample_logs/ and of the bundled reference campaign.

``flightlab simulate`` takes these as its defaults; ``flightlab report`` without a SOURCE and
without ./sample_logs generates this campaign once into the cache
(:func:`flightlab.io.simruns.write_sample_campaign`). Plain data: the command line reads it
before any numerical code is loaded.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class SampleCampaign:
    """Conditions of a set of simulated runs, run i of every controller paired by seed.

    Attributes
    ----------
    campaign : str
        Campaign that draws each run's conditions (wind, gusts, battery, vehicle, sensors).
    estimator : str
        The onboard estimator whose state the controllers fly on.
    mission : str
        Reference trajectory.
    model : str
        Simulator model (``full``: 6-DOF).
    runs : int
        Runs per controller.
    seed : int
        Seed of run 0; run i uses seed + i.
    suffix : str
        Log file suffix (``.ulg.gz``: gzipped ULog).
    controllers : tuple of str
        The controllers flown: the paper's two (``flightlab simulate -c px4`` adds PX4's cascade).
    """

    campaign: str = "paper-calibrated"
    estimator: str = "ekf2"
    mission: str = "paper-smooth"
    model: str = "full"
    runs: int = 10
    seed: int = 0
    suffix: str = ".ulg.gz"
    controllers: tuple[str, ...] = ("bs-smc", "pd")

    def conditions(self) -> dict[str, str]:
        """Keyword arguments of :func:`flightlab.sim.runner.simulate` shared by every run."""
        return {k: v for k, v in asdict(self).items() if k in ("campaign", "estimator", "mission", "model")}


SAMPLE_CAMPAIGN = SampleCampaign()
"""The conditions of sample_logs/: the paper mission without its jumps, flown in the
``paper-calibrated`` campaign (paper-outdoor with the sensors calibrated from real flights) on the
joint ``ekf2`` filter's state, 10 paired runs per controller."""
