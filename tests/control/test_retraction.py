"""The retraction plan (obr_pin.control.retraction): along the needle's own axis, its outcomes once each."""

from __future__ import annotations

import numpy as np
import pytest

from obr_pin.control.belief import Belief
from obr_pin.control.retraction import Retraction


@pytest.fixture(scope="module")
def robot():
    return Belief.design().robot


def _plan(robot, *, distance: float = 0.005, duration: float = 0.2, abort: float = 1e-3) -> Retraction:
    start = robot.home.copy()
    direction = robot.needle_direction(start)
    return Retraction(robot, 0.0, start, start.copy(), direction, distance, duration, 1e-3, 1, abort)


def test_the_tip_goes_back_along_the_needle_by_the_distance(robot) -> None:
    plan = _plan(robot)
    tip0 = robot.needle_tip(plan.start)
    news = []
    for k in range(1, 260):
        reference, event, _ = plan.step(k * 1e-3, plan.theta.copy(), tick=k, columns=range(5))  # a perfect follower
        news.append(event)
    moved = robot.needle_tip(reference.theta) - tip0
    # resolved rates integrated at 1 kHz along a 5 mm line: the line's curvature in theta costs microns
    np.testing.assert_allclose(moved, -0.005 * plan.direction, atol=2e-5)
    np.testing.assert_allclose(robot.needle_direction(reference.theta), plan.direction, atol=1e-3)
    assert news.count("retracted") == 1 and "held" not in news and plan.done


def test_a_robot_that_does_not_follow_makes_the_plan_hold_where_it_is(robot) -> None:
    plan = _plan(robot, abort=1e-4)
    stuck = plan.start + np.array([0.0, 0.0, 0.0, 0.0, 0.01])  # the reading 10 mrad off on axis 5
    reference, event, lag = plan.step(1e-3, stuck, tick=1, columns=range(5))
    assert event == "held" and lag > 1e-4 and plan.held
    np.testing.assert_allclose(reference.theta, stuck)
    again, event, _ = plan.step(2e-3, stuck, tick=2, columns=range(5))
    assert event is None and np.array_equal(again.theta, stuck)


def test_an_excluded_axis_is_left_alone_and_a_holding_plan_holds(robot) -> None:
    plan = _plan(robot)
    for k in range(1, 50):
        reference, _, _ = plan.step(k * 1e-3, plan.theta.copy(), tick=k, columns=(0, 1, 2, 3))
    assert reference.theta[4] == plan.start[4] and np.any(reference.theta[:4] != plan.start[:4])
    holding = Retraction.holding(robot, robot.home, period=1e-3)
    reference, event, _ = holding.step(1.0, robot.home + 0.1, tick=1, columns=range(5))
    assert event is None and np.array_equal(reference.theta, robot.home)
