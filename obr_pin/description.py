"""The robot description: the xacro file, its documented arguments, and its expansion to URDF.

The xacro file ``urdf/obr.urdf.xacro`` is the single source of every geometric and inertial
default. Each ``<xacro:arg>`` there is preceded by one comment of the form
``name [unit]: what it is; provenance``; :func:`argument_specs` reads those comments so that the
documentation a user sees (``obr_pin.description.describe()``) cannot drift from the file.
"""

from __future__ import annotations

import difflib
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache, lru_cache
from pathlib import Path

from obr_pin.errors import ParameterError

__all__ = ["ArgSpec", "argument_specs", "describe", "expand", "resolve_arguments", "xacro_path"]

_XACRO_NS = "{http://www.ros.org/wiki/xacro}"
_BUILDS = ("full", "front", "back")
_SIGNED = ("stage_x", "stage_y", "stage_z", "motor_plane_offset")  # positions that may be negative
#: Physical range of a parameter by unit (magnitude; positive units only above their lower end):
#: a bench robot's sizes, masses and torques, far outside which float64 models overflow or degenerate.
_RANGES: dict[str, tuple[float, float, str]] = {
    "m": (1e-6, 10.0, "between 1 um and 10 m"),
    "kg": (1e-9, 1e3, "between 1 ug and 1 t"),
    "kg m^2": (1e-15, 1e2, "between 1e-15 and 100 kg m^2"),
    "kg/m^3": (1e-3, 1e5, "between 1e-3 and 1e5 kg/m^3 (the densest solid is 2.3e4)"),
    "N m": (1e-9, 1e4, "between 1e-9 and 1e4 N m"),
    "rad": (0.0, 4 * math.pi, "within +-4 pi rad"),
    "-": (1e-6, 1e3, "between 1e-6 and 1000"),
}
_ANGLE_RANGES: tuple[tuple[str, float, float, str], ...] = (  # name, open interval [rad], why
    ("theta_g", 0.0, math.pi / 2, "the bracket leaves link 4 between along it and square to it"),
    ("gimbal_limit", 0.0, math.pi / 2, "a 2-axis gimbal locks at 90 deg"),
    ("needle_offset_x", -0.2, 0.2, "the mounting offset is a small assembly error (below 11 deg)"),
    ("needle_offset_y", -0.2, 0.2, "the mounting offset is a small assembly error (below 11 deg)"),
)


@dataclass(frozen=True)
class ArgSpec:
    """One xacro argument: its name, default, unit and documented provenance."""

    name: str
    default: str
    unit: str
    doc: str


def xacro_path() -> Path:
    """Path of ``obr.urdf.xacro`` (packaged copy first, then the source tree's ``urdf/``)."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "urdf" / "obr.urdf.xacro", here.parent / "urdf" / "obr.urdf.xacro"):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError("obr.urdf.xacro is neither packaged with obr_pin nor in ../urdf")


@cache
def argument_specs() -> dict[str, ArgSpec]:
    """The xacro arguments in file order, each with the comment that documents it.

    Raises:
        ParameterError: an argument has no documenting comment right above it.
    """
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    root = ET.parse(xacro_path(), parser=parser).getroot()
    specs: dict[str, ArgSpec] = {}
    last_comment: str | None = None
    for element in root:
        if element.tag is ET.Comment:
            last_comment = (element.text or "").strip()
            continue
        if element.tag == f"{_XACRO_NS}arg":
            name = element.attrib["name"]
            if last_comment is None or not last_comment.startswith(f"{name} ["):
                raise ParameterError(f"xacro argument {name!r} has no '{name} [unit]: ...' comment above it")
            unit = last_comment[len(name) + 2 : last_comment.index("]")]
            doc = last_comment[last_comment.index("]:") + 2 :].strip()
            specs[name] = ArgSpec(name, element.attrib["default"], unit, doc)
        last_comment = None
    return specs


def describe() -> str:
    """A table of every argument: name, default, unit and provenance (for notebooks and docs)."""
    rows = [f"{s.name:24s} {s.default:>22s} [{s.unit}]  {s.doc}" for s in argument_specs().values()]
    return "\n".join(rows)


def resolve_arguments(overrides: Mapping[str, object]) -> dict[str, str]:
    """Defaults of the xacro file updated by ``overrides``, validated, as xacro mappings.

    Args:
        overrides: argument name to value (SI units; ``build`` takes ``"full"``, ``"front"`` or
            ``"back"``).

    Raises:
        ParameterError: an unknown name (with the closest known names), a value that is not a
            finite number, a length or mass that is not positive, or a limit pair out of order.
    """
    specs = argument_specs()
    resolved = {name: spec.default for name, spec in specs.items()}
    for name, value in overrides.items():
        if name not in specs:
            close = difflib.get_close_matches(name, specs, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise ParameterError(f"unknown model parameter {name!r}{hint}", argument=str(name))
        if name == "build":
            if not isinstance(value, str) or value not in _BUILDS:
                raise ParameterError(f"build must be one of {_BUILDS}, not {value!r}")
            resolved[name] = str(value)
            continue
        if isinstance(value, bool):
            raise ParameterError(f"parameter {name!r} must be a number, not the boolean {value!r}")
        try:
            number = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ParameterError(f"parameter {name!r} must be a number, not {value!r}") from None
        if not math.isfinite(number):
            raise ParameterError(f"parameter {name!r} must be finite, not {number}")
        resolved[name] = repr(number)
    _check_physical(resolved, specs)
    return resolved


def _check_physical(resolved: Mapping[str, str], specs: Mapping[str, ArgSpec]) -> None:
    for name, spec in specs.items():
        if name == "build":
            continue
        value = float(resolved[name])
        positive = spec.unit in ("m", "kg", "kg m^2", "kg/m^3", "N m", "-") and name not in _SIGNED
        if positive and value <= 0.0:
            raise ParameterError(f"parameter {name!r} [{spec.unit}] must be positive, not {value}", argument=name)
        bottom, top, where = _RANGES.get(spec.unit, (0.0, math.inf, ""))
        magnitude = abs(value)
        if magnitude > top or (positive and magnitude < bottom):
            raise ParameterError(
                f"parameter {name!r} = {value} [{spec.unit}] is not physical: it must be {where}", argument=name
            )
    for low, high in [(f"theta{i}_min", f"theta{i}_max") for i in range(1, 6)] + [("opening_min", "opening_max")]:
        if float(resolved[low]) >= float(resolved[high]):
            raise ParameterError(f"{low} = {resolved[low]} rad must be below {high} = {resolved[high]} rad")
    if not (0.0 < float(resolved["opening_min"]) and float(resolved["opening_max"]) < math.pi):
        raise ParameterError("rhombus opening limits must lie strictly inside (0, pi): both ends are singular")
    if float(resolved["needle_inner_diameter"]) >= float(resolved["needle_outer_diameter"]):
        raise ParameterError("needle_inner_diameter must be smaller than needle_outer_diameter")
    for name, bottom, top, why in _ANGLE_RANGES:
        value = float(resolved[name])
        if not bottom < value < top:
            raise ParameterError(f"{name} = {value} rad must lie in ({bottom:.4g}, {top:.4g}) rad: {why}")
    theta_g = float(resolved["theta_g"])
    for stage, length, bracket in (("front", "l_f", "l_fg"), ("back", "l_b", "l_bg")):
        singular = math.atan2(
            float(resolved[bracket]) * math.sin(theta_g),
            float(resolved[length]) + float(resolved[bracket]) * math.cos(theta_g),
        )
        opening_min = float(resolved["opening_min"])
        if opening_min <= singular:
            raise ParameterError(
                f"opening_min = {math.degrees(opening_min):.2f} deg is at or below the {stage} rhombus's "
                f"end-effector singularity ({math.degrees(singular):.2f} deg, where its end-effector is farthest from "
                "the pivot): below it every end-effector point has a second, mirrored solution. Raise opening_min."
            )


def expand(arguments: Mapping[str, str]) -> str:
    """Expand the xacro file with fully resolved ``arguments`` to a URDF string.

    Expansions are remembered (the last 64 argument sets, keyed also by the file's modification
    time): a plant, a belief and a design model of the same parameters expand once a process
    (an expansion costs about a second of xacro's Python)."""
    path = xacro_path()
    return _expand(str(path), path.stat().st_mtime_ns, tuple(sorted((str(k), str(v)) for k, v in arguments.items())))


# chosen: a job's distinct models (plant, beliefs, design) are a handful; 64 URDFs of ~30 kB: ~2 MB
@lru_cache(maxsize=64)
def _expand(path: str, modified: int, arguments: tuple[tuple[str, str], ...]) -> str:
    import xacro  # imported here: it is slow to import and only needed to build a model

    del modified  # part of the cache key only
    document = xacro.process_file(path, mappings=dict(arguments))
    return str(document.toprettyxml(indent="  "))
