"""The controller registry: every consumer's view of a controller agrees with its entry."""
from __future__ import annotations

import numpy as np
import pytest

from flightlab.control.controllers import (KERNEL_MEMORY, KERNEL_PARAMETERS, KERNEL_STEPS, STATE_FIELDS,
                                          Controller, run_kernel)
from flightlab.control.gains import DEFAULT_GAINS, GAIN_SCHEMAS, load_gains
from flightlab.errors import ConfigError
from flightlab.paper import PAPER_CLAIM, PUBLISHED
from flightlab.registry import (CONTROLLERS, FALLBACK, NAMES, PX4_CASCADE, PX4_GAINS, SIMULATED, ControllerSpec,
                                KernelVector, LogParameters, controller, controller_for, ordered)
from flightlab.tune.space import FREE_PARAMETERS, start_values
from flightlab.vehicle import Vehicle


KERNELS = [controller(n) for n in SIMULATED]


@pytest.mark.parametrize("spec", KERNELS, ids=SIMULATED)
def test_an_entry_builds_its_controller(spec):
    ctrl = Controller.for_name(spec.name)
    assert isinstance(spec.parameters, KernelVector)
    assert ctrl.gains.name == spec.default_gains == DEFAULT_GAINS[spec.name]
    assert ctrl.kernel is KERNEL_STEPS[spec.kernel_id]
    assert ctrl.params.shape == (len(spec.parameters.layout),)
    assert np.isfinite(ctrl.params).all()
    assert ctrl.width == 4 + len(spec.signals) and ctrl.signal_names == spec.signals
    assert set(GAIN_SCHEMAS[spec.name]) - {"name", "controller", "description", "integral"} == set(spec.gain_sections)
    assert all(getattr(ctrl.gains, s) is not None for s in spec.gain_sections)
    assert len(start_values(ctrl.gains)) == len(FREE_PARAMETERS[spec.name]) == len(spec.free_gains)


@pytest.mark.parametrize("spec", KERNELS, ids=SIMULATED)
def test_the_compiled_loop_runs_the_kernel_of_the_entry_id(spec):
    rng = np.random.default_rng(7)
    states = rng.normal(0.0, 0.3, (5, len(STATE_FIELDS)))
    refs = np.zeros((5, 12))
    refs[:, 2] = 1.0
    params = KERNEL_PARAMETERS[spec.kernel_id](load_gains(spec.default_gains), Vehicle(), 0.01)
    width = 4 + len(spec.signals)
    looped, stepped = np.empty((5, width)), np.empty((5, width))
    run_kernel(spec.kernel_id, states, refs, params, KERNEL_MEMORY[spec.kernel_id](Vehicle()), looped)
    memory = KERNEL_MEMORY[spec.kernel_id](Vehicle())
    for k in range(5):
        KERNEL_STEPS[spec.kernel_id](states[k], refs[k], params, memory, stepped[k])
    assert np.array_equal(looped, stepped) and np.isfinite(looped).all()


def test_names_order_and_fallback():
    assert NAMES == tuple(c.name for c in CONTROLLERS) and FALLBACK == SIMULATED[0] == NAMES[0]
    assert SIMULATED == tuple(c.name for c in CONTROLLERS if isinstance(c.parameters, KernelVector))
    assert [controller_for(n) for n in SIMULATED] == list(SIMULATED)
    assert controller_for("outdoor-2") == controller_for(None) == FALLBACK
    assert ordered(["zeta", NAMES[-1], "alpha", NAMES[0]]) == [NAMES[0], NAMES[-1], "alpha", "zeta"]
    with pytest.raises(ConfigError, match="unknown controller 'lqr'"):
        controller("lqr")


def test_the_papers_groups_are_registry_controllers_in_display_order():
    assert set(PUBLISHED) <= set(NAMES)
    assert list(PAPER_CLAIM) == ordered(PAPER_CLAIM)


def test_a_controller_set_by_a_logs_parameters_is_replayed_not_simulated():
    only_replayed = ControllerSpec(name="firmware", parameters=LogParameters(("MC_*RATE_P",)), signals=(),
                                   gain_sections=(), default_gains=None, free_gains=(), phrase="the firmware")
    assert not only_replayed.simulated and only_replayed.kernel_id is None
    assert only_replayed.log_parameters is only_replayed.parameters
    for spec in CONTROLLERS:
        if not spec.simulated:
            assert controller_for(spec.name) == FALLBACK and spec.name not in GAIN_SCHEMAS
            with pytest.raises(ConfigError, match="replayed from a log's parameters, not simulated"):
                Controller.for_name(spec.name)


def test_px4_is_both_simulated_and_replayed_from_a_logs_parameters():
    spec = controller(PX4_CASCADE)
    assert spec.simulated and spec.kernel_id == 2 and isinstance(spec.parameters, KernelVector)
    assert isinstance(spec.log_parameters, LogParameters) and "MC_*RATE_P" in spec.log_parameters.layout
    assert set(PX4_GAINS) <= set(spec.parameters.layout)
    assert [c.name for c in CONTROLLERS if c.log_parameters is not None] == [PX4_CASCADE]
    assert controller_for(PX4_CASCADE) == PX4_CASCADE and PX4_CASCADE in GAIN_SCHEMAS
    tied = dict(spec.free_gains)
    assert tied["MC_ROLL_P"] == ("px4.MC_ROLL_P", "px4.MC_PITCH_P")
    assert tied["MC_ROLLRATE_P"] == ("px4.MC_ROLLRATE_P", "px4.MC_PITCHRATE_P")
