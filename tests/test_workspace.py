"""The needle-tip workspace of thesis ch. III (Fig. 2): the 5-axis sweep, per-point reachability (the
reduced sweep), the largest reachable cube and its grid study."""

from __future__ import annotations

import numpy as np
import pytest

import obr_pin
from obr_pin.design import (
    boundary_radii,
    cube_fits,
    cube_side_at,
    cube_surface,
    reachable,
    sphere_directions,
    tip_cloud,
)
from obr_pin.errors import InputError
from obr_pin.units import mm_to_m

# The cube found by examples/design_report.py (largest_reachable_cube, 1 mm tolerance, faces at 1 mm):
CUBE_SIDE = mm_to_m(195.6)  # 195.69 mm, less 0.1 mm for the centre below being rounded to 0.01 mm
CUBE_CENTRE = mm_to_m(np.array([-22.03, -355.66, 351.81]))
# the multi-start's (starts=6): 196.4 mm at faces 1 mm, 196.30 mm at 0.5 mm; less 0.1 mm for rounding
MULTI_SIDE, MULTI_CENTRE = mm_to_m(196.2), mm_to_m(np.array([16.43, -337.48, 351.91]))


@pytest.fixture(scope="module")
def robot() -> obr_pin.Robot:
    return obr_pin.load()


def test_vectorised_workspace_agrees_with_the_closed_model() -> None:
    """The sweep's admissibility and tips against Robot.complete / needle_tip on random poses."""
    from obr_pin.design import admissible_tips
    from obr_pin.errors import JointLimitError, NeedleDisengagedError

    robot = obr_pin.load()
    thetas = np.random.default_rng(21).uniform(robot.theta_lower, robot.theta_upper, (2000, 5))
    ok, tips, directions = admissible_tips(robot, thetas)
    assert 200 < ok.sum() < 1800  # both kinds are exercised
    for theta, admissible, tip, direction in zip(thetas, ok, tips, directions, strict=True):
        try:
            expected = robot.needle_tip(theta)
        except (JointLimitError, NeedleDisengagedError):
            assert not admissible
            continue
        assert admissible
        np.testing.assert_allclose(tip, expected, atol=1e-9)  # zero offset: eqs. 12-17 are exact
        np.testing.assert_allclose(direction, robot.needle_direction(theta), atol=1e-12)


def test_grid_sweep_covers_the_limits() -> None:
    from obr_pin.design.workspace import grid_thetas

    robot = obr_pin.load()
    axes = grid_thetas(robot, np.deg2rad(10.0))
    for axis, low, high in zip(axes, robot.theta_lower, robot.theta_upper, strict=True):
        assert axis[0] == low and axis[-1] == high and np.max(np.diff(axis)) <= np.deg2rad(10.0) + 1e-12
    cloud = tip_cloud(robot, step=np.deg2rad(10.0))
    assert cloud.evaluated == int(np.prod([len(a) for a in axes]))
    assert 0 < len(cloud.tip) < cloud.evaluated
    with pytest.raises(InputError, match="full robot"):
        tip_cloud(obr_pin.load(build="front"), step=0.1)


def test_largest_cube_finds_a_known_cube() -> None:
    from obr_pin.design import largest_cube

    rng = np.random.default_rng(4)
    # a dense 10 cm cube of points at (0.1, 0.2, 0.3) with a sparse 30 cm slab beside it
    cube = rng.uniform(0.0, 0.1, (200_000, 3)) + [0.05, 0.15, 0.25]
    slab = rng.uniform(0.0, 1.0, (20_000, 3)) * [0.3, 0.3, 0.01] + [0.2, 0.0, 0.0]
    side, centre = largest_cube(np.vstack([cube, slab]), voxel=0.005)
    assert side == pytest.approx(0.1, abs=0.0051)  # whole voxels of 5 mm
    np.testing.assert_allclose(centre, [0.1, 0.2, 0.3], atol=0.005)
    with pytest.raises(InputError):
        largest_cube(cube, voxel=0.0)


def test_a_50_cm_cube_cannot_fit_with_a_20_cm_needle() -> None:
    """Every admissible tip lies between the front gimbal's plane and l_n beyond it (the needle
    passes the front gimbal, the hub stays behind it), so no cube deeper than l_n fits: the
    thesis's 50 cm cube cannot be a needle-tip workspace with 9-20 cm needles."""

    robot = obr_pin.load()
    cloud = tip_cloud(robot, step=np.deg2rad(8.0))
    frame = robot.params.transform_front_to_back
    depth = (cloud.tip - frame.translation) @ frame.rotation[:, 2] - robot.params.d_fg
    assert depth.min() >= -1e-12 and depth.max() <= robot.params.l_n + 1e-12
    assert depth.max() > 0.9 * robot.params.l_n  # and the bound is nearly reached


def test_reachability_test_agrees_with_swept_tips() -> None:

    robot = obr_pin.load()
    cloud = tip_cloud(robot, step=np.deg2rad(10.0))
    sample = cloud.tip[np.random.default_rng(2).choice(len(cloud.tip), 150, replace=False)]
    assert np.all(reachable(robot, sample))  # every swept tip is reachable
    frame = robot.params.transform_front_to_back
    assert not np.any(reachable(robot, sample + 0.3 * frame.rotation[:, 2]))  # 30 cm further: beyond l_n
    assert not np.any(reachable(robot, sample - 0.25 * frame.rotation[:, 2]))  # behind the front gimbal


def test_coarse_cube_search_has_no_cavities_and_is_refined_upwards(robot) -> None:
    from obr_pin.design import largest_reachable_cube

    coarse = largest_reachable_cube(robot, voxel=0.02)  # ~4 s
    # grid answer, within a voxel: at most l_n deep (errata S3), below the refined cube
    assert 0.16 <= coarse.side <= CUBE_SIDE and not coarse.refined
    assert coarse.cavities == 0  # no enclosed unreachable pocket: the faces decide a cube (obr_pin.design.cube)
    with pytest.raises(InputError):
        largest_reachable_cube(robot, voxel=0.02, tolerance=0.0)


def test_minimum_link_length_search() -> None:
    from obr_pin.design import minimum_link_length
    from obr_pin.errors import UnreachableError

    # no link length holds a 50 cm cube: the needle's 20 cm bounds the depth (errata S3)
    with pytest.raises(UnreachableError, match="no link length"):
        minimum_link_length(0.5, voxel=0.05)
    # a small cube: the shortest links whose geometry is admissible already hold it
    assert minimum_link_length(0.05, low=0.18, high=0.25, voxel=0.05) == pytest.approx(0.18)


def test_the_largest_cube_is_pinned_to_1_mm(robot) -> None:
    """The reported cube fits (every face point at 1 mm has an admissible pose) and one 2 mm larger
    does not (the search's 1 mm tolerance plus 1 mm for the rounded centre); both within the depth
    bound l_n / |n|_1 that no cube beats."""
    assert cube_fits(robot, CUBE_CENTRE, CUBE_SIDE, spacing=0.001)
    assert not cube_fits(robot, CUBE_CENTRE, CUBE_SIDE + 0.002, spacing=0.002)
    assert cube_fits(robot, MULTI_CENTRE, MULTI_SIDE, spacing=0.0005)  # the global search's, larger
    assert not cube_fits(robot, MULTI_CENTRE, MULTI_SIDE + 0.002, spacing=0.002)
    normal = robot.params.transform_front_to_back.rotation[:, 2]
    assert robot.params.l_n / np.sum(np.abs(normal)) == pytest.approx(0.19891, abs=1e-5)
    assert CUBE_SIDE < MULTI_SIDE < robot.params.l_n / np.sum(np.abs(normal)) - 0.002
    # the volume: no cavity on a 20 mm grid (see obr_pin.design.cube), and the interior is reachable
    line = np.linspace(-0.5, 0.5, 7) * CUBE_SIDE
    interior = CUBE_CENTRE + np.stack(np.meshgrid(line, line, line, indexing="ij"), axis=-1).reshape(-1, 3)
    assert np.all(reachable(robot, interior))


def test_reachability_is_nested_in_the_front_step(robot) -> None:
    """Nested grids give nested reachable sets; the adaptive search holds the plain sweep; every
    swept tip of a 10 deg 5-axis grid is reachable (an independent route: forward kinematics)."""
    cloud = tip_cloud(robot, step=np.deg2rad(10.0))
    rng = np.random.default_rng(5)
    points = rng.uniform(cloud.tip.min(axis=0), cloud.tip.max(axis=0), (300, 3))
    plain_2 = reachable(robot, points, front_step=np.deg2rad(2.0), adaptive=False)
    plain_1 = reachable(robot, points, front_step=np.deg2rad(1.0), adaptive=False)
    adaptive_1 = reachable(robot, points, front_step=np.deg2rad(1.0))
    adaptive_half = reachable(robot, points, front_step=np.deg2rad(0.5))
    assert np.all(plain_1[plain_2]) and np.all(adaptive_1[plain_1]) and np.all(adaptive_half[adaptive_1])
    assert 0.2 < adaptive_1.mean() < 0.8  # both kinds are exercised
    # the square needle is an addition, not a different answer: the adaptive 1 deg search finds
    # every point the plain one does and at most a few percent more
    assert adaptive_1.sum() - plain_1.sum() <= 0.05 * len(points)
    with pytest.raises(InputError, match="shape"):
        reachable(robot, np.zeros((4, 2)))
    with pytest.raises(InputError, match="front_step"):
        reachable(robot, points, front_step=0.0)


def test_grid_study_fast(robot) -> None:
    """A fast version of the report's grid study (theta1, theta2 on a grid, the rest exact): the
    cube side at the pinned centre grows with finer front steps and is the same at 1 and 0.5 deg
    to 1 mm (bisection tolerance); 5 deg is not enough. The boundary moves outwards (nested sets)."""
    sides = [
        cube_side_at(
            robot, CUBE_CENTRE, low=0.15, high=0.2, tolerance=0.001, spacing=0.002, front_step=np.deg2rad(step)
        )
        for step in (5.0, 1.0, 0.5)
    ]
    assert sides[0] <= sides[1] <= sides[2]
    assert sides[2] - sides[1] <= 0.001
    assert sides[1] - sides[0] > 0.005
    assert sides[1] >= CUBE_SIDE - 0.001  # the pinned cube, faces now at 2 mm
    rays = sphere_directions(12)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    coarse = boundary_radii(robot, CUBE_CENTRE, rays, front_step=np.deg2rad(20.0))
    fine = boundary_radii(robot, CUBE_CENTRE, rays, front_step=np.deg2rad(1.0))
    assert np.all(coarse <= fine + 1e-4)  # bisection tolerance 0.1 mm
    assert np.all(fine >= CUBE_SIDE / 2 - 1e-3)  # the cube's inscribed ball is inside
    assert np.max(fine - coarse) > 0.01


def test_cube_surface_and_fits() -> None:
    points = cube_surface([0.0, 0.0, 0.0], 0.1, 0.01)
    assert np.allclose(np.max(np.abs(points), axis=1), 0.05)  # all on the faces
    assert len(np.unique(np.round(points, 9), axis=0)) == 11**3 - 9**3  # every face node, once
    with pytest.raises(InputError):
        cube_surface([0.0, 0.0, 0.0], 0.1, 0.0)


def test_cube_responds_to_the_needle_and_the_links() -> None:
    """Longer needle, larger cube (the depth bound is l_n); longer links widen the workspace across
    the needle but not the cube, which the needle's depth limits (errata S3)."""
    from obr_pin.design import largest_reachable_cube

    short = largest_reachable_cube(obr_pin.load(l_n=0.15), voxel=0.03)
    long = largest_reachable_cube(obr_pin.load(l_n=0.25), voxel=0.03)
    assert short.side < long.side and short.side <= 0.15 + 0.03 and long.side <= 0.25
    default, wide = (
        tip_cloud(obr_pin.load(), step=np.deg2rad(10.0)),
        tip_cloud(obr_pin.load(l_f=0.25, l_b=0.25), step=np.deg2rad(10.0)),
    )
    assert np.ptp(wide.tip[:, 0]) > np.ptp(default.tip[:, 0]) + 0.02  # 746 -> 778 mm on this grid
    assert np.ptp(wide.tip[:, 1]) > np.ptp(default.tip[:, 1]) + 0.02  # 626 -> 668 mm


def test_multi_start_cube_is_no_smaller_than_the_single_start(robot) -> None:
    """The multi-start (scan across the front plane at mid-depth, then refinements) keeps the
    single start's cube as its first start, so it cannot return less; what it returns is certified
    on its faces and below the depth bound. Coarse settings (5 mm faces and tolerance, 40 mm scan)
    for speed: the claims hold at any resolution."""
    from obr_pin.design import depth_bound, largest_reachable_cube

    options = {"voxel": 0.04, "tolerance": 0.005, "spacing": 0.005}
    single = largest_reachable_cube(robot, **options)
    multi = largest_reachable_cube(robot, **options, starts=3, scan_spacing=0.04)
    assert single.starts == 1 and multi.starts == 3 and multi.candidates > 0
    assert multi.side >= single.side
    assert cube_fits(robot, multi.centre, multi.side, spacing=0.005)
    assert multi.side <= depth_bound(robot) == multi.depth_bound
    with pytest.raises(InputError, match="starts"):
        largest_reachable_cube(robot, starts=2)  # a multi-start needs the refinement's tolerance


def test_refined_minimum_link_length_is_consistent() -> None:
    """Bisection on the link length with the refined cube as the oracle: the answer's links hold
    the cube, links one length tolerance (2 mm) shorter do not, both re-checked by a full search
    (which passes through the oracle's stopped one, so it agrees). Coarse cube settings (40 mm grid,
    5 mm faces and tolerance) and a 161-165 mm bracket, where an 180 mm cube first fits, for speed."""
    from obr_pin.design import largest_reachable_cube, minimum_link_length

    options = {"voxel": 0.04, "tolerance": 0.005, "spacing": 0.005}
    target = 0.18
    length = minimum_link_length(
        target, low=0.161, high=0.165, tolerance=0.002, voxel=0.04, cube_tolerance=0.005, spacing=0.005
    )
    assert 0.161 < length <= 0.165
    passes = largest_reachable_cube(obr_pin.load(l_f=length, l_b=length), **options)
    shorter = largest_reachable_cube(obr_pin.load(l_f=length - 0.002, l_b=length - 0.002), **options)
    assert passes.side >= target > shorter.side
