"""Kinematics of points on robot links: numeric (Pinocchio) and symbolic (CasADi SX).

Generic: every function takes a :class:`pinocchio.Model`; nothing here knows a robot.
"""

from .numeric import (
    frame_placements,
    point_jacobian,
    point_jacobian_local,
    point_positions,
    skew,
)
from .selection import (
    SUPPORTED_ACTUATED_TYPES,
    JointSelection,
    actuated_limits,
    frame_id,
    is_continuous,
    joint_id,
    select_joints,
)
from .symbolic import SymbolicKinematics

__all__ = [
    "JointSelection", "select_joints", "actuated_limits", "joint_id", "frame_id",
    "is_continuous", "SUPPORTED_ACTUATED_TYPES",
    "frame_placements", "point_positions", "point_jacobian", "point_jacobian_local", "skew",
    "SymbolicKinematics",
]
