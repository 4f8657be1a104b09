"""The FRF identification on the simulated robot, graded afterwards against the truth's
linearisation at the pose the runs held (obr_pin.grading.frf); the same recordings without
their truth files give the same estimates.

The rig: ``Plant(as_built(seed), substeps=4)``; the 1 ms step alone puts the ~110 Hz tendon modes
2 % high (obr_pin.sim.mechanics), most of the 3 % aim. Aim (issue 10): fitted antiresonance and
resonance frequencies within 3 % of the truth's, every axis, any seed, quick protocol.
"""

from __future__ import annotations

import functools
import json
import shutil

import numpy as np
import pytest

from obr_pin.experiment.campaign import RecordingSet
from obr_pin.grading.frf import grade_frf, held_linearisation, truth_modes, truth_pose
from obr_pin.identification.frf import frequency_response
from obr_pin.identification.frf_identify import identify_frf
from obr_pin.identification.frf_plots import write_frf_plots
from obr_pin.identification.frf_protocol import FrfProtocol
from obr_pin.identification.tf_fit import fit_transfer_function
from obr_pin.sim import Plant, as_built
from obr_pin.sim.parameters import THESIS_ANTIRESONANCE_HZ

AIM = 0.03  # issue 10: FRF frequencies within 3 %


def _identify(seed, axes, out_dir, **options):
    params = as_built(seed=seed)
    conversion = Plant(params).design_conversion()
    models, report = identify_frf(
        functools.partial(Plant, params, substeps=4), conversion, protocol=FrfProtocol.quick(), axes=axes,
        out_dir=out_dir, progress=False, **options,
    )  # fmt: skip
    return params, models, report


def test_quick_protocol_on_a_back_axis_meets_the_aim_and_needs_no_truth(tmp_path):
    params, models, report = _identify(5, (4,), tmp_path / "recordings", scheduler="serial")
    grade = grade_frf(models, params, models[4].recordings)
    assert grade["frf_freq_rel_err_max"] <= AIM, grade
    assert report["axes"]["4"]["model_2_4"]["stable"]
    json.dumps(report)  # the report is JSON as it stands
    # the same recordings, truth files gone: the same estimates, bit for bit
    blind = tmp_path / "blind"
    blind.mkdir()
    for path in models[4].recordings:
        shutil.copy(path, blind / path.name)
    assert not list(blind.glob("*.truth.npz")) and list((tmp_path / "recordings").glob("*.truth.npz"))
    again = frequency_response(RecordingSet(sorted(blind.glob("frf-axis4-*.npz"))))
    np.testing.assert_array_equal(again.response, models[4].response.response)
    refit = fit_transfer_function(again)
    assert refit.antiresonance.frequency_hz == models[4].model.antiresonance.frequency_hz
    assert refit.resonance.frequency_hz == models[4].model.resonance.frequency_hz
    files = write_frf_plots(models, tmp_path / "plots")
    assert [f.name for f in files] == ["frf_axis4.png", "frf_all_axes.png"]
    assert all(f.stat().st_size > 10_000 for f in files)


def test_a_stable_refinement_that_diverged_meets_the_aim(tmp_path):
    """Seed 4's axis 5 through its quick calibration's conversion (as examples/identify.py runs it):
    the stable refinement's factor coefficients (x^2 + e^p x + e^q) ran away and math.exp
    overflowed (an OverflowError escaped the library); bounded to e^20 of their start, the fit
    converges and meets the aim."""
    from obr_pin.identification import CALIBRATION_LAYOUT
    from obr_pin.identification.chain import calibrate
    from obr_pin.sim import nominal

    params = as_built(seed=4)
    calibration, _ = calibrate(
        Plant(params, seed=4, layout=CALIBRATION_LAYOUT), nominal=nominal(), quick=True, out_dir=tmp_path / "cal"
    )
    models, _ = identify_frf(
        functools.partial(Plant, params, substeps=4), calibration.conversion, quick=True, axes=(5,),
        out_dir=tmp_path / "recordings", scheduler="serial", progress=False, nominal_parameters=nominal(),
    )  # fmt: skip
    grade = grade_frf(models, params, models[5].recordings)
    assert grade["frf_freq_rel_err_max"] <= AIM, grade


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12, 13])
def test_quick_protocol_on_every_axis_meets_the_aim(tmp_path, seed):
    params, models, _ = _identify(seed, (1, 2, 3, 4, 5), tmp_path / "recordings", workers=2)
    grade = grade_frf(models, params, RecordingSet([p for m in models.values() for p in m.recordings]))
    assert grade["frf_freq_rel_err_max"] <= AIM, grade
    for model in models.values():
        assert model.model.stable
        assert model.model.jacobian_condition < 1e3  # the 2/4 model: well conditioned
    # quoting the thesis's antiresonances (30/12 Hz) misses this seed's truth by more than the aim
    misses = []
    for axis in range(1, 6):
        entries = [p for p in models[axis].recordings]
        linear = held_linearisation(params, truth_pose(entries), axis=axis)
        misses.append(abs(THESIS_ANTIRESONANCE_HZ[axis - 1] / truth_modes(linear, axis).antiresonance_hz - 1))
    assert max(misses) > AIM
