"""The README's commands and its Python example stay true."""

import pathlib
import re
import warnings

import numpy as np
import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def _blocks(lang):
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), re.S)


def test_readme_opens_with_main_job_and_test_commands():
    shell = re.findall(r"```(?:sh|bash|shell|console)?\n(.*?)```", README.read_text(), re.S)
    main, tests = shell[0].strip(), shell[1].strip()
    assert "\n" not in main and "\n" not in tests
    assert "python -m controllers.demo" in main
    assert tests.endswith("python -m pytest")
    ci = (README.parent / ".ci" / "run").read_text()
    assert tests in ci


def test_readme_python_example_runs():
    code = _blocks("python")[0]
    ns = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exec(compile(code.replace("print(", "(lambda *a: None)("), "README", "exec"), ns)
    out, p, sim, state = ns["out"], ns["p"], ns["sim"], ns["state"]
    u_star = out.swimming_speed / p.speed_scale
    assert u_star < -0.2  # the default handedness swims toward -x for direction +1
    assert sim.time == state.time  # restored
    x, theta = sim.twist_profile()
    assert np.degrees(np.max(np.abs(theta))) > 170


def test_readme_fmu_variable_table_is_the_generated_one():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, str(README.parent / "build_fmu.py"), "--variables"],
                       capture_output=True, text=True, timeout=120, check=True)
    assert r.stdout.strip() in README.read_text()


def test_readme_fmu_example_runs(tmp_path, monkeypatch):
    import subprocess
    import sys

    subprocess.run([sys.executable, str(README.parent / "build_fmu.py"), "--out",
                    str(tmp_path / "dist" / "ChiralSwimmer.fmu")], check=True,
                   capture_output=True, timeout=300)
    code = _blocks("python")[1]
    assert "simulate_fmu" in code
    monkeypatch.chdir(tmp_path)
    ns = {}
    exec(compile(code.replace("print(", "(lambda *a: None)("), "README", "exec"), ns)
    speed = ns["res"]["period_speed"][-1]
    assert speed == pytest.approx(-7.9e-4, rel=0.02)
