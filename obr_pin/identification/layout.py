"""The marker layout the calibration is planned for, and why the default one cannot reach its aims.

Every marker sits on its body within a placement error (~0.2 mm per coordinate) and is seen with
a static centroid bias (~0.1 mm): about 0.22 mm per coordinate that no capture length averages
away. What a layout can resolve is therefore set by how many markers it has and how far apart
they are, not by the capture length:

* a rigid registration of a base turns by about ``0.22 mm / sqrt(sum r^2)`` about each axis (r
  the markers' distances from that axis). The default six base markers (200 x 120 mm, 20 mm off
  the plane) give 1.4 mrad (0.08 deg) about the in-plane axes: a stage transform good to about
  0.12 deg, twice the 0.05 deg aim; and since the frame {B} is *defined* by the back base, its
  rotation about the axis-3 axis (which no motion reveals: it is the axis-3 zero) turns every tip
  by 1.4 mrad x 0.49 m = 0.7 mm;
* a link angle from markers on that link is off by ``0.22 mm / sqrt(sum rho^2)``: 1.2 mrad
  (0.07 deg) for the default two markers at 60 and 170 mm, 0.25 mm at the front gimbal.

:data:`CALIBRATION_LAYOUT` answers both, and is sized for the needle tip rather than for each
estimate alone: every marker's 0.22 mm enters the tip through several estimates at once (the stage
transform, the axis-3 zero, the link angles, the needle offset), so a layout that meets each
estimate's own aim can still leave the tip at 0.2-0.3 mm. Each base carries a calibration lattice
of 64 markers (4 x 4 x 4 on a 600 x 600 x 240 mm frame of rods: 0.03 mm per coordinate and
0.09-0.11 mrad about each axis per base); each rhombus link, driven and passive, carries six
markers spread along it on alternating faces (0.7 mrad each from placement alone), so that the links
3 and 4 of a rhombus, which translate on 200 mm circles as the opposite axis turns, give the driven
angles without the markers' placement (the fit in :mod:`obr_pin.identification.gear_ratio` uses
that); the back plate a calibration plate of twelve out to 150 mm (0.45 mrad about axis 3, whose
zero no motion reveals), the syringe eight, the needle hub four and the needle tip one (a calibration
cap), for the needle mounting offset (:mod:`obr_pin.identification.needle_offset`). Offsets are in
each body's frame [m]. The estimators take any layout the recordings carry; this one is what the
aims are met with (``tests/identification/test_chain.py`` grades it on several seeds, and
``examples/calibration_monte_carlo.py`` over many).
"""

from __future__ import annotations

import itertools

from obr_pin.experiment import MarkerSpec

__all__ = ["CALIBRATION_LAYOUT", "base_fixture"]


def base_fixture(frame: str, *, depth: tuple[float, float]) -> tuple[MarkerSpec, ...]:
    """64 markers on a calibration lattice bolted to a base: 4 across (x = +-0.1, +-0.3 m), 4 high
    (y = -0.4 .. +0.2 m: around the hanging rhombus) and 4 deep (z from ``depth[0]`` to ``depth[1]``
    [m], in the base's frame)."""
    near, far = depth
    deep = tuple(near + (far - near) * k / 3.0 for k in range(4))
    points = itertools.product((-0.3, -0.1, 0.1, 0.3), (-0.4, -0.2, 0.0, 0.2), deep)
    return tuple(MarkerSpec(f"{frame}_cage_{k + 1}", frame, (x, y, z)) for k, (x, y, z) in enumerate(points))


def _on(frame: str, points: tuple[tuple[float, float, float], ...]) -> tuple[MarkerSpec, ...]:
    return tuple(MarkerSpec(f"{frame}_cal_{k + 1}", frame, p) for k, p in enumerate(points))


def _along(start: float, stop: float) -> tuple[tuple[float, float, float], ...]:
    """Six points along a link's x axis from ``start`` to ``stop`` [m], 12 mm off alternate faces."""
    return tuple((start + (stop - start) * k / 5.0, 0.0, 0.012 if k % 2 == 0 else -0.012) for k in range(6))


#: Driven links (pivot at the origin, 200 mm along x): 40 to 190 mm out.
_DRIVEN = _along(0.04, 0.19)
#: Passive links (from the driven link's tip, 200 mm along x to the distal vertex): 30 to 170 mm.
_PASSIVE = _along(0.03, 0.17)
#: The back plate's calibration plate (axis 3 turns it about its z axis): two squares and a cross.
_PLATE = tuple((sx * r, sy * r, -0.012) for r in (0.06, 0.12) for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)) + (
    (0.15, 0.0, -0.012),
    (-0.15, 0.0, -0.012),
    (0.0, 0.15, -0.012),
    (0.0, -0.15, -0.012),
)
#: The syringe: four about its axis at each of two heights.
_SYRINGE = tuple((x, y, z) for z in (0.02, 0.10) for x, y in ((0.03, 0.0), (-0.03, 0.0), (0.0, 0.03), (0.0, -0.03)))
#: The needle hub's four, then the calibration cap on the tip.
_NEEDLE = ((0.025, 0.0, 0.0), (-0.025, 0.0, 0.0), (0.0, 0.025, 0.0), (0.0, -0.025, 0.0), (0.0, 0.0, 0.2))

#: The planned calibration layout (see the module docstring): the back lattice behind the back stage
#: (z = -0.06 .. -0.30 m in {B}), the front lattice in front of the front stage (z = +0.06 .. +0.30 m in {F}).
CALIBRATION_LAYOUT: tuple[MarkerSpec, ...] = (
    *base_fixture("back_base", depth=(-0.06, -0.30)),
    *base_fixture("front_base", depth=(0.06, 0.30)),
    *_on("front_link1", _DRIVEN),
    *_on("front_link2", _DRIVEN),
    *_on("front_link3", _PASSIVE),
    *_on("front_link4", _PASSIVE),
    *_on("back_plate", _PLATE),
    *_on("back_link1", _DRIVEN),
    *_on("back_link2", _DRIVEN),
    *_on("back_link3", _PASSIVE),
    *_on("back_link4", _PASSIVE),
    *_on("syringe", _SYRINGE),
    *_on("needle", _NEEDLE),
)
