#!/usr/bin/env python
"""Build the ChiralSwimmer FMU (FMI 2.0 co-simulation) from the swimmer_fmu package.

    python build_fmu.py [--out dist/ChiralSwimmer.fmu]

What it does:

1. bundles the solver package (``swimmer_fmu``, no tests) into the FMU's resources
   under a version-specific name (``chiral_swimmer_v<version>``), so that the FMU
   runs its own copy and two FMUs of different versions can share one process;
2. builds the FMU with pythonfmu (the slave class is ``swimmer_fmu.slave.ChiralSwimmer``);
3. completes ``modelDescription.xml``, which pythonfmu 0.7.0 leaves incomplete:
   UnitDefinitions and a unit on every Real, descriptions, the DefaultExperiment,
   and the ModelStructure (Outputs with their dependencies, InitialUnknowns);
4. validates the FMU with ``fmpy.validation.validate_fmu`` and its own checks and
   refuses (exit 1, the problems listed, nothing left at ``--out``) if it would not
   validate; the FMU is written to a temporary file and renamed when it is valid.

The FMU needs, on the machine that runs it, a Python 3 with numpy and scipy
(see the README: "Running the FMU").
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

HERE = Path(__file__).resolve().parent
PACKAGE = HERE / "swimmer_fmu"
DEFAULT_OUT = HERE / "dist" / "ChiralSwimmer.fmu"

# SI base-unit exponents of the units used by the variables
UNITS = {
    "m": {"m": 1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "Pa.s": {"kg": 1, "m": -1, "s": -1},
    "A/m": {"A": 1, "m": -1},
    "T": {"kg": 1, "s": -2, "A": -1},
    "Hz": {"s": -1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "1": {},
}


# The FMU's entry module. pythonfmu 0.7.0's C wrapper (findClass) drops one reference
# to this module's namespace on every fmi2Instantiate that it never took (a Py_DECREF
# of the borrowed PyModule_GetDict): with nothing else holding the namespace, the
# second instantiation in a process crashes the host (segmentation fault, reproduced).
# The list below holds 2^18 references, enough for that many instantiations per
# process (2 MiB).
ENTRY_MODULE = '''"""ChiralSwimmer FMU entry module (written by build_fmu.py)."""
from {name}.slave import ChiralSwimmer  # noqa: F401

# keeps this namespace alive across pythonfmu 0.7.0's extra release per instantiation
_NAMESPACE_REFERENCES = [globals()] * (1 << 18)
'''


def fmi_unit(unit):
    """The FMI unit name of a unit as written in the variable tables ("" -> "1")."""
    return {"": "1", "Pa s": "Pa.s"}.get(unit, unit)


def variable_tables():
    """({Real name: FMI unit}, {Real name: exact start text}, {name: (min, max)})."""
    sys.path.insert(0, str(HERE))
    try:
        from swimmer_fmu.params import VARIABLE
        from swimmer_fmu.slave import INPUTS, OUTPUTS, PARAMETERS
    finally:
        sys.path.pop(0)
    units = {name: fmi_unit(unit) for name, kind, unit, _, _ in INPUTS if kind is float}
    units.update({name: fmi_unit(unit) for name, unit, _ in OUTPUTS})
    units.update({v.name: fmi_unit(v.unit) for v in PARAMETERS if v.kind is float})
    # pythonfmu writes starts with 16 digits, which does not round-trip every double
    starts = {name: repr(float(start)) for name, kind, _, start, _ in INPUTS if kind is float}
    starts.update({v.name: repr(float(v.default)) for v in PARAMETERS if v.kind is float})
    # FMI min/max are inclusive; an open bound of the table (e.g. poisson_ratio < 0.5) is
    # written as its limit, the description says whether it is included
    bounds = {}
    for v in PARAMETERS:
        if v.kind in (float, int):
            conv = float if v.kind is float else int
            lo = conv(v.lower) if math.isfinite(v.lower) else None
            hi = conv(v.upper) if math.isfinite(v.upper) else None
            bounds[v.name] = (lo, hi)
    bounds["field"] = (0.0, VARIABLE["field"].upper)
    bounds["direction"] = (-1, 1)
    return units, starts, bounds


def bundle_name():
    sys.path.insert(0, str(HERE))
    try:
        from swimmer_fmu import __version__
    finally:
        sys.path.pop(0)
    return "chiral_swimmer_v" + __version__.replace(".", "_").replace("-", "_")


def variables_markdown():
    """The FMU's variables as a Markdown table (the README's table is this text)."""
    sys.path.insert(0, str(HERE))
    try:
        from swimmer_fmu.slave import INPUTS, OUTPUTS, PARAMETERS
    finally:
        sys.path.pop(0)

    def fmt(value):
        return f"{value:.6g}" if isinstance(value, float) else str(value)

    rows = ["| name | causality | type | unit | start | description |",
            "| --- | --- | --- | --- | --- | --- |"]
    kind = {float: "Real", int: "Integer", str: "String"}
    for name, k, unit, start, text in INPUTS:
        rows.append(f"| `{name}` | input | {kind[k]} | {unit or '-'} | {fmt(start)} | {text} |")
    for name, unit, text in OUTPUTS:
        rows.append(f"| `{name}` | output | Real | {unit or '-'} | | {text} |")
    for v in PARAMETERS:
        unit = "-" if v.unit in ("", "1") else v.unit
        rows.append(f"| `{v.name}` | parameter | {kind[v.kind]} | {unit} | {fmt(v.default)} "
                    f"| {v.description} ({v.range_text}) |")
    return "\n".join(rows) + "\n"


def complete_model_description(xml_text, units, starts, bounds=None):
    """modelDescription.xml with units, ModelStructure and checks; (text, problems)."""
    root = ET.fromstring(xml_text)
    problems = []
    # UnitDefinitions go right after CoSimulation (FMI 2.0 schema order)
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    used = sorted(set(units.values()))
    defs = ET.Element("UnitDefinitions")
    for name in used:
        if name not in UNITS:
            problems.append(f"unit {name!r} has no base-unit definition in build_fmu.UNITS")
            continue
        u = ET.SubElement(defs, "Unit", name=name)
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
    children = list(root)
    pos = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
    root.insert(pos, defs)

    variables = root.find("ModelVariables").findall("ScalarVariable")
    index = {}
    for i, sv in enumerate(variables, start=1):
        name = sv.get("name")
        index[name] = i
        if not sv.get("description"):
            problems.append(f"variable {name} has no description")
        real = sv.find("Real")
        if real is not None:
            if name not in units:
                problems.append(f"Real variable {name} has no unit in the variable tables")
            else:
                real.set("unit", units[name])
            if name in starts:
                real.set("start", starts[name])
        typed = real if real is not None else sv.find("Integer")
        if typed is not None and bounds and name in bounds:
            lo, hi = bounds[name]
            if lo is not None:
                typed.set("min", repr(lo))
            if hi is not None:
                typed.set("max", repr(hi))

    outputs = [sv.get("name") for sv in variables if sv.get("causality") == "output"]
    knowns = [sv.get("name") for sv in variables
              if sv.get("causality") in ("parameter", "input")]
    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    out_node = ET.SubElement(structure, "Outputs")
    for name in outputs:
        # co-simulation without direct feedthrough: an output at a communication point
        # depends on the state only; the inputs set there act over the next step
        ET.SubElement(out_node, "Unknown", index=str(index[name]), dependencies="")
    init_node = ET.SubElement(structure, "InitialUnknowns")
    for name in outputs:
        ET.SubElement(init_node, "Unknown", index=str(index[name]),
                      dependencies=" ".join(str(index[k]) for k in knowns))
    if not outputs:
        problems.append("the FMU has no outputs")
    if root.find("DefaultExperiment") is None:
        problems.append("no DefaultExperiment")
    text = parseString(ET.tostring(root, encoding="unicode")).toprettyxml(indent="  ")
    text = "\n".join(line for line in text.splitlines() if line.strip())
    return text.replace('<?xml version="1.0" ?>',
                        '<?xml version="1.0" encoding="UTF-8"?>', 1), problems


def build(out):
    """Build and validate the FMU at ``out``; returns (path, problems)."""
    from pythonfmu import FmuBuilder

    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    name = bundle_name()
    units, starts, bounds = variable_tables()
    with tempfile.TemporaryDirectory(prefix="chiral_swimmer_build_") as tmp:
        tmp = Path(tmp)
        bundle = tmp / "src" / name
        shutil.copytree(PACKAGE, bundle, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        script = tmp / "src" / f"{name}_fmu.py"
        script.write_text(ENTRY_MODULE.format(name=name))
        raw = FmuBuilder.build_FMU(script, dest=tmp / "raw.fmu", project_files=[bundle],
                                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        for mod in [m for m in sys.modules if m == name or m.startswith(name + ".")
                    or m == script.stem]:
            del sys.modules[mod]
        staged = out.with_name(f".{out.name}.{os.getpid()}.tmp")
        with zipfile.ZipFile(raw) as zin, \
                zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "modelDescription.xml":
                    text, problems = complete_model_description(data.decode("utf-8"), units,
                                                                starts, bounds)
                    data = text.encode("utf-8")
                zout.writestr(item.filename, data)
    from fmpy.validation import validate_fmu

    problems = list(problems) + [str(p) for p in validate_fmu(str(staged))]
    if problems:
        staged.unlink()
        return out, problems
    os.replace(staged, out)
    return out, []


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="python build_fmu.py",
        description="Build dist/ChiralSwimmer.fmu (FMI 2.0 co-simulation) from the swimmer_fmu "
                    "package: bundle the solver, build with pythonfmu, complete and validate "
                    "modelDescription.xml. Refuses (exit 1, problems listed, nothing written) "
                    "if the FMU would not validate.")
    parser.add_argument("--out", default=str(DEFAULT_OUT), metavar="PATH",
                        help=f"where to write the FMU (path ending in .fmu; default "
                             f"{DEFAULT_OUT.relative_to(HERE)})")
    parser.add_argument("--variables", action="store_true",
                        help="print the FMU's variables as a Markdown table and exit (builds "
                             "nothing)")
    args = parser.parse_args(argv)
    if args.variables:
        sys.stdout.write(variables_markdown())
        return 0
    if not args.out.endswith(".fmu"):
        parser.error(f"argument --out: the FMU file name must end in .fmu, got {args.out!r}")
    t0 = time.perf_counter()
    path, problems = build(args.out)
    if problems:
        print(f"build_fmu: refused, the FMU would not validate ({len(problems)} problems):",
              file=sys.stderr)
        for p in problems:
            print(f"  - {p}", file=sys.stderr)
        return 1
    from fmpy import read_model_description

    md = read_model_description(str(path))
    kinds = {}
    for v in md.modelVariables:
        kinds[v.causality] = kinds.get(v.causality, 0) + 1
    with zipfile.ZipFile(path) as z:
        platforms = sorted({n.split("/")[1] for n in z.namelist()
                            if n.startswith("binaries/") and n.count("/") >= 2})
    print(f"built {path} ({path.stat().st_size / 1024:.0f} KiB) in "
          f"{time.perf_counter() - t0:.1f} s")
    print(f"  model {md.modelName} {md.version or ''}, FMI {md.fmiVersion} co-simulation, "
          f"binaries for {', '.join(platforms)}")
    print(f"  variables: {kinds.get('input', 0)} inputs, {kinds.get('output', 0)} outputs, "
          f"{kinds.get('parameter', 0)} parameters; validated with fmpy (no problems)")
    de = md.defaultExperiment
    print(f"  default experiment: {de.startTime} to {de.stopTime} s, step {de.stepSize} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
