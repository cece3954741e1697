"""The onboard estimators by name, and one step function that runs whichever a memory belongs to.

Each estimator is a memory (a NamedTuple of arrays), a function that makes it at start-up and a
compiled step with the arguments of :func:`~flightlab.estimator.onboard.onboard_step`. The
simulator's loop calls :func:`estimator_step`; compiled, the estimator is chosen by the memory's
type when the loop compiles (one specialisation of the loop per estimator, cached like the rest),
in plain Python by the memory's class.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flightlab.estimator import ONBOARD_NAMES
from flightlab.estimator.ekf2 import Ekf2Memory, ekf2_initial_memory, ekf2_step
from flightlab.estimator.onboard import EstimatorMemory, initial_memory, onboard_step
from flightlab.estimator.params import EstimatorParams
from flightlab.jit import JIT_ENABLED


@dataclass(frozen=True)
class OnboardEstimator:
    """One onboard estimator.

    Attributes
    ----------
    name : str
        Its name on the command line (``--estimator``).
    memory : type
        Its memory's class.
    initial : callable
        ``initial(params, position_ned)`` -> its memory at start-up (EKF2's initial uncertainties).
    step : callable
        The compiled step (:func:`~flightlab.estimator.onboard.onboard_step`'s arguments).
    """

    name: str
    memory: type
    initial: Callable
    step: Callable


ONBOARD = {e.name: e for e in (
    OnboardEstimator("ekf", EstimatorMemory, initial_memory, onboard_step),   # Mahony + per-axis Kalman filter
    OnboardEstimator("ekf2", Ekf2Memory, ekf2_initial_memory, ekf2_step),     # the joint filter (docs/ekf2.md)
)}
"""The onboard estimators by name (:data:`flightlab.estimator.ONBOARD_NAMES`, in that order)."""
assert tuple(ONBOARD) == ONBOARD_NAMES

_STEPS = {e.memory: e.step for e in ONBOARD.values()}


def estimator_step(mem: EstimatorMemory | Ekf2Memory, prm: EstimatorParams, rate_meas: np.ndarray,
                   f_body: np.ndarray, psi_meas: float, baro_down: float, gps_new: bool, gps_pos: np.ndarray,
                   gps_vel: np.ndarray) -> None:
    """Advance the estimator ``mem`` belongs to by one period (the arguments of
    :func:`~flightlab.estimator.onboard.onboard_step`)."""
    _STEPS[type(mem)](mem, prm, rate_meas, f_body, psi_meas, baro_down, gps_new, gps_pos, gps_vel)


if JIT_ENABLED:
    from numba.extending import overload

    @overload(estimator_step, inline="always")
    def _typed_estimator_step(mem, prm, rate_meas, f_body, psi_meas, baro_down, gps_new, gps_pos, gps_vel):
        """The step of the estimator whose memory type ``mem`` is, chosen when the caller compiles."""
        step = _STEPS.get(getattr(mem, "instance_class", None))
        if step is None:
            from numba.core.errors import TypingError

            raise TypingError(f"estimator_step: {mem} is no onboard estimator's memory "
                              f"({', '.join(c.__name__ for c in _STEPS)})")

        def run(mem, prm, rate_meas, f_body, psi_meas, baro_down, gps_new, gps_pos, gps_vel):
            step(mem, prm, rate_meas, f_body, psi_meas, baro_down, gps_new, gps_pos, gps_vel)
        return run
