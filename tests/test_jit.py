"""The compiled-code cache lives in a folder named by the digest of flightlab's code (flightlab.jit)."""
from __future__ import annotations

import os
import subprocess
import sys

from flightlab import code_digest, jit

from conftest import REPO


def test_the_cache_folder_is_named_by_the_code_and_drops_other_versions(tmp_path, monkeypatch):
    monkeypatch.setattr(code_digest, "code_digest", lambda: "a" * 64)
    monkeypatch.setattr(jit, "__file__", str(tmp_path / "pkg" / "jit.py"))
    stale = tmp_path / "pkg" / "__pycache__" / "numba" / ("b" * 16)
    stale.mkdir(parents=True)
    (stale / "kernel.px4_rate-359.py311.nbi").write_bytes(b"compiled by other code")
    folder = jit.cache_folder()
    assert folder == tmp_path / "pkg" / "__pycache__" / "numba" / ("a" * 16) and folder.is_dir()
    assert not stale.exists()
    monkeypatch.setattr(code_digest, "code_digest", lambda: "c" * 64)   # the code changed
    assert jit.cache_folder().name == "c" * 16 and not folder.exists()


def test_a_package_folder_that_cannot_hold_it_falls_back_to_the_users_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(code_digest, "code_digest", lambda: "d" * 64)
    (tmp_path / "pkg").write_text("a file where the package folder would be")
    monkeypatch.setattr(jit, "__file__", str(tmp_path / "pkg" / "jit.py"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "home"))
    folder = jit.cache_folder()
    assert folder.name == "d" * 16 and folder.parent.parent == tmp_path / "home" / "flightlab-numba"
    other_install = folder.parent.parent / "another-install" / ("e" * 16)
    other_install.mkdir(parents=True)
    monkeypatch.setattr(code_digest, "code_digest", lambda: "f" * 64)
    assert jit.cache_folder().parent == folder.parent and other_install.is_dir()   # installs do not share


def _cache_path(env: dict[str, str]) -> str:
    """Where a fresh process caches a compiled flightlab function, and numba's setting after the import."""
    code = ("import flightlab.vehicle, numba; "
            "print(flightlab.vehicle.allocate._cache._cache_path); print(numba.config.CACHE_DIR)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env=env, cwd=REPO)
    return done.stdout.split("\n")[:2]


def test_a_process_compiles_into_the_folder_of_its_code_unless_the_user_chose_one(tmp_path):
    # the processes compile whatever this one does: a FLIGHTLAB_NO_JIT of the caller is not theirs
    env = {k: v for k, v in os.environ.items() if k not in (jit.CACHE_ENVIRON, "FLIGHTLAB_NO_JIT")}
    expected = REPO / "flightlab" / "__pycache__" / "numba" / code_digest.code_digest()[:16]
    path, setting = _cache_path(env)
    assert path.startswith(str(expected)) and setting == ""   # numba's own setting is left as it was
    path, setting = _cache_path({**env, jit.CACHE_ENVIRON: str(tmp_path)})
    assert path.startswith(str(tmp_path)) and setting == str(tmp_path)
