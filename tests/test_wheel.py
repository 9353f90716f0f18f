"""A normal (not editable) install runs the main job: build the wheel, install it into
a fresh virtual environment, and run ``python -m controllers.demo`` there from an empty
directory, as a new user does after ``pip install .``.

The wheel is built from a copy of the checkout (so that the build leaves nothing in
the checkout). The fresh environment sees the dependencies of the environment running
the tests through a ``.pth`` file instead of downloading them again; a path added that
way is only appended to ``sys.path`` (its own ``.pth`` files, such as an editable
install's, are not run), and the test checks that ``swimmer_fmu`` and ``controllers``
are imported from the wheel's copy. The demo builds its FMU into the user cache
(``XDG_CACHE_HOME``, a temporary directory here).
"""

import os
import re
import shutil
import site
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_NOT_SOURCES = shutil.ignore_patterns(".git", "dist", "build", "*.egg-info", "__pycache__",
                                      "results", ".pytest_cache", "*.fmu", ".venv", "venv")


def _run(cmd, cwd, env, timeout):
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))}:\n{r.stdout[-3000:]}{r.stderr[-3000:]}"
    return r


def test_the_installed_wheel_runs_the_demo_from_an_empty_directory(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=_NOT_SOURCES)
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "wheels"),
          str(src)], tmp_path, env, 600)
    [wheel] = (tmp_path / "wheels").glob("chiral_swimmer-*.whl")

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path, env, 120)
    python = venv / ("Scripts" if os.name == "nt" else "bin") / "python"
    purelib = _run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                   tmp_path, env, 60).stdout.strip()
    purelib = Path(purelib)
    deps = site.getsitepackages() + ([site.getusersitepackages()] if site.ENABLE_USER_SITE else [])
    (purelib / "_test_dependencies.pth").write_text("\n".join(deps) + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
          "--no-index", "-q", str(wheel)], tmp_path, env, 300)

    empty = tmp_path / "empty"
    empty.mkdir()
    where = _run([str(python), "-c", "import swimmer_fmu, controllers; "
                  "print(swimmer_fmu.__file__); print(controllers.__file__)"], empty, env, 60)
    for line in where.stdout.split():
        assert Path(line).is_relative_to(purelib), where.stdout

    r = _run([str(python), "-m", "controllers.demo", "--quiet"], empty, env, 900)
    fmu = tmp_path / "cache" / "chiral-swimmer" / wheel.name.split("-")[1] / "ChiralSwimmer.fmu"
    assert f"building {fmu} (missing) with python -m swimmer_fmu.fmu build" in r.stdout
    assert re.search(r"^timing: demo [\d.]+ s \(\+ build [\d.]+ s\); ", r.stdout, re.M), r.stdout
    assert fmu.is_file()
    assert f"scenario {purelib / 'controllers' / 'scenarios' / 'default.json'}" in r.stdout
    assert "status: reached" in r.stdout, r.stdout
    assert sorted(p.name for p in empty.iterdir()) == ["results"]
    assert sorted(p.name for p in (empty / "results").iterdir()) == [
        "steering.png", "summary.json", "trajectory.csv"]
