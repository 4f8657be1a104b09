"""The thesis's design analyses (ch. III) for the default OBR or any geometry: plots and a report.

Writes to --out: link bending (``bending.txt``), actuator torques (``torques.txt``, ``torques.png``),
the needle-tip workspace (``workspace.txt``: the 5-axis sweep, the largest reachable cube to 1 mm,
the front-step grid study; ``workspace.png``, ``workspace_slices.png`` with the cube drawn,
``workspace_convergence.png``), singularities and dexterity (``dexterity.png``), and ``report.md``.
Geometry overrides are xacro arguments, for example ``--set l_f=0.25 --set l_n=0.18``.

Run:  python examples/design_report.py --out out/design [--quick] [--set NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import io
import logging
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import obr_pin
from obr_pin import design
from obr_pin.errors import ParameterError
from obr_pin.io import write_atomic, write_text_atomic
from obr_pin.sampling import random_thetas
from obr_pin.units import deg_to_rad, m_to_mm


def save_figure(figure: plt.Figure, path: Path) -> None:
    buffer = io.BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    write_atomic(path, lambda file: file.write(buffer.getvalue()))


def parse_overrides(items: list[str]) -> dict[str, float]:
    overrides = {}
    for item in items:
        name, _, value = item.partition("=")
        if not value:
            raise SystemExit(f"--set takes NAME=VALUE, not {item!r}")
        overrides[name] = float(value)
    return overrides


def coarsest_agreeing(values: list[float], *, tolerance: float) -> int:
    """Index of the coarsest entry (entries coarse to fine) from which every finer one is within
    ``tolerance`` of the finest (the last)."""
    index = len(values) - 1
    while index > 0 and abs(values[index - 1] - values[-1]) <= tolerance:
        index -= 1
    return index


def workspace_section(robot: obr_pin.Robot, out: Path, *, quick: bool, overrides: dict[str, float]) -> list[str]:
    """The needle-tip workspace (thesis ch. III, Fig. 2): the 5-axis sweep, the largest reachable
    cube to 1 mm, the front-step grid study; writes workspace.txt and three plots."""
    lines = ["# 1. the 5-axis joint sweep (every axis stepped, thesis ch. III): tips in {B} [mm]"]
    lines.append(
        f"{'step [deg]':>10s} {'poses':>10s} {'admissible':>11s} {'time [s]':>9s} {'voxel cube [mm]':>16s}"
        f" {'x range':>16s} {'y range':>16s} {'z range':>16s}"
    )
    cloud = None
    sweep_sides = []
    sweep_steps = (10.0, 8.0) if quick else (10.0, 6.0, 5.0, 4.0, 3.0)
    for step in sweep_steps:
        print(f"  5-axis sweep at {step:g} deg ...", file=sys.stderr)
        start = time.perf_counter()
        cloud = design.tip_cloud(robot, step=np.deg2rad(step))
        side, _ = design.largest_cube(cloud.tip, voxel=0.005)
        elapsed = time.perf_counter() - start
        sweep_sides.append(side)
        low, high = m_to_mm(cloud.tip.min(axis=0)), m_to_mm(cloud.tip.max(axis=0))
        ranges = " ".join(f"{lo:7.1f}..{hi:7.1f}" for lo, hi in zip(low, high, strict=True))
        lines.append(
            f"{step:10.1f} {cloud.evaluated:10d} {len(cloud.tip):11d} {elapsed:9.1f} {m_to_mm(side):16.0f} {ranges}"
        )
    assert cloud is not None
    p = robot.params
    frame = p.transform_front_to_back
    normal = frame.rotation[:, 2]
    depth = m_to_mm((cloud.tip - frame.translation) @ normal - p.d_fg)
    depth_bound = design.depth_bound(robot)
    lines += [
        "# voxel cube: the largest block of 5 mm voxels that all hold a swept tip. It grows with the sampling",
        "# density and is not converged at any step a 5-axis grid can afford (the 1 deg grid, ~7e9 poses, see",
        "# benchmarks/workspace.py); the extents move by several mm between steps too. Hence the reduced sweep below.",
        "# depth bound: every tip lies within l_n of the front gimbal plane"
        f" (depth {depth.min():.1f} .. {depth.max():.1f} mm, l_n = {m_to_mm(p.l_n):.0f} mm), so no axis-aligned cube",
        f"# exceeds l_n / |n|_1 = {m_to_mm(depth_bound):.1f} mm"
        " (n the plane's normal in {B}); the thesis's 50 cm cube cannot fit (errata S3).",
        "",
    ]

    print("  largest reachable cube (closed-form IK per point, refined to 1 mm) ...", file=sys.stderr)
    tolerance, spacing = (0.005, 0.005) if quick else (0.001, 0.001)
    start = time.perf_counter()
    cube = design.largest_reachable_cube(
        robot,
        voxel=0.03 if quick else 0.02,
        tolerance=tolerance,
        spacing=spacing,
        starts=2 if quick else 6,
        scan_spacing=0.04 if quick else 0.01,
    )
    cube_seconds = time.perf_counter() - start
    lines += [
        "# 2. the largest axis-aligned cube of reachable tips (obr_pin.design.largest_reachable_cube, multi-start)",
        f"cube side {m_to_mm(cube.side):.1f} mm at centre {np.round(m_to_mm(cube.centre), 1)} mm in {{B}}"
        f" ({cube_seconds:.0f} s, {cube.checks} cube checks)",
        f"# coarse grid {m_to_mm(cube.voxel):.0f} mm: block of {m_to_mm(cube.grid_side):.0f} mm; enclosed unreachable"
        f" pockets on it: {cube.cavities} (0: checking the faces covers the volume)",
        f"# the largest over {cube.starts} starts: the coarse block's centre, then the best of {cube.candidates} of"
        f" {cube.scanned} centres scanned across the front plane at mid-depth",
        f"# certified: every point of a {m_to_mm(cube.spacing):g} mm grid on the faces has an admissible pose"
        f" (front step {np.rad2deg(cube.front_step):g} deg); locally largest: no cube {m_to_mm(cube.tolerance):g} mm"
        " larger fits at the centre or 26 neighbours",
        f"# {m_to_mm(cube.tolerance) / 2:g} mm away; global upper bound: the depth bound,"
        f" {m_to_mm(cube.depth_bound):.1f} mm: the largest cube is in"
        f" [{m_to_mm(cube.side):.1f}, {m_to_mm(cube.depth_bound):.1f}] mm.",
        f"{'face spacing [mm]':>18s} {'side fits':>10s} {'side + tol fits':>16s} {'time [s]':>9s}",
    ]
    for face_spacing in (0.005,) if quick else (0.002, 0.001, 0.0005):
        start = time.perf_counter()
        fits = design.cube_fits(robot, cube.centre, cube.side, spacing=face_spacing)
        larger = design.cube_fits(robot, cube.centre, cube.side + cube.tolerance, spacing=face_spacing)
        lines.append(f"{m_to_mm(face_spacing):18.1f} {fits!s:>10s} {larger!s:>16s} {time.perf_counter() - start:9.1f}")
    lines.append("")

    print("  grid study of the reduced sweep (front step) ...", file=sys.stderr)
    steps_deg = (20.0, 5.0, 1.0) if quick else (20.0, 10.0, 5.0, 2.0, 1.0, 0.5, 0.25, 0.125)
    rows = design.front_step_study(
        robot,
        cube.centre,
        steps=deg_to_rad(steps_deg).tolist(),
        low=0.0,
        high=cube.side + 0.005,
        tolerance=0.001,
        spacing=0.005 if quick else 0.002,
        directions=12 if quick else 48,
    )
    finest = rows[-1]
    deviations = [np.nanmax(np.abs(row.radii - finest.radii)) for row in rows]
    lines += [
        "# 3. grid study: theta1, theta2 on a grid of the front step, the back axes and the insertion exact (the",
        "# reduced sweep); cube side at the centre above (bisected from 0 to 1 mm, so up to 1 mm below it; faces at"
        f" {5 if quick else 2} mm) and the workspace boundary along {len(finest.radii)} rays from it",
        f"{'front step [deg]':>16s} {'cube side [mm]':>15s} {'boundary: max |dr| [mm]':>24s} {'median |dr| [mm]':>17s}"
        f" {'time [s]':>9s}",
    ]
    for row, deviation in zip(rows, deviations, strict=True):
        median = np.nanmedian(np.abs(row.radii - finest.radii))
        lines.append(
            f"{np.rad2deg(row.step):16.3f} {m_to_mm(row.side):15.1f} {m_to_mm(deviation):24.2f}"
            f" {m_to_mm(median):17.2f} {row.seconds:9.1f}"
        )
    side_index = coarsest_agreeing([row.side for row in rows], tolerance=0.001)
    boundary_index = coarsest_agreeing(deviations, tolerance=0.001)
    lines += [
        f"# |dr| against the finest step ({np.rad2deg(finest.step):g} deg). Coarsest step with the finest's answer"
        f" to 1 mm: cube side {np.rad2deg(rows[side_index].step):g} deg,"
        f" whole boundary {np.rad2deg(rows[boundary_index].step):g} deg.",
        "",
    ]
    if not quick:
        print("  minimum link length for the coarse block less 10 mm (refined cube, 1 mm) ...", file=sys.stderr)
        target = cube.grid_side - 0.01
        others = {name: value for name, value in overrides.items() if name not in ("l_f", "l_b")}
        start = time.perf_counter()
        length = design.minimum_link_length(
            target, low=0.10, high=0.30, tolerance=0.001, cube_tolerance=0.001, spacing=0.001, **others
        )
        try:
            short_robot = obr_pin.load(l_f=length - 0.001, l_b=length - 0.001, **others)
        except ParameterError:
            shorter = "the geometry's check (opening limit at the rhombus singularity), not the cube"
        else:
            short_side = design.largest_reachable_cube(short_robot, tolerance=0.001, spacing=0.001).side
            shorter = f"the cube (the refined search finds {m_to_mm(short_side):.1f} mm)"
        normal = p.transform_front_to_back.rotation[:, 2]
        lines += [
            f"# 4. minimum link length (l_f = l_b) holding a {m_to_mm(target):.0f} mm cube, bisected with the refined"
            f" cube (1 mm, faces at 1 mm) as the oracle: {m_to_mm(length):.1f} mm, to 1 mm"
            f" ({time.perf_counter() - start:.0f} s); 1 mm shorter links fail {shorter}.",
            "# the thesis's 50 cm cube: no link length (the depth bound is the needle's); it needs"
            f" l_n >= 500 mm x |n|_1 = {500 * float(np.sum(np.abs(normal))):.1f} mm.",
            "",
        ]
    write_text_atomic(out / "workspace.txt", "\n".join(lines) + "\n")

    figure, axes = plt.subplots(1, 3, figsize=(13, 4))
    sample = m_to_mm(cloud.tip[:: max(1, len(cloud.tip) // 20000)])
    for axis_plot, (i, j, name) in zip(axes, ((0, 1, "x-y"), (2, 1, "z-y"), (0, 2, "x-z")), strict=True):
        axis_plot.scatter(sample[:, i], sample[:, j], s=0.5, alpha=0.3)
        axis_plot.set_aspect("equal")
        axis_plot.set_title(f"needle tips, {name} [mm] in {{B}} ({sweep_steps[-1]:g} deg sweep)", fontsize=9)
    save_figure(figure, out / "workspace.png")

    print("  workspace slices through the cube ...", file=sys.stderr)
    grid_step = 0.015 if quick else 0.004
    low, high = cloud.tip.min(axis=0) - 0.02, cloud.tip.max(axis=0) + 0.02
    figure, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for axis_plot, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
        k = 3 - i - j
        u = np.arange(low[i], high[i], grid_step)
        v = np.arange(low[j], high[j], grid_step)
        uu, vv = np.meshgrid(u, v, indexing="ij")
        points = np.empty((uu.size, 3))
        points[:, i], points[:, j], points[:, k] = uu.ravel(), vv.ravel(), cube.centre[k]
        inside = design.reachable(robot, points).reshape(uu.shape)
        axis_plot.pcolormesh(m_to_mm(u), m_to_mm(v), inside.T, cmap="Greys", vmin=0, vmax=1.6, shading="nearest")
        corner = m_to_mm(cube.centre - cube.side / 2)
        axis_plot.add_patch(
            plt.Rectangle((corner[i], corner[j]), m_to_mm(cube.side), m_to_mm(cube.side), fill=False, color="red")
        )
        names = "xyz"
        axis_plot.set_xlabel(f"{names[i]} [mm] in {{B}}")
        axis_plot.set_ylabel(f"{names[j]} [mm]")
        axis_plot.set_aspect("equal")
        axis_plot.set_title(
            f"reachable tips at {names[k]} = {m_to_mm(cube.centre[k]):.0f} mm; cube {m_to_mm(cube.side):.1f} mm",
            fontsize=9,
        )
    save_figure(figure, out / "workspace_slices.png")

    figure, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    front_steps = [np.rad2deg(row.step) for row in rows]
    axes[0].plot(front_steps, [m_to_mm(row.side) for row in rows], "o-", label="reduced sweep (front step)")
    axes[0].plot(sweep_steps, [m_to_mm(s) for s in sweep_sides], "s--", label="5-axis sweep, 5 mm voxels")
    axes[0].axhline(m_to_mm(depth_bound), color="grey", linestyle=":", label="depth bound l_n / |n|_1")
    axes[0].set_xscale("log")
    axes[0].set_xlabel("grid step [deg]")
    axes[0].set_ylabel("largest cube side [mm]")
    axes[0].legend(fontsize=7)
    axes[1].loglog(front_steps[:-1], [max(m_to_mm(d), 1e-3) for d in deviations[:-1]], "o-", label="max over rays")
    axes[1].axhline(1.0, color="grey", linestyle=":", label="1 mm")
    axes[1].set_xlabel("front step [deg]")
    axes[1].set_ylabel(f"boundary |dr| vs {front_steps[-1]:g} deg [mm]")
    axes[1].legend(fontsize=7)
    save_figure(figure, out / "workspace_convergence.png")
    return [
        "## Needle-tip workspace",
        "![workspace](workspace.png)",
        "![slices](workspace_slices.png)",
        "![convergence](workspace_convergence.png)",
        "```",
        *lines,
        "```",
        "",
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--quick", action="store_true", help="coarse grids (for tests)")
    parser.add_argument(
        "--radius-mm", type=float, default=5.0, help="torque-study circle radius [mm] (the thesis gives none)"
    )
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="xacro argument override (SI)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="  %(message)s", stream=sys.stderr)
    overrides = parse_overrides(args.set)
    robot = obr_pin.load(**overrides)
    front = obr_pin.load(build="front", rotor_as_armature=False, **overrides)
    back = obr_pin.load(build="back", rotor_as_armature=False, **overrides)
    sections = ["# OBR design analyses (thesis ch. III)", "", f"Overrides: {overrides or 'none (the default OBR)'}", ""]

    print("link bending ...", file=sys.stderr)
    rows = design.link_bending_study(length=robot.params.l_f, width=float(robot.params.arguments["link_width"]))
    bending = ["thickness [mm]  model [mm]  thesis FEM [mm]  width matching the FEM [mm]"]
    bending += [
        f"{r['thickness_mm']:14.1f} {r['model_mm']:11.3f} {r['fem_mm']:16.2f} {r['width_matching_fem_mm']:28.1f}"
        for r in rows
    ]
    write_text_atomic(args.out / "bending.txt", "\n".join(bending) + "\n")
    sections += ["## Link bending (1 N at the free end)", "```", *bending, "```", ""]

    print("actuator torques ...", file=sys.stderr)
    radius = args.radius_mm * 1e-3
    studies = [
        design.circle_study(front, radius=radius),
        design.circle_study(back, radius=radius),
        design.axis3_sweep_study(back),
        design.axis3_sweep_study(back, frequency=0.5),
    ]
    torque_lines = [f"{'study':44s} axis  peak link [mN m]  peak motor [mN m]  safety factor"]
    figure, axes = plt.subplots(1, len(studies), figsize=(4 * len(studies), 3.2))
    for axis_plot, study in zip(axes, studies, strict=True):
        for column, number in enumerate(study.axes):
            torque_lines.append(
                f"{study.name:44s} {number:4d} {study.peak[column] * 1e3:17.1f} {study.motor_peak[column] * 1e3:18.1f}"
                f" {study.safety_factor[column]:14.2f}"
            )
            axis_plot.plot(study.t * 1e3, study.tau[:, column] * 1e3, label=f"axis {number}")
        axis_plot.set_title(study.name, fontsize=8)
        axis_plot.set_xlabel("t [ms]")
        axis_plot.set_ylabel("link torque [mN m]")
        axis_plot.legend(fontsize=7)
    save_figure(figure, args.out / "torques.png")
    write_text_atomic(args.out / "torques.txt", "\n".join(torque_lines) + "\n")
    sections += [
        f"## Actuator torques (circle radius {args.radius_mm:g} mm, chosen)",
        "![torques](torques.png)",
        "```",
        *torque_lines,
        "```",
        "Thesis: about 250 (front), 400 (axes 4, 5) and 500 mN m (axis 3); see docs/thesis_errata.md S1 for axis 3.",
        "",
    ]

    print("needle-tip workspace ...", file=sys.stderr)
    sections += workspace_section(robot, args.out, quick=args.quick, overrides=overrides)

    print("singularities and dexterity ...", file=sys.stderr)
    figure, axes = plt.subplots(1, 3, figsize=(14, 4))
    for axis_plot, stage in zip(axes[:2], ("front", "back"), strict=True):
        conditioning = design.rhombus_conditioning(robot, stage)
        shown = np.where(conditioning.admissible, conditioning.inverse_condition, np.nan)
        image = axis_plot.scatter(
            conditioning.point[..., 0].ravel() * 1e3,
            conditioning.point[..., 1].ravel() * 1e3,
            c=shown.ravel(),
            s=4,
            cmap="viridis",
        )
        axis_plot.set_title(f"{stage} rhombus: 1/cond of its Jacobian (0 = singular)", fontsize=9)
        axis_plot.set_xlabel("x [mm] in the stage plane")
        axis_plot.set_ylabel("y [mm]")
        axis_plot.set_aspect("equal")
        figure.colorbar(image, ax=axis_plot)
    dexterity = design.tip_dexterity(robot, random_thetas(robot, 60 if args.quick else 600, seed=0))
    image = axes[2].scatter(dexterity.tip[:, 0] * 1e3, dexterity.tip[:, 1] * 1e3, c=dexterity.inverse_condition, s=8)
    axes[2].set_title("needle: 1/cond of [J_tip / l_n; J_dir]", fontsize=9)
    axes[2].set_xlabel("tip x [mm] in {B}")
    axes[2].set_ylabel("tip y [mm]")
    figure.colorbar(image, ax=axes[2])
    save_figure(figure, args.out / "dexterity.png")
    sections += [
        "## Singularities and dexterity",
        "![dexterity](dexterity.png)",
        f"Needle: inverse condition {np.min(dexterity.inverse_condition):.3f} .. "
        f"{np.max(dexterity.inverse_condition):.3f}, "
        f"tip manipulability {dexterity.manipulability.min():.4f} .. {dexterity.manipulability.max():.4f} m^3/rad^3 "
        f"over {len(dexterity.theta)} random poses.",
        "",
    ]
    write_text_atomic(args.out / "report.md", "\n".join(sections))
    print("\n".join(sections))
    print(f"wrote {args.out}/report.md", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
