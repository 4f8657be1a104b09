"""The simulated OBR (the plant): parameter sets, friction, the plant, its log, motion capture."""

from obr_pin.sim.friction import DriveFriction
from obr_pin.sim.linear import LinearisedPlant, collocated_frf, linearise
from obr_pin.sim.log import Log
from obr_pin.sim.mocap import MotionCapture, MotionCaptureRecording
from obr_pin.sim.parameters import PlantParameters, as_built, nominal
from obr_pin.sim.plant import Controller, Plant

__all__ = [
    "Controller",
    "DriveFriction",
    "LinearisedPlant",
    "Log",
    "MotionCapture",
    "MotionCaptureRecording",
    "Plant",
    "PlantParameters",
    "as_built",
    "collocated_frf",
    "linearise",
    "nominal",
]
