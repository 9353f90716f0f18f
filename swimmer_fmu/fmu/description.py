"""The FMU's model description: units, bounds and exact starts from the variable tables,
the ModelStructure pythonfmu 0.7.0 does not write, and the README's variables table.

pythonfmu writes no units, no InitialUnknowns and no output dependencies, so
``fmpy validate`` would fail on its ``modelDescription.xml``; the binary never reads
that file, so it is completed here after pythonfmu has built the FMU.
"""

from __future__ import annotations

import math
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from ..params import VARIABLE
from ..slave import INPUTS, OUTPUTS, PARAMETERS

__all__ = ["UNITS", "fmi_unit", "variable_tables", "variables_markdown",
           "complete_model_description"]

#: SI base-unit exponents of the units used by the variables.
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


def fmi_unit(unit):
    """The FMI unit name of a unit as written in the variable tables ("" -> "1")."""
    return {"": "1", "Pa s": "Pa.s"}.get(unit, unit)


def variable_tables():
    """({Real name: FMI unit}, {Real name: exact start text}, {name: (min, max)})."""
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


def variables_markdown(parameters=True):
    """The FMU's variables as a Markdown table: inputs, outputs and, if ``parameters``,
    the parameters (the README's and docs/fmu.md's tables are this text)."""

    def fmt(value):
        return f"{value:.6g}" if isinstance(value, float) else str(value)

    rows = ["| name | causality | type | unit | start | description |",
            "| --- | --- | --- | --- | --- | --- |"]
    kind = {float: "Real", int: "Integer", str: "String"}
    for name, k, unit, start, text in INPUTS:
        rows.append(f"| `{name}` | input | {kind[k]} | {unit or '-'} | {fmt(start)} | {text} |")
    for name, unit, text in OUTPUTS:
        rows.append(f"| `{name}` | output | Real | {unit or '-'} | | {text} |")
    for v in PARAMETERS if parameters else ():
        unit = "-" if v.unit in ("", "1") else v.unit
        rows.append(f"| `{v.name}` | parameter | {kind[v.kind]} | {unit} | {fmt(v.default)} "
                    f"| {v.description} ({v.range_text}) |")
    return "\n".join(rows) + "\n"


def complete_model_description(xml_text, units, starts, bounds=None):
    """modelDescription.xml with units, ModelStructure and checks; (text, problems)."""
    root = ET.fromstring(xml_text)
    problems = _add_unit_definitions(root, units)
    variables = root.find("ModelVariables").findall("ScalarVariable")
    index = {}
    for i, sv in enumerate(variables, start=1):
        index[sv.get("name")] = i
        problems += _complete_variable(sv, units, starts, bounds)
    outputs = [sv.get("name") for sv in variables if sv.get("causality") == "output"]
    knowns = [sv.get("name") for sv in variables
              if sv.get("causality") in ("parameter", "input")]
    _write_model_structure(root.find("ModelStructure"), index, outputs, knowns)
    if not outputs:
        problems.append("the FMU has no outputs")
    if root.find("DefaultExperiment") is None:
        problems.append("no DefaultExperiment")
    text = parseString(ET.tostring(root, encoding="unicode")).toprettyxml(indent="  ")
    text = "\n".join(line for line in text.splitlines() if line.strip())
    return text.replace('<?xml version="1.0" ?>',
                        '<?xml version="1.0" encoding="UTF-8"?>', 1), problems


def _add_unit_definitions(root, units):
    """Replace UnitDefinitions by those of ``units``; the unknown units as problems."""
    problems = []
    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    defs = ET.Element("UnitDefinitions")
    for name in sorted(set(units.values())):
        if name not in UNITS:
            problems.append(f"unit {name!r} has no base-unit definition in "
                            "swimmer_fmu.fmu.description.UNITS")
            continue
        u = ET.SubElement(defs, "Unit", name=name)
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
    # UnitDefinitions go right after CoSimulation (FMI 2.0 schema order)
    children = list(root)
    pos = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
    root.insert(pos, defs)
    return problems


def _complete_variable(sv, units, starts, bounds):
    """Set the unit, exact start and bounds of one ScalarVariable; its problems."""
    problems = []
    name = sv.get("name")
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
    return problems


def _write_model_structure(structure, index, outputs, knowns):
    """Outputs (no dependencies) and InitialUnknowns (on every parameter and input)."""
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
