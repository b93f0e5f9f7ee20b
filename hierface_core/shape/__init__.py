"""Shapes: Procrustes alignment, point distribution models, Active Shape Model search."""

from .procrustes import RigidTransform, align_shapes, GeneralizedProcrustes
from .pdm import PointDistributionModel

__all__ = ["RigidTransform", "align_shapes", "GeneralizedProcrustes", "PointDistributionModel"]
