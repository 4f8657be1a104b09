"""Needle-tip reachability by closed-form IK, the reduced sweep (thesis ch. III, Fig. 2).

The workspace question reduces. With the tip x fixed, the five joints keep a 2-dimensional fibre,
parametrised by the front rhombus pose (theta1, theta2), that is by the front gimbal point p_f: p_f
fixes the needle direction d = (x - p_f) / |x - p_f|, the back gimbal point p_b = x - (l_s + l_n) d
(thesis eqs. 16-17), and the back joints theta3, theta4, theta5 in closed form (eqs. 18-23); the
insertion (the slide |p_f - p_b| - l_s) is continuous. So a sweep needs only the two front axes on a
grid, the back axes and the insertion are exact: "the reduced sweep at front step h" is the set of
tips reachable with (theta1, theta2) on the h grid. Every point it calls reachable comes with an
explicit admissible pose whose tip is checked by forward kinematics, so it is an inner approximation
of the true workspace, nested in h (the grids are nested) and converging as h -> 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from obr_pin.design._checks import angle_step, length, robot_of, tolerance
from obr_pin.design.workspace import admissible_tips
from obr_pin.errors import InputError
from obr_pin.limits import wrap_to_limits
from obr_pin.validation import count, flag, points

__all__ = [
    "MAX_MARCH_STEPS",
    "MAX_PAIRS",
    "all_reachable",
    "boundary_radii",
    "front_levels",
    "reachable",
    "sphere_directions",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
_MAX_HALVINGS = 64
_count, _tolerance = count, tolerance

COARSEST_FRONT_STEP = np.deg2rad(20.0)
"""The first level of the front-pose search [rad] (finer levels halve it down to the requested step)."""
MAX_PAIRS = 10**8
"""Most (point, front pose) pairs :func:`reachable` holds in memory at once (``pairs``)."""
MAX_MARCH_STEPS = 100_000
"""Most march steps :func:`boundary_radii` takes along a ray (max_radius / march)."""
MAX_DIRECTIONS = 1_000_000
"""Most directions :func:`sphere_directions` makes."""


def _rhombus_ik(
    x: FloatArray, y: FloatArray, length: float, bracket: float, theta_g: float
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Vectorised :func:`obr_pin.thesis.kinematics.rhombus_ik`: (theta_a, theta_b, reachable)."""
    k = bracket * np.sin(theta_g)
    m = length + bracket * np.cos(theta_g)
    # points too far for float64 give inf or NaN here, and a False ``ok`` (NaN compares False)
    with np.errstate(all="ignore"):
        a = 2 * m * x - 2 * k * y
        b = 2 * k * x + 2 * m * y
        c = (x**2 + y**2 + m**2 + k**2 - length**2) / np.hypot(a, b)
        ok = np.abs(c) <= 1.0
        theta_b = np.arctan2(c, -np.sqrt(np.clip(1 - c**2, 0.0, None))) - np.arctan2(a, b)
        n1 = x * np.cos(theta_b) + y * np.sin(theta_b) - m
        n2 = -x * np.sin(theta_b) + y * np.cos(theta_b) + k
        return np.arctan2(n2, n1) + theta_b, theta_b, ok


def _line_admissible(robot: Any, x: FloatArray, p_f: FloatArray, theta12: FloatArray) -> BoolArray:
    """For paired tips x (n, 3) and front gimbal points p_f (n, 3) with their (theta1, theta2):
    whether the needle line p_f -> x is a pose the robot can take with its tip at x (eqs. 18-23 for
    the back stage, then the forward map of :func:`admissible_tips` as the check)."""
    p = robot.params
    lower, upper = robot.theta_lower, robot.theta_upper
    # tips too far for float64 give inf or NaN here, and False masks (NaN compares False)
    with np.errstate(all="ignore"):
        span = x - p_f
        depth = np.linalg.norm(span, axis=1)
        normal = p.transform_front_to_back.rotation[:, 2]
        ok = (depth <= p.l_n) & (span @ normal > 0.0)
        direction = span / np.where(depth > 0.0, depth, 1.0)[:, None]
        p_b = x - (p.l_n + p.l_s) * direction
        radial = p_b[:, 1] ** 2 + p_b[:, 2] ** 2 - p.d_bg**2
        y_ee = -np.sqrt(np.clip(radial, 0.0, None))
        denominator = y_ee**2 + p.d_bg**2
        theta3 = np.arctan2(
            (-p_b[:, 1] * p.d_bg + p_b[:, 2] * y_ee) / denominator,
            (p_b[:, 1] * y_ee + p_b[:, 2] * p.d_bg) / denominator,
        )
        theta4, theta5, back_ok = _rhombus_ik(p_b[:, 0], y_ee, p.l_b, p.l_bg, p.theta_g)
        theta = wrap_to_limits(np.column_stack([theta12, theta3, theta4, theta5]), lower, upper)
    # a pose at a limit comes back from the IK a rounding error beyond it: allow 1e-9 rad (clipping
    # the joints), the forward check below still holds the tip to 1e-9 m
    ok &= back_ok & (radial >= 0.0) & robot.limits.actuated_mask(theta, slack=1e-9)
    admissible, tip, _ = admissible_tips(robot, np.clip(theta, lower, upper), slack=1e-9)
    return ok & admissible & np.all(np.abs(tip - x) < 1e-9, axis=1)


def front_levels(front_step: float) -> list[float]:
    """The nested front-pose grids the search visits, coarse to fine [rad]: ``front_step`` times
    2^k for k = K .. 0, the first at most 20 deg (each grid holds the coarser ones' poses).

    Raises:
        InputError: front_step outside [1e-4, pi] rad.
    """
    front_step = angle_step(front_step, "front_step")
    levels = [front_step]
    while levels[0] * 2 <= COARSEST_FRONT_STEP + 1e-12:
        levels.insert(0, levels[0] * 2)
    return levels


def _front_grid(robot: Any, step: float, *, skip_coarser: bool) -> tuple[FloatArray, FloatArray]:
    """(theta12 (n, 2) [rad], p_f (n, 3) [m, {B}]) of the front poses on the ``step`` grid within the
    limits and the rhombus opening; with ``skip_coarser``, without those of the 2 x step grid."""
    p = robot.params
    lower, upper = robot.theta_lower, robot.theta_upper
    counts = [int(np.floor((upper[i] - lower[i]) / step + 1e-9)) + 1 for i in range(2)]
    i, j = (v.ravel() for v in np.meshgrid(np.arange(counts[0]), np.arange(counts[1]), indexing="ij"))
    theta1, theta2 = np.minimum(lower[0] + step * i, upper[0]), np.minimum(lower[1] + step * j, upper[1])
    keep = robot.limits.openings_within(theta2 - theta1)
    if skip_coarser:
        keep &= (i % 2 == 1) | (j % 2 == 1)
    theta12 = np.column_stack([theta1[keep], theta2[keep]])
    g = p.theta_g
    front = np.stack(
        [
            p.l_f * (np.cos(theta12[:, 0]) + np.cos(theta12[:, 1])) + p.l_fg * np.cos(theta12[:, 1] - g),
            p.l_f * (np.sin(theta12[:, 0]) + np.sin(theta12[:, 1])) + p.l_fg * np.sin(theta12[:, 1] - g),
            np.full(len(theta12), p.d_fg),
        ],
        axis=1,
    )
    frame = p.transform_front_to_back
    return theta12, front @ frame.rotation.T + frame.translation


def _square(robot: Any, points: FloatArray) -> BoolArray:
    """Whether each point is reachable with the needle square to the front plane (one IK a point)."""
    p = robot.params
    lower, upper = robot.theta_lower, robot.theta_upper
    frame = p.transform_front_to_back
    normal = frame.rotation[:, 2]
    height = (points - frame.translation) @ normal - p.d_fg
    square = points - height[:, None] * normal
    in_front = (square - frame.translation) @ frame.rotation
    theta1, theta2, front_ok = _rhombus_ik(in_front[:, 0], in_front[:, 1], p.l_f, p.l_fg, p.theta_g)
    theta12 = wrap_to_limits(np.column_stack([theta1, theta2]), lower[:2], upper[:2])
    return front_ok & _line_admissible(robot, points, square, theta12)


class _FrontSearch:
    """The front poses of every level, built once per (robot, front_step)."""

    def __init__(self, robot: Any, front_step: float, pairs: int, *, adaptive: bool = True) -> None:
        self.robot = robot
        levels = front_levels(front_step) if adaptive else [front_step]
        self.grids = [_front_grid(robot, step, skip_coarser=k > 0) for k, step in enumerate(levels)]
        self.pairs = pairs

    def search(self, points: FloatArray) -> BoolArray:
        """Whether each point (M, 3) is reachable with some front pose of the levels."""
        p = self.robot.params
        normal = p.transform_front_to_back.rotation[:, 2]
        found = np.zeros(len(points), dtype=bool)
        pending = np.arange(len(points))
        for theta12, p_f in self.grids:
            per_chunk = max(1, self.pairs // max(1, len(p_f)))
            for start in range(0, pending.size, per_chunk):
                index = pending[start : start + per_chunk]
                span = points[index, None, :] - p_f[None, :, :]
                near = (np.einsum("ijk,ijk->ij", span, span) <= p.l_n**2) & (span @ normal > 0.0)
                rows, cols = np.nonzero(near)
                if rows.size == 0:
                    continue
                ok = _line_admissible(self.robot, points[index[rows]], p_f[cols], theta12[cols])
                found[index[rows[ok]]] = True
            pending = pending[~found[pending]]
            if pending.size == 0:
                break
        return found


def _as_points(value: npt.ArrayLike, name: str = "points") -> FloatArray:
    return points(value, name)


def _search_arguments(robot: Any, front_step: object, pairs: object) -> tuple[Any, float, int]:
    robot = robot_of(robot, "reachability", build="full")
    return robot, angle_step(front_step, "front_step"), count(pairs, "pairs", 1, MAX_PAIRS)


def reachable(
    robot: Any,
    points: npt.ArrayLike,
    *,
    front_step: float = np.deg2rad(1.0),
    adaptive: bool = True,
    pairs: int = 2_000_000,
) -> BoolArray:
    """Whether the needle tip can be put at each point (M, 3) [m, {B}], in some direction, by the
    reduced sweep at ``front_step`` [rad] (see the module docstring).

    First the needle square to the front plane is tried (one closed-form IK a point, eqs. 18-23),
    then the front poses on nested grids from 20 deg down to ``front_step``, only for the points not
    yet reached. ``True`` is exact (an admissible pose was found and checked); ``False`` means none
    on the grid, so reachable slivers finer than ``front_step`` can be missed. ``adaptive=False``
    is the plain reduced sweep: every pose of the ``front_step`` grid for every point, nothing else
    (a subset of the adaptive answer, for timing and cross-checks).
    ``pairs`` bounds the (point, front pose) pairs held in memory at once.

    Raises:
        InputError: not the full robot, points not finite of shape (M, 3), a front step outside
            [1e-4, pi] rad, pairs outside [1, MAX_PAIRS], adaptive not a bool.
    """
    robot, front_step, pairs = _search_arguments(robot, front_step, pairs)
    adaptive = flag(adaptive, "adaptive")
    points = _as_points(points)
    if not adaptive:
        return _FrontSearch(robot, front_step, pairs, adaptive=False).search(points)
    result = _square(robot, points)
    pending = np.flatnonzero(~result)
    if pending.size:
        result[pending] = _FrontSearch(robot, front_step, pairs).search(points[pending])
    return result


def all_reachable(
    robot: Any, points: npt.ArrayLike, *, front_step: float = np.deg2rad(1.0), pairs: int = 2_000_000
) -> bool:
    """Whether every point is reachable (:func:`reachable`), stopping at the first that is not:
    the points the square needle misses are searched in growing batches (16, 32, ... points).

    Raises:
        InputError: as :func:`reachable`.
    """
    robot, front_step, pairs = _search_arguments(robot, front_step, pairs)
    points = _as_points(points)
    pending = np.flatnonzero(~_square(robot, points))
    if pending.size == 0:
        return True
    pending = pending[np.random.default_rng(0).permutation(pending.size)]  # misses cluster: spread them
    search = _FrontSearch(robot, front_step, pairs)
    start, batch = 0, 16
    while start < pending.size:
        if not np.all(search.search(points[pending[start : start + batch]])):
            return False
        start, batch = start + batch, min(2 * batch, 4096)
    return True


def sphere_directions(count: int) -> FloatArray:
    """``count`` nearly uniform unit vectors (count, 3) on the sphere (a Fibonacci lattice).

    Raises:
        InputError: count not an integer in [1, MAX_DIRECTIONS].
    """
    total = _count(count, "count", 1, MAX_DIRECTIONS)
    k = np.arange(total) + 0.5
    count = total
    z = 1.0 - 2.0 * k / count
    azimuth = np.pi * (1.0 + np.sqrt(5.0)) * k
    r = np.sqrt(1.0 - z**2)
    return np.column_stack([r * np.cos(azimuth), r * np.sin(azimuth), z])


def boundary_radii(
    robot: Any,
    centre: npt.ArrayLike,
    directions: npt.ArrayLike,
    *,
    front_step: float = np.deg2rad(1.0),
    march: float = 0.005,
    tolerance: float = 1e-4,
    max_radius: float = 1.0,
) -> FloatArray:
    """Distance [m] from ``centre`` (3,) to the workspace boundary along each direction (K, 3).

    Marches out at ``march`` [m] to the first point that is not reachable (:func:`reachable` at
    ``front_step``), then bisects that last step to ``tolerance`` [m]. A gap in the workspace
    narrower than ``march`` along a ray can be stepped over; the same march gives comparable radii
    for different front steps. Bounds: at most :data:`MAX_MARCH_STEPS` march steps
    (max_radius / march), and a tolerance of at least 1e-12 of the march (so the bisection ends in
    at most 40 halvings), 1 nm at least.

    Returns:
        (K,) radii [m]; NaN on a ray that finds no boundary within ``max_radius`` (the only NaN).

    Raises:
        InputError: the centre itself is not reachable, a zero direction, or bad sizes or steps.
    """
    robot = robot_of(robot, "boundary_radii", build="full")
    origin = points(centre, "centre")
    if origin.shape[0] != 1:
        raise InputError(f"centre must be one point (3,), not {origin.shape[0]} points", argument="centre")
    origin = origin[0]
    rays = _as_points(directions, "directions")
    norms = np.linalg.norm(rays, axis=1)
    if not np.all(norms > 1e-12):
        raise InputError("directions must be non-zero vectors", argument="directions")
    rays = rays / norms[:, None]
    march = length(march, "march")
    max_radius = length(max_radius, "max_radius", low=march)
    if max_radius / march > MAX_MARCH_STEPS:
        raise InputError(
            f"max_radius / march = {max_radius / march:.3g} steps, more than {MAX_MARCH_STEPS}: use a coarser march",
            argument="march",
        )
    tolerance = _tolerance(tolerance, "tolerance", march)
    front_step = angle_step(front_step, "front_step")
    if not reachable(robot, origin, front_step=front_step)[0]:
        raise InputError(f"the centre {np.round(origin * 1e3, 1)} mm is not a reachable tip")
    inside = np.zeros(len(rays))  # the last radius found reachable
    outside = np.full(len(rays), np.inf)
    alive = np.arange(len(rays))
    radius = march
    while alive.size and radius <= max_radius + 1e-12:
        ok = reachable(robot, origin + radius * rays[alive], front_step=front_step)
        inside[alive[ok]] = radius
        outside[alive[~ok]] = radius
        alive = alive[ok]
        radius += march
    outside[alive] = np.nan  # no boundary within max_radius
    bracketed = np.flatnonzero(np.isfinite(outside))
    for _ in range(_MAX_HALVINGS):  # each halves every bracket: log2(march / tolerance) <= 40 suffice
        if not (bracketed.size and np.max(outside[bracketed] - inside[bracketed]) > tolerance):
            break
        middle = 0.5 * (inside[bracketed] + outside[bracketed])
        ok = reachable(robot, origin + middle[:, None] * rays[bracketed], front_step=front_step)
        inside[bracketed[ok]] = middle[ok]
        outside[bracketed[~ok]] = middle[~ok]
    result = 0.5 * (inside + outside)
    result[np.isnan(outside)] = np.nan
    return result
