"""The package's public API."""
from __future__ import annotations


def test_public_api_is_lazy():
    import subprocess
    import sys

    code = ("import sys, flightlab; assert 'numba' not in sys.modules and 'matplotlib' not in sys.modules; "
            "assert callable(flightlab.simulate) and callable(flightlab.report) and callable(flightlab.analyse)")
    subprocess.run([sys.executable, "-c", code], check=True)
