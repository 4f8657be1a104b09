"""The design analyses of thesis ch. III: link bending and actuator torques (the workspace: test_workspace.py)."""

from __future__ import annotations

import numpy as np
import pytest

import obr_pin
from obr_pin.design import axis3_sweep_study, cantilever_deflection, circle_study, link_bending_study
from obr_pin.design.bending import ALUMINIUM_6063_E
from obr_pin.errors import InputError


def test_cantilever_formula_and_thickness_scaling() -> None:
    beam = cantilever_deflection(1.0, 0.2, 0.02, 0.004)
    second_moment = 0.02 * 0.004**3 / 12
    assert beam.bending == pytest.approx(0.2**3 / (3 * ALUMINIUM_6063_E * second_moment), rel=1e-12)
    assert beam.shear < 1e-3 * beam.bending  # a slender link: shear is negligible
    thin = cantilever_deflection(1.0, 0.2, 0.02, 0.003)
    assert thin.bending / beam.bending == pytest.approx((4 / 3) ** 3, rel=1e-12)
    with pytest.raises(InputError):
        cantilever_deflection(1.0, 0.2, 0.0, 0.004)


def test_link_bending_against_the_thesis_fem() -> None:
    rows = {row["thickness_mm"]: row for row in link_bending_study()}
    # the 20 mm wide model link is softer than the FEM's; the FEM's numbers mean a 27-29 mm wide beam
    assert rows[4.0]["model_mm"] == pytest.approx(0.363, abs=0.001)
    assert rows[3.0]["model_mm"] == pytest.approx(0.860, abs=0.001)
    for row in rows.values():
        assert 26.0 < row["width_matching_fem_mm"] < 30.0
    # both halve the deflection from 3 to 4 mm, as the thesis says (model 0.42, FEM 0.45)
    assert rows[4.0]["model_mm"] / rows[3.0]["model_mm"] == pytest.approx(0.42, abs=0.01)
    # and a wider link bends less in proportion
    wide = {row["thickness_mm"]: row for row in link_bending_study(width=0.04)}
    assert wide[4.0]["model_mm"] == pytest.approx(rows[4.0]["model_mm"] / 2, rel=1e-3)


@pytest.fixture(scope="module")
def stages() -> tuple[obr_pin.Robot, obr_pin.Robot]:
    return obr_pin.load(build="front", rotor_as_armature=False), obr_pin.load(build="back", rotor_as_armature=False)


def test_circle_trajectory_is_the_circle(stages) -> None:
    front, _ = stages
    study = circle_study(front, radius=0.01, samples=128)
    centre = front.end_effector(front.home)
    for theta in study.theta[::16]:
        point = front.end_effector(theta)
        assert np.hypot(point[0] - centre[0], point[1] - centre[1]) == pytest.approx(0.01, abs=1e-9)
    # the spectral derivative is the derivative: compare with central differences of the path
    dt = study.t[1] - study.t[0]
    numeric = (np.roll(study.theta, -1, axis=0) - np.roll(study.theta, 1, axis=0)) / (2 * dt)
    np.testing.assert_allclose(study.dtheta, numeric, rtol=0, atol=0.01 * np.max(np.abs(study.dtheta)))


def test_circle_torques_are_gravity_plus_an_inertial_part_growing_with_the_radius(stages) -> None:
    front, back = stages
    for robot in (front, back):
        small, large = circle_study(robot, radius=0.002), circle_study(robot, radius=0.004)
        gravity = np.array([robot.gravity_torque(t) for t in small.theta])
        inertial_small = np.max(np.abs(small.tau - gravity), axis=0)
        gravity_large = np.array([robot.gravity_torque(t) for t in large.theta])
        inertial_large = np.max(np.abs(large.tau - gravity_large), axis=0)
        active = inertial_small > 1e-3
        # inertial torque ~ r w^2 for small radii (centripetal terms add r^2)
        np.testing.assert_allclose(inertial_large[active] / inertial_small[active], 2.0, rtol=0.05)


def test_front_peak_is_the_thesis_order_and_the_rhombus_must_reach(stages) -> None:
    front, _ = stages
    study = circle_study(front, radius=0.005)
    # thesis: about 250 mN m on the front axes; here 0.27 N m with a 5 mm circle (chosen radius)
    assert 0.2 < np.max(study.peak) < 0.35
    assert np.all(study.safety_factor > 3.0)  # RE 30s at the design ratio
    with pytest.raises(InputError):
        circle_study(front, radius=1.0)  # a metre-wide circle is out of reach


def test_axis3_sweep_at_the_printed_5_hz_is_impossible(stages) -> None:
    _, back = stages
    printed = axis3_sweep_study(back)  # +-50 deg at 5 Hz, as printed
    slow = axis3_sweep_study(back, frequency=0.5)
    # M33 ~ 0.063 kg m^2 times 0.87 rad x (10 pi rad/s)^2 = 53 N m, not the thesis's 500 mN m
    assert printed.peak[0] > 40.0
    assert 0.1 < slow.peak[0] < 1.0


def test_longer_links_need_more_torque() -> None:
    short = obr_pin.load(build="front", rotor_as_armature=False)
    long = obr_pin.load(build="front", rotor_as_armature=False, l_f=0.25)
    assert np.all(circle_study(long, radius=0.005).peak > circle_study(short, radius=0.005).peak)


def test_studies_check_their_robot() -> None:
    with pytest.raises(InputError, match="one-stage"):
        circle_study(obr_pin.load(), radius=0.005)
    with pytest.raises(InputError, match="build='back'"):
        axis3_sweep_study(obr_pin.load(build="front"))
