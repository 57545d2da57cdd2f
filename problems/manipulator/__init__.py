"""The paper's manipulator instance: three-mode hybrid MPC around a walking human.

Casalino, Rocco and Prandini, "Hybrid control of manipulators in human-robot coexistence
scenarios", built on the generic layer (``toolbox``) and the models (``robots``).
"""

from .config import ControllerConfig, ISOConfig
from .controllers import (
    CONTROLLERS,
    BaselineController,
    HybridController,
    NominalController,
    SSMController,
)
from .hybrid_model import manipulator_cost, manipulator_mpc, manipulator_system
from .run import run

__all__ = ["ControllerConfig", "ISOConfig", "CONTROLLERS", "HybridController",
           "BaselineController", "SSMController", "NominalController", "manipulator_system",
           "manipulator_cost", "manipulator_mpc", "run"]
