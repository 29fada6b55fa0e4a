"""Simulation: the PyBullet world (arm + hand, soft tissue, wrist F/T and force plate) and
the execution of a plan under the controller. PyBullet is imported when a world is built."""

from .run import RunLog, prepare_trajectory, simulate
from .sensors import ForcePlate, ForceSample, WristSensor
from .tissue import PatchState, TissueLayer
from .world import StepResult, World

__all__ = [
    "ForcePlate",
    "ForceSample",
    "PatchState",
    "RunLog",
    "StepResult",
    "TissueLayer",
    "World",
    "WristSensor",
    "prepare_trajectory",
    "simulate",
]
