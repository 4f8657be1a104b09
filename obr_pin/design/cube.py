"""The largest axis-aligned cube of reachable needle tips (thesis ch. III: "at least a 50 cm cube").

Reduction to the faces: a closed cube C lies in the workspace W when its surface does and W has no
cavity (no bounded unreachable pocket) inside C, because any unreachable point of C would then be
joined to the unreachable outside by a path that must cross the surface. The cavity condition is
checked on the coarse reachability grid (``CubeResult.cavities``); the surface is checked at every
point of a ``spacing`` grid on the six faces, edges included, with :func:`all_reachable`.

So a reported side is a lower bound, certified up to two samplings: the face grid (an unreachable
intrusion narrower than ``spacing`` between face samples would be missed) and the front-pose grid
of the reduced sweep (which only makes the cube smaller). :func:`front_step_study` measures the
second, the design report compares face spacings for the first.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from obr_pin.design.reachability import all_reachable, boundary_radii, reachable, sphere_directions
from obr_pin.design.workspace import largest_block, tip_cloud
from obr_pin.errors import InputError

__all__ = [
    "CubeResult",
    "FrontStepRow",
    "cube_fits",
    "cube_side_at",
    "cube_surface",
    "front_step_study",
    "largest_reachable_cube",
    "minimum_link_length",
]

FloatArray = npt.NDArray[np.float64]
logger = logging.getLogger(__name__)


def cube_surface(centre: npt.ArrayLike, side: float, spacing: float) -> FloatArray:
    """Points (M, 3) [m] on the six faces of an axis-aligned cube, at most ``spacing`` apart, edges
    and corners included."""
    if not (side >= 0.0 and spacing > 0.0):
        raise InputError(f"a cube needs side >= 0 and spacing > 0 [m], not {side}, {spacing}")
    count = max(2, int(np.ceil(side / spacing - 1e-9)) + 1)
    line = np.linspace(-side / 2, side / 2, count)
    u, v = (w.ravel() for w in np.meshgrid(line, line, indexing="ij"))
    faces = []
    for axis in range(3):
        others = [i for i in range(3) if i != axis]
        for sign in (-1.0, 1.0):
            face = np.empty((u.size, 3))
            face[:, axis] = sign * side / 2
            face[:, others[0]], face[:, others[1]] = u, v
            faces.append(face)
    return np.vstack(faces) + np.asarray(centre, dtype=float)


def cube_fits(
    robot: Any, centre: npt.ArrayLike, side: float, *, spacing: float, front_step: float = np.deg2rad(1.0)
) -> bool:
    """Whether every point of a ``spacing`` [m] grid on the faces of the cube (``centre`` (3,),
    ``side`` [m]) is a reachable tip at ``front_step`` [rad]; a 4 x coarser grid is tried first, as
    any unreachable surface point already rules the cube out."""
    if spacing * 4 < side and not all_reachable(robot, cube_surface(centre, side, 4 * spacing), front_step=front_step):
        return False
    return all_reachable(robot, cube_surface(centre, side, spacing), front_step=front_step)


def cube_side_at(
    robot: Any,
    centre: npt.ArrayLike,
    *,
    low: float,
    high: float,
    tolerance: float,
    spacing: float,
    front_step: float = np.deg2rad(1.0),
) -> float:
    """The largest side [m] in [``low``, ``high``] of a cube at ``centre`` that fits (:func:`cube_fits`),
    by bisection to ``tolerance`` [m]; 0.0 when not even ``low`` fits. Assumes that a cube fitting at
    a side fits at every smaller side (true without cavities: the cubes are nested)."""
    if not (0.0 <= low < high and tolerance > 0.0):
        raise InputError(f"cube_side_at needs 0 <= low < high and tolerance > 0, not {low}, {high}, {tolerance}")
    if not cube_fits(robot, centre, low, spacing=spacing, front_step=front_step):
        return 0.0
    if cube_fits(robot, centre, high, spacing=spacing, front_step=front_step):
        return high
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        low, high = (
            (middle, high)
            if cube_fits(robot, centre, middle, spacing=spacing, front_step=front_step)
            else (low, middle)
        )
    return low


@dataclass(frozen=True)
class CubeResult:
    """The largest axis-aligned cube of reachable needle tips found.

    Attributes:
        side: [m]; centre: (3,) [m, {B}].
        voxel: the coarse grid spacing [m]; grid_side: the coarse block's extent [m] (the grid points
            only, not the space between them).
        refined: whether ``side`` was refined; then every point of a ``spacing`` [m] grid on the
            cube's faces is reachable at ``front_step`` [rad] (a certified lower bound), and no cube
            ``tolerance`` [m] larger fits at the centre or at any of its 26 neighbours
            ``tolerance / 2`` away per axis (local optimality to ``tolerance``).
        cavities: unreachable pockets of the coarse grid enclosed by reachable points (0: the face
            check covers the volume, see the module docstring); checks: cube_fits calls made.
    """

    side: float
    centre: FloatArray
    voxel: float
    grid_side: float
    refined: bool
    tolerance: float
    spacing: float
    front_step: float
    cavities: int
    checks: int


_MOVES = [np.zeros(3)] + [np.array(m, dtype=float) for m in itertools.product((-1, 0, 1), repeat=3) if any(m)]


def largest_reachable_cube(
    robot: Any,
    *,
    voxel: float = 0.02,
    tolerance: float | None = None,
    spacing: float = 0.002,
    front_step: float = np.deg2rad(1.0),
) -> CubeResult:
    """The largest axis-aligned cube of reachable tips (thesis ch. III): a grid search, then refinement.

    1. Every point of a ``voxel`` grid over the tips' bounding box (from a 10 deg sweep) is tested
       with :func:`reachable`; :func:`largest_block` finds the largest block of reachable grid
       points, whose extent, (n - 1) voxels, and centre start the refinement.
    2. With ``tolerance`` [m]: the side is bisected at that centre (:func:`cube_side_at`), then a
       pattern search moves the centre by delta along the 26 axis and diagonal directions, accepting
       a move when a cube ``tolerance`` larger fits there, halving delta from voxel / 2 down to
       tolerance / 2. The result is a verified cube, locally largest to ``tolerance``.

    Progress is logged (``logging`` INFO) for the refinement, which takes a minute or two at 1 mm.
    """
    if not voxel > 0.0 or (tolerance is not None and not tolerance > 0.0):
        raise InputError(f"voxel and tolerance must be positive lengths [m], not {voxel}, {tolerance}")
    cloud = tip_cloud(robot, step=np.deg2rad(10.0))
    low, high = cloud.tip.min(axis=0) - voxel, cloud.tip.max(axis=0) + voxel
    axes = [np.arange(lo, hi + 1e-12, voxel) for lo, hi in zip(low, high, strict=True)]
    shape = tuple(len(axis) for axis in axes)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = reachable(robot, grid, front_step=front_step).reshape(shape)
    labels, count_labels = ndimage.label(~inside)
    border = np.unique(
        np.concatenate([labels[[0, -1]].ravel(), labels[:, [0, -1]].ravel(), labels[..., [0, -1]].ravel()])
    )
    cavities = int(count_labels - np.count_nonzero(border))
    if not inside.any():
        return CubeResult(0.0, np.full(3, np.nan), voxel, 0.0, False, voxel, voxel, front_step, cavities, 0)
    count, corner = largest_block(inside)
    grid_side = (count - 1) * voxel
    centre = np.array([axes[i][corner[i]] for i in range(3)]) + grid_side / 2
    if tolerance is None:
        return CubeResult(grid_side, centre, voxel, grid_side, False, voxel, voxel, front_step, cavities, 0)
    checks = 0

    def fits(where: FloatArray, side: float) -> bool:
        nonlocal checks
        checks += 1
        return cube_fits(robot, where, side, spacing=spacing, front_step=front_step)

    start = time.perf_counter()
    side = cube_side_at(
        robot,
        centre,
        low=max(grid_side - voxel, 0.0),
        high=grid_side + 2 * voxel,
        tolerance=tolerance,
        spacing=spacing,
        front_step=front_step,
    )
    logger.info("cube at the grid centre: %.1f mm (%.0f s)", side * 1e3, time.perf_counter() - start)
    delta = voxel / 2
    while delta >= tolerance / 2 - 1e-12:
        for move in _MOVES:
            if fits(centre + delta * move, side + tolerance):
                centre, side = centre + delta * move, side + tolerance
                logger.info(
                    "cube %.1f mm at %s mm (%.0f s)", side * 1e3, np.round(centre * 1e3, 1), time.perf_counter() - start
                )
                break
        else:
            delta /= 2
    return CubeResult(side, centre, voxel, grid_side, True, tolerance, spacing, front_step, cavities, checks)


@dataclass(frozen=True)
class FrontStepRow:
    """One front step of :func:`front_step_study`.

    Attributes:
        step: [rad]; side: the cube side at the fixed centre [m]; radii: (K,) boundary distances
        from the centre [m]; seconds: the row's wall time.
    """

    step: float
    side: float
    radii: FloatArray
    seconds: float


def front_step_study(
    robot: Any,
    centre: npt.ArrayLike,
    *,
    steps: Sequence[float],
    low: float,
    high: float,
    tolerance: float = 0.001,
    spacing: float = 0.002,
    directions: int = 48,
) -> list[FrontStepRow]:
    """The grid study of the reduced sweep: for each front step [rad], the cube side at ``centre``
    (bisected in [``low``, ``high``] to ``tolerance``, faces at ``spacing``) and the workspace
    boundary along ``directions`` rays from the centre (:func:`boundary_radii`, to 0.1 mm).

    The thesis stepped every axis by 1 deg (ch. III); here only theta1, theta2 are stepped, the
    back axes and the insertion being exact (:mod:`obr_pin.design.reachability`)."""
    if len(steps) == 0 or min(steps) <= 0.0:
        raise InputError(f"steps must be positive angles [rad], not {steps}")
    rays = sphere_directions(directions)
    rows = []
    for step in steps:
        start = time.perf_counter()
        side = cube_side_at(robot, centre, low=low, high=high, tolerance=tolerance, spacing=spacing, front_step=step)
        radii = boundary_radii(robot, centre, rays, front_step=step)
        rows.append(FrontStepRow(float(step), side, radii, time.perf_counter() - start))
        logger.info("front step %.2f deg: cube %.1f mm (%.0f s)", np.rad2deg(step), side * 1e3, rows[-1].seconds)
    return rows


def minimum_link_length(
    cube_side: float,
    *,
    low: float = 0.10,
    high: float = 0.30,
    tolerance: float = 0.005,
    voxel: float = 0.02,
    **overrides: float,
) -> float:
    """The shortest link (all four links of both stages, l_f = l_b) whose tip workspace holds an
    axis-aligned cube of ``cube_side`` [m], by bisection on the link length [m], as the thesis
    searched for its 200 mm links (ch. III).

    Each candidate builds the robot with ``overrides`` and runs :func:`largest_reachable_cube` on a
    ``voxel`` grid (no refinement), so the answer is good to about one voxel in cube side (and
    ``tolerance`` in length).

    Raises:
        UnreachableError: the cube does not fit even with ``high`` links (a cube deeper than the
            needle's length never fits: every tip lies within l_n of the front gimbal plane).
    """
    from obr_pin.errors import ParameterError, UnreachableError
    from obr_pin.robot import load

    def holds(length: float) -> bool:
        try:
            robot = load(l_f=length, l_b=length, **dict[str, Any](overrides))
        except ParameterError:  # e.g. opening_min at or below this geometry's end-effector singularity
            return False
        return largest_reachable_cube(robot, voxel=voxel).side >= cube_side

    if not holds(high):
        raise UnreachableError(f"no link length up to {high * 1e3:.0f} mm holds a {cube_side * 1e3:.0f} mm cube")
    if holds(low):
        return low
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if holds(middle) else (middle, high)
    return high
