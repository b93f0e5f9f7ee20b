"""Shapes: Procrustes alignment, point distribution models, Active Shape Model search."""

from .pdm import PointDistributionModel, SimilarityTransform, align_shapes_similarity
from .procrustes import GeneralizedProcrustes, RigidTransform, align_shapes

__all__ = ["RigidTransform", "SimilarityTransform", "align_shapes", "align_shapes_similarity",
           "GeneralizedProcrustes", "PointDistributionModel"]
