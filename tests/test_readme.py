"""The README and the docs pages stay true: the two commands, the variable table, and
every Python block, run as a user would run it (from a directory holding
``dist/ChiralSwimmer.fmu``)."""

import pathlib
import re
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README] + sorted((ROOT / "docs").glob("*.md"))


def _python_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), re.S)


def _readme_block(marker):
    found = [b for b in _python_blocks(README) if marker in b]
    assert len(found) == 1, f"one README Python block with {marker!r}, found {len(found)}"
    return found[0]


QUICK_START, FMU_EXAMPLE = "Swimmer(p)", "simulate_fmu"


def _run(code, name, workdir, fmu, monkeypatch):
    """Run a block as a script in ``workdir``, with the FMU where the docs say it is."""
    dist = workdir / "dist"
    dist.mkdir(exist_ok=True)
    shutil.copy(fmu, dist / "ChiralSwimmer.fmu")
    monkeypatch.chdir(workdir)
    ns = {"__name__": "__main__", "print": lambda *a, **k: None}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exec(compile(code, name, "exec"), ns)
    return ns


def test_readme_opens_with_main_job_and_test_commands():
    shell = re.findall(r"```(?:sh|bash|shell|console)?\n(.*?)```", README.read_text(), re.S)
    main, tests = shell[0].strip(), shell[1].strip()
    assert "\n" not in main and "\n" not in tests
    assert "python -m controllers.demo" in main
    assert tests.endswith("python -m pytest")
    ci = (ROOT / ".ci" / "run").read_text()
    assert tests in ci.splitlines()          # CI runs exactly the README's test command


def test_readme_python_example_runs(tmp_path, monkeypatch):
    ns = {"__name__": "__main__", "print": lambda *a, **k: None}
    monkeypatch.chdir(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exec(compile(_readme_block(QUICK_START), "README", "exec"), ns)
    out, p, sim, state = ns["out"], ns["p"], ns["sim"], ns["state"]
    u_star = out.swimming_speed / p.speed_scale
    assert u_star < -0.2  # the default handedness swims toward -x for direction +1
    assert sim.time == state.time  # restored
    x, theta = sim.twist_profile()
    assert np.degrees(np.max(np.abs(theta))) > 170


@pytest.mark.parametrize("which,page", [("io", README), ("all", ROOT / "docs" / "fmu.md")])
def test_fmu_variable_tables_are_the_generated_ones(which, page):
    """The README's inputs and outputs and docs/fmu.md's full table are the builder's."""
    r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--variables", which],
                       capture_output=True, text=True, timeout=120, check=True)
    assert r.stdout.count("\n") > 10
    assert r.stdout.strip() in page.read_text()


def test_readme_fmu_example_runs(tmp_path, monkeypatch, fmu):
    ns = _run(_readme_block(FMU_EXAMPLE), "README", tmp_path, fmu, monkeypatch)
    speed = ns["res"]["period_speed"][-1]
    assert speed == pytest.approx(-7.9e-4, rel=0.02)


def _other_blocks():
    """Every Python block of the README and docs/*.md that no test above runs."""
    cases = []
    for path in PAGES:
        for i, code in enumerate(_python_blocks(path)):
            if path == README and (QUICK_START in code or FMU_EXAMPLE in code):
                continue
            cases.append(pytest.param(path, code, id=f"{path.relative_to(ROOT)}[{i}]"))
    return cases


def test_every_page_with_python_is_covered():
    pages = {p.relative_to(ROOT).as_posix() for p in PAGES if _python_blocks(p)}
    assert {"README.md", "docs/controller.md", "docs/sweep.md"} <= pages


@pytest.mark.parametrize("path, code", _other_blocks())
def test_docs_python_block_runs(path, code, tmp_path, monkeypatch, fmu):
    _run(code, str(path.relative_to(ROOT)), tmp_path, fmu, monkeypatch)


def test_docs_links_point_at_files():
    """Relative links in the README and the docs lead to files of the repository."""
    for path in PAGES:
        for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", path.read_text()):
            if "://" in target:
                continue
            assert (path.parent / target).exists(), f"{path.name}: {target}"
