"""Controller step cost: compiled (numba) against the same code as plain Python.

Run:  python bench/bench_controllers.py
Goal: <= 2 us per BS+SMC step compiled; the 73 s, 100 Hz mission (7300 steps) in < 50 ms.
"""
from __future__ import annotations


import numpy as np
from timing import best_of

from flightlab.control.controllers import Controller, run_kernel

STEPS = 7300


def inputs(seed: int = 0):
    rng = np.random.default_rng(seed)
    states = rng.normal(0, [2, 2, 1, 1, 1, 0.5, 0.2, 0.2, 0.3, 0.5, 0.5, 0.2], (STEPS, 12))
    refs = np.zeros((STEPS, 12))
    refs[:, 2] = 5.0
    return states.astype(np.float32).astype(np.float64), refs




def main() -> None:
    states, refs = inputs()
    for name in ("tuned", "pd"):
        ctrl = Controller(name)
        outs = np.empty((STEPS, ctrl.width))
        compiled = best_of(lambda: run_kernel(ctrl.kernel_id, states, refs, ctrl.params, ctrl.memory, outs))
        py_kernel = ctrl.kernel.py_func

        def python_loop():
            for k in range(STEPS):
                py_kernel(states[k], refs[k], ctrl.params, ctrl.memory, outs[k])

        python = best_of(python_loop, rounds=1)
        print(f"{ctrl.name:7s} compiled {compiled / STEPS * 1e6:6.2f} us/step ({compiled * 1e3:5.1f} ms for "
              f"{STEPS} steps)  python {python / STEPS * 1e6:7.1f} us/step  speed-up {python / compiled:6.0f}x")


if __name__ == "__main__":
    main()
