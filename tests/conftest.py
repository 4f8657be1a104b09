"""Shared fixtures: the robots (built once per session) and seeded configuration samplers."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import obr_pin
from obr_pin.closed_loop import ClosedLoopModel, constraint_from_frames
from obr_pin.sampling import random_thetas
from obr_pin.sim import PlantParameters, as_built, nominal


@pytest.fixture(scope="session")
def robot() -> obr_pin.Robot:
    return obr_pin.load()


@pytest.fixture(scope="session")
def sabir() -> obr_pin.Robot:
    return obr_pin.load("sabir")


@pytest.fixture(scope="session")
def offset_robot() -> obr_pin.Robot:
    """OBR with a needle mounting offset of (0.8, -1.2) deg about the syringe x and y axes."""
    return obr_pin.load(needle_offset_x=np.deg2rad(0.8), needle_offset_y=np.deg2rad(-1.2))


@pytest.fixture(scope="session")
def built() -> PlantParameters:
    """One drawn robot for the simulator tests (graded tests draw several seeds themselves)."""
    return as_built(seed=3)


@pytest.fixture(scope="session")
def design_robot() -> obr_pin.Robot:
    """The design robot (nominal parameters), what a controller believes before calibration."""
    return obr_pin.load(**dict(nominal().load_arguments))


def sample_thetas(robot: obr_pin.Robot, rng: np.random.Generator, count: int) -> np.ndarray:
    """``count`` seeded configurations the robot can take (see obr_pin.sampling.random_thetas)."""
    return random_thetas(robot, count, seed=rng)


def example_robot_urdf(relative: str) -> Path:
    """Path of a URDF shipped by the example-robot-data wheel (it has no Python loader since 6.0)."""
    distribution = importlib.metadata.distribution("example-robot-data")
    for file in distribution.files or []:
        if str(file).endswith(relative):
            return Path(str(distribution.locate_file(file)))
    raise FileNotFoundError(relative)


def pinned_ur5() -> tuple[ClosedLoopModel, np.ndarray]:
    """A UR5 whose tool flange is held at the point it has at q0 (the wrist actuated, the arm
    passive): a generic 3-DOF closed chain, and q0 (6,) [rad]."""
    model = pin.buildModelFromUrdf(str(example_robot_urdf("ur_description/urdf/ur5_robot.urdf")))
    q0 = np.array([0.3, -1.2, 1.5, -1.0, -1.4, 0.2])
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    tool = model.getFrameId("tool0")
    model.addFrame(
        pin.Frame("anchor", 0, 0, pin.SE3(np.eye(3), data.oMf[tool].translation.copy()), pin.FrameType.OP_FRAME)
    )
    loop = ClosedLoopModel(
        model, [constraint_from_frames(model, "anchor", "tool0", pin.ContactType.CONTACT_3D)], [3, 4, 5]
    )
    return loop, q0
