"""Simulation: the PyBullet world (arm + hand, soft tissue, wrist F/T and force plate) and
the execution of a plan under the controller. PyBullet is imported when a world is built."""

from massage_opt.sim.log import RunLog, load_run_log
from massage_opt.sim.run import simulate, tissue_bounds
from massage_opt.sim.sensors import ForcePlate, ForceSample, WristSensor
from massage_opt.sim.skin import SkinSurface
from massage_opt.sim.tissue import PatchState, TissueLayer, TissueModel
from massage_opt.sim.world import TISSUE_MODELS, StepResult, World

__all__ = [
    "ForcePlate",
    "ForceSample",
    "PatchState",
    "RunLog",
    "SkinSurface",
    "StepResult",
    "TISSUE_MODELS",
    "TissueLayer",
    "TissueModel",
    "World",
    "WristSensor",
    "load_run_log",
    "simulate",
    "tissue_bounds",
]
