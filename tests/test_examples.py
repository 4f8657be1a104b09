"""Every example (and benchmark) script runs headless; the main job's numbers are checked."""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(script: str, *args: str) -> str:
    result = subprocess.run(
        [sys.executable, str(ROOT / script), *args], capture_output=True, text=True, timeout=300, check=False
    )
    assert result.returncode == 0, result.stderr
    return result.stdout


CONTROLLERS = ("pid_gravity", "pole_placement", "computed_torque", "stretch_compensated")
PER_CONTROLLER = (
    "tip_rms_mm", "tip_max_mm", "front_rms_mm", "back_rms_mm", "true_tip_rms_mm", "true_tip_max_mm",
    "saturated_fraction",
)  # fmt: skip


@pytest.fixture(scope="module")
def insertion(tmp_path_factory) -> tuple[dict, str, Path]:
    """One quick run of the main job on seed 0 (quick calibration, friction ramps, the 10 mm path,
    every controller; computed torque also uncalibrated: with --quick the uncalibrated run is made
    for it alone, it doubles a controller's time), shared by the tests below."""
    out = tmp_path_factory.mktemp("insert_needle")
    output = run("examples/insert_needle.py", "--quick", "--json", str(out / "report.json"), "--out", str(out))
    return json.loads((out / "report.json").read_text()), output, out


def test_insert_needle_quick_report(insertion) -> None:
    report, output, out = insertion
    assert report["seed"] == 0 and set(report["controllers"]) == set(CONTROLLERS)
    for name, grades in report["controllers"].items():
        for key in PER_CONTROLLER:
            assert math.isfinite(grades[key]), (name, key, grades[key])
        for key in ("axis_rms_deg", "axis_max_deg"):
            assert len(grades[key]) == 5 and all(math.isfinite(v) for v in grades[key]), (name, key)
        assert isinstance(grades["events"], dict)
        uncalibrated = grades["true_tip_rms_uncalibrated_mm"]
        assert math.isfinite(uncalibrated) if name == "computed_torque" else uncalibrated is None, (name, uncalibrated)
        assert grades["crash"] is None and grades["saturated_fraction"] == 0.0, name
    for key in ("depth_mm", "speed_mm_s", "angle_deg", "duration_s"):
        assert key in report["path"]
    assert "Computed torque" in output and "thesis Table 7" in output and "0.678" in output
    for name in ("axis_tracking.png", "axis_errors.png", "end_effector_errors.png", "true_tip_error.png"):
        assert (out / "seed0" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_insert_needle_graded_claims(insertion) -> None:
    """Issue 12's claims on the TRUE tip, quick settings, seed 0: the stretch-compensated controller
    is the best; computed torque below the thesis's 0.678 mm and below PID + gravity (PID leaves
    the tendon stretch under gravity, ~1 mm at the tip, which the encoders on the motors cannot
    see); calibration matters (the uncalibrated design model is off by the nominal kinematics'
    ~20 mm: at least 5x worse)."""
    grades = insertion[0]["controllers"]
    true_rms = {name: g["true_tip_rms_mm"] for name, g in grades.items()}
    assert min(true_rms, key=true_rms.get) == "stretch_compensated", true_rms
    assert true_rms["computed_torque"] < 0.678, true_rms
    assert true_rms["computed_torque"] < true_rms["pid_gravity"], true_rms
    computed = grades["computed_torque"]
    assert computed["true_tip_rms_uncalibrated_mm"] > 5 * computed["true_tip_rms_mm"], computed


def test_computed_torque_ablation_quick(insertion) -> None:
    """examples/computed_torque_ablation.py --quick on seed 0 in the main job's --out (it resumes
    that job's calibration and identification): eq. 48 as printed stays above the thesis's
    0.678 mm on the true tip, and so does each of the two changes alone (the tendon stretch in the
    target leaves the friction band, the friction at the demanded speed leaves the ~1 mm stretch);
    together they take it below, by a factor 3 at least against the printed form; the job's variant
    is the job's computed torque run again, to rounding (same belief, same plant seed); the
    identified gravity is skipped with the friction-only identification, and said so."""
    _, _, out = insertion
    output = run("examples/computed_torque_ablation.py", "--quick", "--out", str(out), "--json", str(out / "ab.json"))
    assert "thesis Table 7" in output and "skipped" in output
    (result,) = json.loads((out / "ab.json").read_text())["seeds"]
    variants = {name: v["true_tip_rms_mm"] for name, v in result["variants"].items()}
    assert result["skipped"] == ["identified_gravity"], result
    for name in ("printed", "stretch", "friction_alone"):
        assert variants[name] > 0.678, variants
    together = variants["demanded_speed_friction"]
    assert together < 0.678 and together < variants["printed"] / 3, variants
    job = insertion[0]["controllers"]["computed_torque"]["true_tip_rms_mm"]
    assert variants["demanded_speed_friction"] == pytest.approx(job, rel=1e-9), (variants, job)
    assert (out / "computed_torque_ablation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _main(*args: str) -> int:
    spec = importlib.util.spec_from_file_location("insert_needle", ROOT / "examples/insert_needle.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return int(module.main(list(args)))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--controllers", "pid_gravity,lqr"), "unknown controller"),
        (("--seed", "-1"), "seed must be a non-negative integer"),
        (("--json", "/proc/no/such/dir/report.json"), "--json"),
        (("--depth-mm", "150"), "cannot be reached"),
    ],
)
def test_insert_needle_rejects_bad_inputs_before_motion(tmp_path, capsys, args, message) -> None:
    """Typed errors, exit 1, the message on stderr, and no calibration started (nothing moved)."""
    assert _main("--quick", "--out", str(tmp_path), *args) == 1
    assert message in capsys.readouterr().err
    assert not list(tmp_path.glob("*/calibration"))


@pytest.mark.parametrize(
    "script", sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "benchmarks").glob("[!_]*.py"))
)
def test_benchmarks_run(script: str) -> None:
    output = run(script, "--quick")
    assert any(key in output for key in ("us/call", "real-time factor:", "us/pose", "serial/parallel:"))


def test_dynamics_report_quick(tmp_path: Path) -> None:
    run("examples/dynamics_report.py", "--out", str(tmp_path), "--quick")
    for name in ("errata_effects.txt", "axis3_gravity.txt", "axis3_gravity.png", "coupling.txt", "report.md"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert (tmp_path / "axis3_gravity.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "eq. 44 G3 (fitted l_bc)" in (tmp_path / "report.md").read_text()
    assert (tmp_path / "report.md").stat().st_mode & 0o044  # readable by others, not mkstemp's 0600


def test_design_report_quick(tmp_path: Path) -> None:
    output = run("examples/design_report.py", "--out", str(tmp_path), "--quick", "--set", "l_f=0.22")
    for name in (
        "bending.txt",
        "torques.txt",
        "torques.png",
        "workspace.txt",
        "workspace.png",
        "workspace_slices.png",
        "workspace_convergence.png",
        "dexterity.png",
        "report.md",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    workspace = (tmp_path / "workspace.txt").read_text()
    assert "l_f" in output and "cube side" in workspace and "Coarsest step" in workspace


@pytest.mark.slow
def test_monte_carlo_quick(tmp_path) -> None:
    """Two seeds as dask tasks (a local cluster), then the table and the plot; a second call resumes
    from the saved per-seed results without running anything."""
    args = ("--quick", "--controllers", "computed_torque,stretch_compensated", "--out", str(tmp_path), "--workers", "2")
    output = run("examples/monte_carlo.py", *args)
    assert "stretch_compensated" in output and "p95" in output
    assert (tmp_path / "true_tip_rms.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failed_seeds"] == 0 and summary["controllers"]["computed_torque"]["seeds"] == 2
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "results").glob("seed*.json")}
    assert len(stamps) == 2
    run("examples/monte_carlo.py", *args)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # resumed: nothing rewritten


@pytest.mark.slow
def test_calibration_monte_carlo_one_seed(tmp_path) -> None:
    """One seed as a dask task (its quick calibration, graded after), the table, the plot and the
    summary; a second call resumes from the saved result without running anything."""
    args = ("--seeds", "1", "--first-seed", "3", "--out", str(tmp_path), "--workers", "1")
    output = run("examples/calibration_monte_carlo.py", *args)
    assert "calibrated_tip_rms_mm" in output and "1/1" in output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["seeds"] == [3] and summary["failed"] == 0
    assert summary["calibrated_tip_rms_mm"]["max"] <= summary["calibrated_tip_rms_mm"]["aim"]
    assert (tmp_path / "calibrated_tip_rms.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    stamp = (tmp_path / "results" / "seed0003.json").stat().st_mtime_ns
    run("examples/calibration_monte_carlo.py", *args)
    assert (tmp_path / "results" / "seed0003.json").stat().st_mtime_ns == stamp  # resumed


@pytest.mark.slow
def test_identification_monte_carlo_one_seed_reusing_its_calibration(tmp_path) -> None:
    """One seed's calibration (the calibration campaign), then the identification campaign on it
    with the FRF of one axis: the calibration is reused (graded the same), the dynamics aims are
    met, and a second call resumes without running anything."""
    calibrations = tmp_path / "calibrations"
    run("examples/calibration_monte_carlo.py", "--seeds", "1", "--first-seed", "2", "--out", str(calibrations),
        "--workers", "1")  # fmt: skip
    out = tmp_path / "identification"
    args = ("--seeds", "1", "--first-seed", "2", "--frf-axes", "4", "--calibrations", str(calibrations),
            "--out", str(out), "--workers", "1")  # fmt: skip
    output = run("examples/identification_monte_carlo.py", *args)
    assert "friction_rms_rel per axis" in output
    from obr_pin.experiment.campaign import Task, saved_results

    (result,) = saved_results([Task("seed0002", len, ())], out_dir=out / "results")
    assert result["calibration_reused"] and result["frf_axes"] == [4]
    (first,) = saved_results([Task("seed0002", len, ())], out_dir=calibrations / "results")
    assert result["calibrated_tip_rms_mm"] == first["calibrated_tip_rms_mm"]
    summary = json.loads((out / "summary.json").read_text())
    for name in ("friction_rms_rel_max", "frf_freq_rel_err_max", "heldout_identified_over_nominal"):
        assert summary[name]["met"] == 1, (name, summary[name])
    stamp = (out / "results" / "seed0002.json").stat().st_mtime_ns
    run("examples/identification_monte_carlo.py", *args)
    assert (out / "results" / "seed0002.json").stat().st_mtime_ns == stamp  # resumed


def test_calibration_monte_carlo_refuses_bad_counts(tmp_path) -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples/calibration_monte_carlo.py"), "--seeds", "0", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert result.returncode == 1 and "--seeds must be >= 1" in result.stderr
