"""The multi-camera RGB-D scene simulator (docs/simulator.md).

``simulate(config, seed, out_dir)`` writes what edge devices would send
(``measurements.jsonl``, ``rig.json``), the truth (``groundtruth.jsonl``), evaluation
labels (``labels.jsonl``) and the record of every parameter (``scene.json``).
"""

from cometh.sim.config import PRESETS, SimConfig, preset
from cometh.sim.describe import CameraStats, SceneDescription, describe, format_description
from cometh.sim.overrides import apply_overrides, config_to_obj, load_config, parameter_table
from cometh.sim.scene import Scene, SceneSummary, build_scene, simulate, write_scene

__all__ = [
    "PRESETS",
    "CameraStats",
    "Scene",
    "SceneDescription",
    "SceneSummary",
    "SimConfig",
    "apply_overrides",
    "build_scene",
    "config_to_obj",
    "describe",
    "format_description",
    "load_config",
    "parameter_table",
    "preset",
    "simulate",
    "write_scene",
]
