"""Capsule geometry: closest points, signed distances and swept volumes (numpy)."""

from .capsules import (
    CapsuleDistance,
    capsule_distance,
    pairwise_capsule_distance,
    point_segment_distance,
    segment_closest_points,
)
from .compiled import (
    PairwiseCapsuleDistance,
    axis_distances_sx,
    fast_pairwise_capsule_distance,
)
from .compiled_swept import CompiledSweptCapsules, fast_swept_capsules
from .swept import SweptCapsules, reach_bound, row_norms, swept_capsules

__all__ = [
    "CapsuleDistance",
    "capsule_distance",
    "pairwise_capsule_distance",
    "PairwiseCapsuleDistance",
    "axis_distances_sx",
    "fast_pairwise_capsule_distance",
    "CompiledSweptCapsules",
    "fast_swept_capsules",
    "point_segment_distance",
    "segment_closest_points",
    "SweptCapsules",
    "reach_bound",
    "row_norms",
    "swept_capsules",
]
