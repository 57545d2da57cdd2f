"""The human sharing the workspace: a capsule chain, scripted scenarios, random motions."""

from .model import ARM_JOINTS, CAPSULE_NAMES, COORDINATES, Anthropometry, HumanModel
from .random_motion import random_scenario, random_scenario_spec
from .scenario import (
    PHYSICAL_LIMITS,
    HumanBounds,
    HumanState,
    Scenario,
    load_scenario,
    scenario_from_dict,
    scenario_names,
)

__all__ = [
    "ARM_JOINTS", "CAPSULE_NAMES", "COORDINATES", "Anthropometry", "HumanModel",
    "PHYSICAL_LIMITS", "HumanBounds", "HumanState", "Scenario", "load_scenario",
    "scenario_from_dict", "scenario_names", "random_scenario", "random_scenario_spec",
]
