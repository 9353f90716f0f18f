"""The FMU outside Python hosts: a plain C host and Ecos (in process and through its
proxyfmu child process), each with a clean environment (no LD_PRELOAD, no PYTHONPATH,
no VIRTUAL_ENV), compared with fmpy. docs/fmu.md, "Where it runs", describes what these
tests rely on."""

import ctypes
import importlib
import importlib.metadata
import json
import os
import shutil
import stat
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"nx": 8, "ny": 1, "steps_per_period": 8}
OUTPUTS = ["position.x", "position.y", "position.z", "velocity.x", "velocity.y", "velocity.z",
           "period_speed", "theta_max", "phase_lag", "equilibrium_residual"]
# the shell's own fallback search path: what a host started with no PATH at all gets
BARE_PATH = os.defpath.lstrip(":")
LINUX = sys.platform.startswith("linux")
SHARED = bool(sysconfig.get_config_var("Py_ENABLE_SHARED"))
needs_linux_shared = pytest.mark.skipif(
    not (LINUX and SHARED), reason="the FMU links libpython on Linux with a shared libpython")


@pytest.fixture(scope="module")
def md(fmu):
    return read_model_description(str(fmu))


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory):
    return Path(extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp("fmu_hosts_x"))))


@pytest.fixture(scope="module")
def reversal(fmu):
    """fmpy's run of the reversal scenario (8 steps of 2.5 ms, direction -1 and field
    0.05 T from t = 10 ms): the outputs after each step, shape (8, len(OUTPUTS))."""
    sig = np.array([(0.0, 0.1, 1), (0.01, 0.1, 1), (0.01, 0.05, -1), (0.02, 0.05, -1)],
                   dtype=[("time", float), ("field", float), ("direction", np.int32)])
    res = simulate_fmu(str(fmu), start_values=SMALL, stop_time=0.02, step_size=0.0025,
                       output_interval=0.0025, input=sig, output=OUTPUTS)
    return np.column_stack([res[n] for n in OUTPUTS])[1:]


def _relative_error(got, want):
    """Largest error per output, relative to the output's largest magnitude."""
    scale = np.abs(want).max(axis=0)
    scale[scale == 0] = 1.0
    return np.abs(np.asarray(got) - want).max(axis=0) / scale


def _patchelf(*args):
    from swimmer_fmu.fmu.build import patchelf

    tool = patchelf()
    assert tool, "patchelf is a dependency of the builder on Linux"
    return subprocess.run([tool, *args], capture_output=True, text=True, check=True).stdout


# ------------------------------------------------------------------ the binaries

@needs_linux_shared
def test_the_linux_binary_loads_the_build_interpreters_libpython_itself(unzipped):
    so = unzipped / "binaries" / "linux64" / "ChiralSwimmer.so"
    env = json.loads((unzipped / "resources" / "python_environment.json").read_text())
    lib = Path(env["libpython"])
    assert lib.is_file() and lib.samefile(Path(sysconfig.get_config_var("LIBDIR"))
                                          / sysconfig.get_config_var("INSTSONAME"))
    assert lib.name in _patchelf("--print-needed", str(so)).split()
    assert str(lib.parent) in _patchelf("--print-rpath", str(so)).strip().split(":")
    assert env["version"] == list(sys.version_info[:2])
    assert Path(env["prefix"]).samefile(sys.prefix)
    site_packages = Path(np.__file__).parents[1]
    assert any(Path(p).samefile(site_packages) for p in env["path"]), env["path"]


def test_a_build_without_patchelf_is_refused_naming_it(tmp_path, monkeypatch):
    """Where patchelf is missing the Linux binary would not load in C hosts: the build
    lists that as a problem (and then writes nothing, as for any problem)."""
    build = importlib.import_module("swimmer_fmu.fmu.build")

    monkeypatch.setattr(build, "patchelf", lambda: None)
    monkeypatch.setattr(build.sys, "platform", "linux")
    data, problems = build._link_libpython(b"\x7fELF", "/lib/libpython3.11.so.1.0", tmp_path)
    assert data == b"\x7fELF"
    assert len(problems) == 1 and "patchelf not found (pip install patchelf)" in problems[0]


def test_the_windows_binary_is_pythonfmus_own(unzipped):
    from importlib.metadata import distribution

    # the installed distribution's file, not whatever `import pythonfmu` finds: an FMU
    # instantiated in this process put its resources (with their own pythonfmu copy,
    # which has no binaries) first on sys.path
    dll = Path(distribution("pythonfmu").locate_file("pythonfmu/resources/binaries/win64"))
    [ours] = (unzipped / "binaries" / "win64").iterdir()
    [theirs] = dll.iterdir()
    assert ours.read_bytes() == theirs.read_bytes()


# ------------------------------------------------------------------ a plain C host

def _compile_c_host(tmp_path):
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("needs a C compiler")
    exe = tmp_path / "fmi2_host"
    subprocess.run([cc, "-O1", "-o", str(exe), str(ROOT / "tests" / "c_host" / "fmi2_host.c"),
                    "-ldl"], check=True, capture_output=True, timeout=120)
    return exe


def _run_c_host(exe, unzipped, md, cwd, env):
    """The C host from ``cwd`` with exactly ``env``, 8 steps of 2.5 ms with a reversal of
    direction after 4; leaves with _exit() after fmi2FreeInstance (FMI2_HOST_QUICK_EXIT:
    the exit-handler abort is tests/test_fmu.py's _EXIT_ABORT, not this test's subject)."""
    vr = {v.name: v.valueReference for v in md.modelVariables}
    so = unzipped / "binaries" / "linux64" / "ChiralSwimmer.so"
    names = ["position.x", "velocity.x", "theta_max"]
    cmd = [str(exe), str(so), (unzipped / "resources").as_uri(), md.guid, "0.0025", "8", "4",
           str(vr["direction"])]
    cmd += [str(vr[n]) for n in names] + ["-p"] + [f"{vr[k]}={v}" for k, v in SMALL.items()]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=cwd,
                       env=dict(env, FMI2_HOST_QUICK_EXIT="1"))
    return r, names


@needs_linux_shared
@pytest.mark.parametrize("env", [{}, {"PATH": BARE_PATH}], ids=["no-variables", "PATH-only"])
def test_a_c_host_with_a_clean_environment_runs_the_fmu_like_fmpy(unzipped, md, fmu, tmp_path,
                                                                  env):
    """No LD_PRELOAD, PYTHONPATH or VIRTUAL_ENV, from an empty directory. With PATH, the
    embedded interpreter may find another installation's python3 there (here
    /usr/bin/python3, whose standard library it then starts with): the FMU must still run
    on the build environment."""
    exe = _compile_c_host(tmp_path)
    empty = tmp_path / "empty"
    empty.mkdir()
    r, names = _run_c_host(exe, unzipped, md, empty, env)
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]
    got = np.array([[float(x) for x in line.split()] for line in r.stdout.splitlines()])
    sig = np.array([(0.0, 1), (0.01, 1), (0.01, -1), (0.02, -1)],
                   dtype=[("time", float), ("direction", np.int32)])
    res = simulate_fmu(str(fmu), start_values=SMALL, stop_time=0.02, step_size=0.0025,
                       output_interval=0.0025, input=sig, output=names)
    want = np.column_stack([res[n] for n in names])[1:]
    assert got.shape == (8, 4)
    np.testing.assert_allclose(got[:, 0], res["time"][1:], rtol=1e-12)
    assert _relative_error(got[:, 1:], want).max() <= 1e-9
    assert got[3, 2] * got[4, 2] < 0                 # velocity.x reversed
    assert "ChiralSwimmer 0.1" in r.stderr           # the FMU's log reached the host
    assert list(empty.iterdir()) == []


@needs_linux_shared
def test_a_host_running_another_python_version_is_refused_naming_both(unzipped, md, tmp_path):
    """The recorded version is what the entry module checks: an FMU whose record says
    Python 3.1 is refused by this interpreter at fmi2Instantiate, with the reason in the
    host's log."""
    other = tmp_path / "other"
    shutil.copytree(unzipped, other)
    record = other / "resources" / "python_environment.json"
    env = json.loads(record.read_text())
    record.write_text(json.dumps(dict(env, version=[3, 1])))
    r, _ = _run_c_host(_compile_c_host(tmp_path), other, md, tmp_path, {})
    assert r.returncode == 1 and "fmi2Instantiate failed" in r.stderr
    here = f"{sys.version_info[0]}.{sys.version_info[1]}"
    assert "built for Python 3.1 " in r.stderr and f"this host runs Python {here}" in r.stderr
    assert "rebuild the FMU" in r.stderr


# ------------------------------------------------------------------ Ecos

def _tbb():
    """libtbb.so.12 of the ``tbb`` wheel, which libecosc.so needs and ecospy does not
    declare (the wheel puts it in the environment's lib/, outside any search path)."""
    try:
        files = importlib.metadata.files("tbb") or []
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in files:
        if f.name == "libtbb.so.12":
            return Path(f.locate()).resolve()
    return None


def _ecospy():
    lib = _tbb()
    if lib is None:
        pytest.skip("Ecos needs the tbb wheel (pip install tbb)")
    ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
    return pytest.importorskip("ecospy")


# One Ecos run of the reversal scenario; prints the outputs after each step as JSON.
_ECOS_RUN = r"""
import ctypes, json, os, sys
tbb, uri, outputs = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
ctypes.CDLL(tbb, mode=ctypes.RTLD_GLOBAL)
from ecospy import EcosLib, EcosSimulation, EcosSimulationStructure
EcosLib.set_log_level("warn")
structure = EcosSimulationStructure()
structure.add_model("swimmer", uri)
structure.add_parameter_set("small", {"swimmer::nx": 8, "swimmer::ny": 1,
                                      "swimmer::steps_per_period": 8})
got = []
with EcosSimulation(structure=structure, step_size=0.0025) as sim:
    sim.init(parameter_set="small")
    for k in range(8):
        if k == 4:
            sim.set_integer("swimmer::direction", -1)
            sim.set_real("swimmer::field", 0.05)
        sim.step()
        got.append([sim.get_real("swimmer::" + n) for n in outputs])
    end = sim.get_time()
    sim.terminate()
print(json.dumps({"time": end, "outputs": got}))
sys.stdout.flush()
os._exit(0)
"""


def test_ecos_runs_the_fmu_in_process_with_a_reversal_like_fmpy(fmu, reversal):
    _ecospy()
    r = subprocess.run([sys.executable, "-c", _ECOS_RUN, str(_tbb()), str(fmu),
                        json.dumps(OUTPUTS)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.splitlines()[-1])
    assert got["time"] == pytest.approx(0.02, abs=1e-12)
    err = _relative_error(got["outputs"], reversal)
    assert err[:9].max() <= 1e-9, dict(zip(OUTPUTS, err))
    assert got["outputs"][3][3] * got["outputs"][4][3] < 0           # reversed


def _proxyfmu(tmp_path):
    """A directory holding an executable proxyfmu: ecospy 0.7.2's wheel installs the
    binary without its executable bit (Ecos then logs "sh: 1: proxyfmu: Permission
    denied"), so an executable copy is made when needed."""
    import ecospy

    src = Path(ecospy.__file__).parent / "binaries" / "proxyfmu"
    if not src.is_file():
        pytest.skip("ecospy has no proxyfmu binary for this platform")
    if os.access(src, os.X_OK):
        return src.parent
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    shutil.copy(src, bin_dir / "proxyfmu")
    (bin_dir / "proxyfmu").chmod(stat.S_IRWXU)
    return bin_dir


@needs_linux_shared
def test_ecos_runs_the_fmu_through_proxyfmu_with_a_clean_environment(fmu, reversal, tmp_path):
    """Ecos' out-of-process proxy (a C++ child process that loads the FMU): only PATH is
    set, for Ecos to find proxyfmu; no LD_PRELOAD, PYTHONPATH or VIRTUAL_ENV."""
    _ecospy()
    env = {"PATH": f"{_proxyfmu(tmp_path)}{os.pathsep}{BARE_PATH}"}
    uri = f"proxyfmu://localhost?file={fmu}"
    r = subprocess.run([sys.executable, "-c", _ECOS_RUN, str(_tbb()), uri, json.dumps(OUTPUTS)],
                       capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-1000:] + r.stderr[-3000:]
    got = json.loads(r.stdout.splitlines()[-1])
    err = _relative_error(got["outputs"], reversal)
    assert err[:9].max() <= 1e-9, dict(zip(OUTPUTS, err))
    assert got["outputs"][3][3] * got["outputs"][4][3] < 0           # reversed
