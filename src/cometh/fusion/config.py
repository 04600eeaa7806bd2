"""Configuration of the COMETH fuser: every constant, documented, with its default.

Defaults follow the paper (Martini et al. 2025, section 4.4) where it gives a value:
Δ = 0.07 s, at most 100 IK iterations, Λ = D = identity (as the ``weighting="identity"``
option), γ = 1. Where our measurements showed a better value the field says so.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Literal, TypeVar

from cometh.errors import ConfigError
from cometh.model.conventions import convention_names

__all__ = ["FusionConfig", "coerce_config"]

C = TypeVar("C")


def coerce_config(cls: type[C], config: object) -> C:
    """The one config coercion of every fuser: ``config`` itself if it is a ``cls``, a
    ``cls`` built from a mapping of its fields, or the defaults for ``None``.

    Raises:
        ConfigError: an unknown field (listing the valid ones), a bad value, or a config
            of another type.
    """
    if config is None:
        return cls()
    if isinstance(config, cls):
        return config
    if isinstance(config, Mapping):
        names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        bad = sorted(str(k) for k in config if k not in names)
        if bad:
            raise ConfigError(
                f"unknown {cls.__name__} field(s) {bad}; valid: {', '.join(sorted(names))}"
            )
        try:
            return cls(**dict(config))
        except TypeError as exc:
            raise ConfigError(f"bad {cls.__name__}: {exc}") from None
    raise ConfigError(
        f"config must be a {cls.__name__}, a dict of its fields or None, "
        f"got {type(config).__name__}"
    )


Weighting = Literal["noise", "identity"]
QPSolver = Literal["active-set", "daqp"]


@dataclass(frozen=True)
class FusionConfig:
    """Every tunable constant of :class:`cometh.Aggregator`.

    Synchronisation (paper 3.1):
        sync_window_s: Δ; a message is fused at tick t_a if ``t_a - Δ < t ≤ t_a`` (0.07).
        max_clock_jump_s: a timestamp this far from the last tick is a clock jump and is
            rejected with a log line (s).
        queue_size: at most this many messages wait in the queue (oldest dropped).
        inbox_size: at most this many messages submitted from other threads wait for the
            next tick (further ones are dropped and counted).
        max_coordinate_m: a message with a coordinate beyond this (m) is dropped as out of
            range (a unit error, e.g. millimetres, or garbage).
    Pre-processing (3.1):
        min_keypoints: k; detections with fewer valid keypoints are dropped (paper: k).
        max_range_m: keypoints farther than this from their camera are dropped when the
            rig gives the camera position and no per-device ``max_range_m`` (4.5 m,
            Kinect v2's useful range).
        range_scale: multiplies every range limit (rig ``max_range_m`` or the field
            above); beyond the nominal range depth is noisier but not useless, and the
            noise weights already discount it.
        min_confidence: keypoints with a lower confidence are dropped.
        surface_correction_scale: multiplies the ``surface_correction`` of every device of
            the rig (its keypoints are pushed away from the camera by the body model's
            joint depths below the skin, :mod:`cometh.fusion.preprocess`); 0 turns the
            correction off for all.
        surface_prior_sd: the spread of people's scale of those depths: each body learns
            its own from the disagreement of the views that see it
            (:mod:`cometh.fusion.surface`); 0: the table depths as they are.
        surface_keypoint_sd: the spread of a keypoint's scale around its body's.
        surface_noise_m: per-axis keypoint noise assumed by that estimate.
        occlusion_margin_m: a reading of a keypoint that a confirmed body's predicted pose
            hides from its camera (a device with a surface correction), more than this in
            front of the predicted depth and not more than this in front of the occluder,
            is the occluder's surface; it is moved along its ray to the predicted depth
            (:mod:`cometh.fusion.occlusion`); 0 turns this off.
    Association (3.2):
        association_cost: the per-pair statistic of the keypoint distances between a
            detection and a body's predicted pose by which the Hungarian ranks the pairs
            the gate lets through: ``"quantile"`` (default; the ``association_quantile``
            quantile) or the paper's ``"kappa2"`` (second smallest;
            :mod:`cometh.fusion.association`).
        gate_m: a detection is assigned to a body only if its κ₂ cost (second-smallest
            keypoint distance to the body's predicted pose) and, with the ``"quantile"``
            statistic, that quantile are below this; among the pairs it lets through the
            Hungarian minimises ``association_cost``.
        close_gate_ratio, close_gate_floor_m: with the ``"quantile"`` statistic, the gate
            of a body whose nearest other body (pelvis centres, horizontal) is ``d`` away
            is ``clip(close_gate_ratio · d, close_gate_floor_m, gate_m)`` on the quantile:
            it tightens when two bodies are close (:func:`cometh.fusion.association.
            close_gates`); ratio 0, the default, turns it off. At 0.7 it cut wrong
            transfers by a fifth on the identity benchmark but gave more new ids and a
            little less HOTA (BENCHMARKS.md, "Identities").
        new_body_gate_m: unassigned detections of different devices closer than this
            (same cost) are one new person.
        birth_exclusion_m: an unassigned detection whose association cost to an existing
            body is below this starts no new body (a stray view of a tracked person is not
            a new person; two people's κ₂ cost rarely falls below it).
        confirm_hits: a tentative body is confirmed after this many ticks with a detection,
            if two devices saw it or, when only one did, other devices whose view (rig
            intrinsics and range) holds it missed it at most ``ghost_ratio`` times as often
            as it was seen: a false detection of one camera is not confirmed.
        ghost_ratio: see ``confirm_hits``.
        tentative_timeout_s: a tentative body unseen this long is deleted.
        coast_timeout_s: a confirmed body unseen this long is deleted (it coasts on the
            Kalman prediction until then).
        output_tentative: whether tentative bodies appear in frames.
        hide_missed_s: a confirmed body that a device which should see it (in its view,
            nobody in front) has not detected for this long is not output (it has left;
            it coasts on until ``coast_timeout_s``, for re-identification).
        duplicate_merge_m: two bodies whose predicted poses are closer than this (mean
            keypoint distance) are one person; the younger is deleted, unless
        duplicate_apart_s: one device saw the two apart (each got its own detection of one
            message) within this long: two people in contact are not a duplicate.
    Identities (:mod:`cometh.fusion.identity`, docs/fusion.md "Identities"):
        ambiguity_margin_m: a detection whose cost to a second body is within this of its
            cost to its own adds nothing to either's identity evidence (calibration,
            bone lengths, appearance).
        evidence_window: ticks of identity evidence (position, bone lengths) per body.
        descriptor_weight: weight of a tick's appearance descriptors (their mean) in a
            body's running appearance (a normalised exponential mean,
            :func:`cometh.fusion.appearance.blend`); the appearance enters the encounter
            decisions and re-identification by cosine similarity.
        encounter_m: bodies whose pelvis centres come closer than this (horizontal) open
            an encounter; it lasts while they stay within 1.25 times this.
        encounter_settle_s: once apart this long, the evidence from before and after the
            encounter decides who is who (a swap made during it is undone);
        encounter_max_s: an encounter lasting longer is dropped undecided (motion
            extrapolated that far tells nothing); so is one of more than two bodies.
        encounter_margin: a permutation of the ids replaces keeping them only when its
            cost (:mod:`cometh.fusion.encounters`) is lower by more than this.
        reid_window_s: a confirmed body deleted unseen keeps its signature this long;
        reid_walk_speed_mps: the walking speed of its reachability gate.
        reid_min_tracked_s: only bodies tracked this long (birth to last detection)
            leave a signature: a ghost's would compete with the real person's.
        reid_shape_gate: without appearance descriptors, the largest shape distance
            (mean reduced χ², :func:`cometh.fusion.gallery.shape_distance`) of a lost
            body's match (4 with descriptors);
        reid_crowd_m: and no lost body's id goes to a new body within this of a tracked,
            recently seen one (a re-birth of that person is likelier than a return),
        reid_precision: nor, when anyone else is tracked or lost, before the new body's
            proportions are known to this relative standard error (median over
            proportions; it is retried meanwhile).
        reid_descriptor_gate: with appearance descriptors, the least cosine similarity
            of a lost body's match (the simulator's clothing histograms: same person
            0.89 on average, 5th percentile 0.79; two people 0.33, 95th percentile 0.64).
        reid_coast_s: a confirmed body unseen this long may be handed over to a new body
            that matches it (the new body takes its id, the coasting one is deleted).
        reid_grace_s: a new body whose re-identification was ambiguous, or failed only
            on shape (its own proportions are still few samples), is tried again for
            this long after its confirmation (its id may then change once);
        reid_hold_s: for the first this long of that, it is retried every tick and not
            output (a returning person appears a little later rather than under a
            new id that changes).
    Calibration and outliers (3.3.1; :mod:`cometh.model.calibration`):
        calibration_window: samples kept per body proportion (bounded memory; an even
            number): an evenly thinned sample of the person's whole stream.
        calibration_prior_weight: multiplies the precision of the anthropometric prior
            of every proportion (the model file's spreads; 0: the measurements alone).
            The prior replaces the paper's hard ±5 % clip of per-bone scales.
        bone_tolerance: a measured bone differing from the body's calibrated one by more
            than this fraction (and ``bone_tolerance_m``) removes its worse keypoint.
        bone_tolerance_m: absolute floor of that test, m.
        keypoint_gate_m: keypoints farther than this from the body's prediction are
            outliers once the body is confirmed.
        keypoint_gate_patience: a keypoint detected but gated in this many ticks in a
            row is let through (and left out of the swap test) until one of its
            detections is used again: its prediction is then what is wrong, and the gate
            would lock it in (measured: ankles 30 cm high for the rest of a scene).
        swap_margin: a detection is un-swapped left/right when the swapped assignment
            costs less than ``swap_margin`` times the direct one.
    Inverse kinematics (3.3.2, equations 4-5):
        ik_max_iterations: iteration cap (100, paper).
        ik_tolerance_m: the squared residual has converged when an iteration lowers the
            weighted RMS keypoint residual by less than this (m).
        ik_model_stop: also stop when the reached residual matches the linearised model's
            prediction to within ``ik_tolerance_m`` (one QP per tick in most ticks).
        damping: Λ = damping · I on the step ``dq`` (1.0 in the paper).
        ik_prior: weight (1/rad²) of a prior ``‖q − q_pred‖²`` centred on the Kalman
            prediction; keeps weakly observed DOFs (e.g. a hip's rotation with a straight
            knee) from following noise. Keypoint weights are in 1/m² (see ``weighting``).
        gamma: γ of the position-limit barrier ``γ(q_L - q) ≤ dq ≤ γ(q_U - q)`` (1.0).
        velocity_limit_scale: multiplies the model's velocity limits (paper table 1 gives
            5th/95th percentiles of everyday motion, exceeded by walking; >1 lets the
            fit follow fast limbs).
        weighting: ``"noise"`` weights each target by confidence / σ(d)², σ(d) =
            ``noise_sigma0_m + noise_k * d²`` with d its camera distance;
            ``"identity"`` is the paper's D = I.
        noise_sigma0_m, noise_k_per_m: the depth-noise model of the weights.
        qp_solver: ``"active-set"`` solves every body's QP of a tick as one batch,
            warm-started from the body's previous active set (DAQP only as a fallback);
            ``"daqp"`` calls DAQP once per body (the paper's stack). Both give the exact
            QP solution; the first is faster (BENCHMARKS.md).
    State observer (3.3.3, equations 6-11):
        kf_process_noise: Σ = this · I per DOF for a step of 1/30 s, scaled in proportion
            to the real dt of each step (the paper uses 0.5; 2.0 follows fast limbs better
            in our measurements, BENCHMARKS.md).
        kf_measurement_noise: R (1.0, paper); with ``kf_adaptive`` a scale on the IK's
            own per-DOF variance instead.
        kf_adaptive: R_i = kf_measurement_noise / I_ii with I the IK's information
            matrix (its diagonal), so well-observed DOFs follow the fit and weakly observed
            ones are smoothed; False is the paper's constant R.
    Keypoint conventions (:mod:`cometh.model.conventions`, docs/model.md):
        keypoint_convention: where the keypoints of devices whose rig entry names no
            ``keypoint_convention`` sit relative to the model's joint centres
            (``"joint_centres"``, ``"coco"``, ``"panoptic"``, ``"h36m"``).
        output_convention: the convention of the output keypoints; empty: the
            ``keypoint_convention``.
    Output:
        layout: keypoint layout of the output bodies.
        default_height_m: stature assumed until bones are measured.
    Run time:
        strict: re-raise any unexpected error of a tick instead of containing it (logged,
            counted in ``stats.tick_errors``, the tick's update discarded). For tests and
            debugging; the environment variable ``COMETH_STRICT=1`` turns it on too.
        warm_up: when the aggregator is built, run a short synthetic stream through a
            throwaway one (:mod:`cometh.fusion.warmup`), so that the compiled kernels are
            loaded before the first tick instead of on the first ticks (~0.5 s) and the
            first QP fallback (~40 ms).
    """

    sync_window_s: float = 0.07
    max_clock_jump_s: float = 60.0
    queue_size: int = 10_000
    inbox_size: int = 100_000
    max_coordinate_m: float = 1e4
    min_keypoints: int = 4
    max_range_m: float = 4.5
    range_scale: float = 1.6
    min_confidence: float = 0.0
    surface_correction_scale: float = 1.0
    surface_prior_sd: float = 0.3
    surface_keypoint_sd: float = 0.15
    surface_noise_m: float = 0.04
    occlusion_margin_m: float = 0.1
    association_cost: str = "quantile"
    association_quantile: float = 0.35
    gate_m: float = 0.6
    close_gate_ratio: float = 0.0
    close_gate_floor_m: float = 0.3
    new_body_gate_m: float = 0.5
    birth_exclusion_m: float = 0.8
    confirm_hits: int = 3
    ghost_ratio: float = 1.0
    tentative_timeout_s: float = 0.3
    coast_timeout_s: float = 1.0
    output_tentative: bool = False
    hide_missed_s: float = 0.5
    duplicate_merge_m: float = 0.25
    duplicate_apart_s: float = 1.0
    ambiguity_margin_m: float = 0.1
    evidence_window: int = 45
    descriptor_weight: float = 0.1
    encounter_m: float = 0.9
    encounter_settle_s: float = 0.6
    encounter_max_s: float = 3.0
    encounter_margin: float = 8.0
    reid_window_s: float = 60.0
    reid_walk_speed_mps: float = 1.8
    reid_coast_s: float = 0.3
    reid_min_tracked_s: float = 2.0
    reid_shape_gate: float = 1.5
    reid_crowd_m: float = 1.0
    reid_precision: float = 0.015
    reid_descriptor_gate: float = 0.75
    reid_grace_s: float = 3.0
    reid_hold_s: float = 0.5
    calibration_window: int = 256
    calibration_prior_weight: float = 1.0
    bone_tolerance: float = 0.25
    bone_tolerance_m: float = 0.08
    keypoint_gate_m: float = 0.5
    keypoint_gate_patience: int = 15
    swap_margin: float = 0.7
    ik_max_iterations: int = 100
    ik_tolerance_m: float = 0.001
    ik_model_stop: bool = True
    damping: float = 1.0
    ik_prior: float = 0.0
    gamma: float = 1.0
    velocity_limit_scale: float = 3.0
    weighting: Weighting = "noise"
    noise_sigma0_m: float = 0.015
    noise_k_per_m: float = 0.004
    qp_solver: QPSolver = "active-set"
    kf_process_noise: float = 2.0
    kf_measurement_noise: float = 1.0
    kf_adaptive: bool = False
    keypoint_convention: str = "joint_centres"
    output_convention: str = ""
    layout: str = "body12"
    default_height_m: float = 1.70
    strict: bool = False
    warm_up: bool = True

    def __post_init__(self) -> None:
        positive = [f.name for f in fields(self) if f.type in ("float", "int")]
        for name in positive:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v == v:
                raise ConfigError(f"config field {name!r} must be a number, got {v!r}")
            zero_ok = ("min_confidence", "min_keypoints", "ik_prior", "calibration_prior_weight",
                       "surface_correction_scale", "close_gate_ratio", "surface_prior_sd",
                       "surface_keypoint_sd", "occlusion_margin_m")  # fmt: skip
            if v < 0 or (v == 0 and name not in zero_ok):
                raise ConfigError(f"config field {name!r} must be positive, got {v!r}")
        for f in fields(self):
            if f.type == "bool" and not isinstance(getattr(self, f.name), bool):
                raise ConfigError(
                    f"config field {f.name!r} must be true or false, got {getattr(self, f.name)!r}"
                )
        for f in fields(self):  # 1 and 1.0 alike (JSON): one compiled kernel per signature
            if f.type == "float":
                object.__setattr__(self, f.name, float(getattr(self, f.name)))
        if self.association_cost not in ("quantile", "kappa2"):
            raise ConfigError("association_cost must be 'quantile' or 'kappa2', got "
                              f"{self.association_cost!r}")  # fmt: skip
        if not 0 < self.association_quantile <= 1:
            raise ConfigError(
                f"association_quantile must lie in (0, 1], got {self.association_quantile}"
            )
        if self.weighting not in ("noise", "identity"):
            raise ConfigError(f"weighting must be 'noise' or 'identity', got {self.weighting!r}")
        if self.qp_solver not in ("active-set", "daqp"):
            raise ConfigError(f"qp_solver must be 'active-set' or 'daqp', got {self.qp_solver!r}")
        if self.calibration_window < 2 or self.calibration_window % 2:
            raise ConfigError(
                f"calibration_window must be an even number >= 2, got {self.calibration_window}"
            )
        for name in ("keypoint_convention", "output_convention"):
            value = getattr(self, name)
            if value == "" and name == "output_convention":
                continue
            if not isinstance(value, str) or value not in convention_names():
                raise ConfigError(f"{name} must be one of {', '.join(convention_names())}; "
                                  f"got {value!r}")  # fmt: skip
        if not -1 <= self.reid_descriptor_gate < 1:
            raise ConfigError(
                f"reid_descriptor_gate must lie in [-1, 1), got {self.reid_descriptor_gate}"
            )
        if not 0 < self.descriptor_weight <= 1:
            raise ConfigError(f"descriptor_weight must lie in (0, 1], got {self.descriptor_weight}")
        if not 0 < self.gamma <= 1:
            raise ConfigError(f"gamma must lie in (0, 1], got {self.gamma}")

    @classmethod
    def from_dict(cls, obj: Mapping[str, Any]) -> FusionConfig:
        """Build from a mapping; unknown keys are an error listing the valid ones."""
        return coerce_config(cls, dict(obj))

    @classmethod
    def load(cls, path: str | Path) -> FusionConfig:
        """Read a JSON config file (any subset of the fields)."""
        try:
            obj = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"cannot read config {path}: {exc}") from None
        if not isinstance(obj, dict):
            raise ConfigError(f"config {path} must hold a JSON object")
        return cls.from_dict(obj)

    def replace(self, **changes: Any) -> FusionConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}
