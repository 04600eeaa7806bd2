"""cometh's 49-DOF biomechanical body model (our own; not BSM), built into Pinocchio."""

from cometh.model.body import ROOT_DOFS, BodyModel, Kinematics, LandmarkSet, fk_many
from cometh.model.definition import ModelDefinition, load_definition
from cometh.model.height import HeightEstimate, HeightEstimator, bone_lengths, estimate_height
from cometh.model.urdf import to_urdf

__all__ = [
    "ROOT_DOFS",
    "BodyModel",
    "HeightEstimate",
    "HeightEstimator",
    "Kinematics",
    "LandmarkSet",
    "ModelDefinition",
    "bone_lengths",
    "estimate_height",
    "fk_many",
    "load_definition",
    "to_urdf",
]
