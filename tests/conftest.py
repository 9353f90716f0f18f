"""Fixtures shared by the test modules."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def fmu(tmp_path_factory):
    """The FMU built once per session by build_fmu.py, as a user builds it."""
    out = tmp_path_factory.mktemp("fmu") / "ChiralSwimmer.fmu"
    r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--out", str(out)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert f"built {out}" in r.stdout
    return out


@pytest.fixture
def forms(monkeypatch):
    """``forms(f)``: ``(f() with the compiled kernels, f() with the array forms)``,
    switched by ``SWIMMER_FMU_COMPILED`` (unset, then ``0``); it is unset afterwards."""
    from swimmer_fmu import _jit

    def both(f):
        monkeypatch.delenv(_jit.ENV, raising=False)
        got = f()
        monkeypatch.setenv(_jit.ENV, "0")
        want = f()
        monkeypatch.delenv(_jit.ENV)
        return got, want
    return both
