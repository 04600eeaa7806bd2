"""The simulator's configuration: typed, documented, with the source of every default.

A :class:`SimConfig` is a tree of frozen dataclasses. Every leaf is declared with
:func:`param`, which records its meaning, unit, valid range and **the source of its
default** in the field metadata; :func:`cometh.sim.overrides.parameter_table` turns that
into the table of ``docs/simulator.md`` and of ``cometh simulate --list-params``.

The dataclass defaults are the ``panoptic`` preset (a CMU-Panoptic-like Kinect v2 rig).
:func:`preset` gives the others: ``clean`` (noise only: 2D keypoint and depth-sensor
noise, every other effect off), ``harsh`` (a crowded, badly synchronised edge rig) and
``mocap`` (the ``panoptic`` error model, every person replaying one of the motion files
with the clip's own skeleton: ``motion.replay``), ``crowd`` (seven people with close
encounters, ``min_separation_m`` 0.25 m, noise between ``panoptic`` and ``harsh``) and
``absences`` (people step out by the door and come back, or go where no camera sees).

Per-device parameters live in :class:`DeviceConfig`; ``rate_hz`` and ``camera_model``
are tuples cycled over the devices (``(30, 15)`` alternates), and
``SimConfig.device_overrides`` replaces any :class:`DeviceConfig` field for one device
id, e.g. ``{"cam2": {"rate_hz": [15], "clock_offset_sd_s": 0.05}}``.

Sources are abbreviated as follows (full references in ``docs/simulator.md``):
``issue`` (the simulator issue), ``paper`` (Martini et al., COMETH, 2025),
``notes`` (the layout of the Human3.6M joint-position CSV export, ``docs/simulator.md``),
``coco`` (Lin et al. 2014 and the COCO keypoint
evaluation, per-keypoint sigmas), ``ronchi`` (Ruggero Ronchi & Perona, ICCV 2017,
error taxonomy of multi-person pose estimators), ``khoshelham`` (Khoshelham & Elberink,
Sensors 2012, Kinect depth random error quadratic in distance), ``wasenmuller``
(Wasenmüller & Stricker, ACCV workshops 2016, Kinect v2 flying pixels), ``msdn``
(Kinect for Windows SDK 2.0 documentation), ``bohannon`` (Bohannon, Age Ageing 1997,
comfortable gait speed), ``hall`` (Hall 1966, proxemics) and ``estimate`` (an
engineering choice, to be validated on data).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from cometh.errors import ConfigError, choices
from cometh.sim.device_config import DeviceConfig
from cometh.sim.params import param

__all__ = [
    "PRESETS",
    "DeviceConfig",
    "MotionConfig",
    "PeopleConfig",
    "RigConfig",
    "RoomConfig",
    "SimConfig",
    "param",
    "preset",
]

PRESETS = ("clean", "panoptic", "harsh", "mocap", "crowd", "absences")
"""Names of the built-in presets; ``panoptic`` is the default."""


@dataclass(frozen=True)
class RoomConfig:
    """The capture room: an axis-aligned box centred on the world origin, floor at z = 0."""

    width_m: float = param(
        6.0,
        "Room extent along world x.",
        "issue (about 6 x 6 m, like the CMU Panoptic dome of 5.49 m)",
        unit="m",
        lo=2.0,
        hi=50.0,
    )
    depth_m: float = param(6.0, "Room extent along world y.", "issue", unit="m", lo=2.0, hi=50.0)
    height_m: float = param(
        3.0, "Ceiling height (background depth).", "estimate", unit="m", lo=2.2, hi=20.0
    )
    walk_margin_m: float = param(
        0.6, "People keep this far from the walls.", "estimate", unit="m", lo=0.2, hi=3.0
    )
    door_wall: str = param(
        "south",
        "Wall with the door people enter and leave by.",
        "estimate",
        options=("south", "north", "east", "west"),
    )
    door_offset_m: float = param(
        1.0,
        "Door centre along its wall, from the wall's middle.",
        "estimate",
        unit="m",
        lo=-25.0,
        hi=25.0,
    )


@dataclass(frozen=True)
class RigConfig:
    """Where the cameras go: on the walls, looking inward at the room centre."""

    height_min_m: float = param(
        2.0, "Lowest camera mounting height.", "issue (2-2.5 m)", unit="m", lo=0.5, hi=10.0
    )
    height_max_m: float = param(
        2.5, "Highest camera mounting height.", "issue (2-2.5 m)", unit="m", lo=0.5, hi=10.0
    )
    target_height_m: float = param(
        1.0,
        "Height of the aim point above the room centre.",
        "estimate (mid-body)",
        unit="m",
        lo=0.0,
        hi=3.0,
    )
    wall_inset_m: float = param(
        0.3, "Camera distance inside the walls.", "estimate", unit="m", lo=0.0, hi=2.0
    )
    start_angle_deg: float = param(
        45.0,
        "Bearing of the first camera from the room centre; the others are spread evenly.",
        "estimate",
        unit="deg",
        lo=-360.0,
        hi=360.0,
    )
    aim_jitter_deg: float = param(
        3.0,
        "Random deviation of each camera's aim (pan and tilt).",
        "estimate",
        unit="deg",
        lo=0.0,
        hi=30.0,
    )


@dataclass(frozen=True)
class PeopleConfig:
    """Who is in the room and how they move about."""

    stature_min_m: float = param(
        1.50,
        "Smallest stature (uniform draw; anthropometric people: the lower clip of theirs).",
        "issue (1.50-1.95 m)",
        unit="m",
        lo=1.0,
        hi=2.3,
    )
    stature_max_m: float = param(
        1.95,
        "Largest stature (uniform draw; anthropometric people: the upper clip of theirs).",
        "issue (1.50-1.95 m)",
        unit="m",
        lo=1.0,
        hi=2.3,
    )
    body: str = param(
        "model",
        "How procedural people are built: 'model' (the body model's proportions with "
        "per-segment factors of SD proportion_sd) or 'anthropometric' (a sex, a stature and "
        "every length drawn from anthropometric tables, independently of the body model; "
        "sim/anthropometry.py).",
        "issue 15 (a simulator whose people are not built from our own model)",
        options=("model", "anthropometric"),
    )
    female_fraction: float = param(
        0.5,
        "Probability that an anthropometric person is female.",
        "estimate",
        lo=0.0,
        hi=1.0,
    )
    proportion_sd: float = param(
        0.03,
        "Standard deviation of per-segment length factors "
        "(individual proportions; left and right alike).",
        "estimate (segment/stature ratios vary by a few percent; "
        "the paper clips its per-bone scales at +-5 %)",
        lo=0.0,
        hi=0.15,
    )
    build_min: float = param(
        0.9, "Smallest girth factor of the body shape (limb radii).", "estimate", lo=0.5, hi=2.0
    )
    build_max: float = param(
        1.15, "Largest girth factor of the body shape.", "estimate", lo=0.5, hi=2.0
    )
    speed_min_mps: float = param(
        0.9,
        "Slowest preferred walking speed.",
        "bohannon (comfortable 1.27-1.46 m/s outdoors; slower indoors)",
        unit="m/s",
        lo=0.2,
        hi=3.0,
    )
    speed_max_mps: float = param(
        1.4, "Fastest preferred walking speed.", "bohannon", unit="m/s", lo=0.2, hi=3.0
    )
    min_separation_m: float = param(
        0.6,
        "Minimum horizontal distance between two people's pelvis centres (hard constraint).",
        "hall (intimate distance 0.45 m) + shoulder half-widths",
        unit="m",
        lo=0.25,
        hi=3.0,
    )
    spot_spacing_m: float = param(
        1.2,
        "Minimum distance between a new goal and other people or their goals.",
        "estimate",
        unit="m",
        lo=0.3,
        hi=5.0,
    )
    dwell_min_s: float = param(
        2.0, "Shortest stay at a spot.", "estimate", unit="s", lo=0.2, hi=600.0
    )
    dwell_max_s: float = param(
        8.0, "Longest stay at a spot.", "estimate", unit="s", lo=0.2, hi=600.0
    )
    stand_weight: float = param(
        0.25, "Relative frequency of standing idle at a spot.", "estimate", lo=0.0, hi=1e6
    )
    work_weight: float = param(
        0.5,
        "Relative frequency of working at a spot (reaching, bending, crouching).",
        "estimate",
        lo=0.0,
        hi=1e6,
    )
    turn_weight: float = param(
        0.25, "Relative frequency of turning on the spot.", "estimate", lo=0.0, hi=1e6
    )
    reach_weight: float = param(
        0.5, "Relative frequency of reaching among work actions.", "estimate", lo=0.0, hi=1e6
    )
    bend_weight: float = param(
        0.3, "Relative frequency of bending among work actions.", "estimate", lo=0.0, hi=1e6
    )
    crouch_weight: float = param(
        0.2, "Relative frequency of crouching among work actions.", "estimate", lo=0.0, hi=1e6
    )
    enter_prob: float = param(
        0.25,
        "Probability that a person enters through the door "
        "after the start instead of being in the room.",
        "issue (entering and leaving the views)",
        lo=0.0,
        hi=1.0,
    )
    leave_prob: float = param(
        0.25,
        "Probability that a person leaves through the door before the end.",
        "issue",
        lo=0.0,
        hi=1.0,
    )
    encounter_prob: float = param(
        0.0,
        "Probability per new goal that a person resting at a spot makes a close encounter "
        "with someone else at rest instead (pass, cross or side by side; sim/encounters.py).",
        "issue 16 (identities lost when people pass close)",
        lo=0.0,
        hi=1.0,
    )
    pass_weight: float = param(
        0.4,
        "Relative frequency of passing: the two swap places on parallel lanes, going "
        "opposite ways at a lateral distance in pass_distance_*.",
        "estimate",
        lo=0.0,
        hi=1e6,
    )
    cross_weight: float = param(
        0.3,
        "Relative frequency of crossing: the two walk across each other's path (45-135 deg) "
        "timed to come within pass_distance_* at the crossing.",
        "estimate",
        lo=0.0,
        hi=1e6,
    )
    side_weight: float = param(
        0.3,
        "Relative frequency of walking side by side: one joins the other, then both walk "
        "a stretch of side_stretch_* together at side_distance_* apart.",
        "estimate",
        lo=0.0,
        hi=1e6,
    )
    pass_distance_min_m: float = param(
        0.3,
        "Smallest planned closest distance of a pass or crossing (pelvis centres).",
        "issue 16 (0.3-0.5 m, down to contact)",
        unit="m",
        lo=0.0,
        hi=3.0,
    )
    pass_distance_max_m: float = param(
        0.5,
        "Largest planned closest distance of a pass or crossing.",
        "issue 16",
        unit="m",
        lo=0.0,
        hi=3.0,
    )
    side_distance_min_m: float = param(
        0.35,
        "Smallest spacing of two people walking side by side (pelvis centres).",
        "issue 16 (0.35-0.6 m)",
        unit="m",
        lo=0.0,
        hi=3.0,
    )
    side_distance_max_m: float = param(
        0.6,
        "Largest spacing of two people walking side by side.",
        "issue 16",
        unit="m",
        lo=0.0,
        hi=3.0,
    )
    side_stretch_min_m: float = param(
        2.5, "Shortest stretch walked side by side.", "estimate", unit="m", lo=0.5, hi=50.0
    )
    side_stretch_max_m: float = param(
        4.5, "Longest stretch walked side by side.", "estimate", unit="m", lo=0.5, hi=50.0
    )
    encounter_repulsion: float = param(
        0.05,
        "Factor on the social repulsion between the two people of an encounter while it "
        "lasts (min_separation_m still holds).",
        "estimate (so the planned distance is reached)",
        lo=0.0,
        hi=1.0,
    )
    reenter_prob: float = param(
        0.0,
        "Probability per new goal that a person walks out by the door instead, stays away "
        "for an absence_* time and walks back in (same id).",
        "issue 16 (identities lost when people leave and come back)",
        lo=0.0,
        hi=1.0,
    )
    offview_prob: float = param(
        0.0,
        "Probability per new goal that a person goes to a spot in the room that no camera "
        "sees (when there is one) and stays there for an absence_* time.",
        "issue 16 (leaving a camera's covered area)",
        lo=0.0,
        hi=1.0,
    )
    absence_min_s: float = param(
        3.0,
        "Shortest absence (waiting outside the door, or at an unseen spot).",
        "issue 16",
        unit="s",
        lo=0.0,
        hi=3600.0,
    )
    absence_max_s: float = param(
        20.0,
        "Longest absence.",
        "issue 16 (a few seconds to tens of seconds)",
        unit="s",
        lo=0.0,
        hi=3600.0,
    )
    twin_pairs: int = param(
        0,
        "Number of near-identical pairs: person 2k+1 (k < twin_pairs) gets person 2k's sex, "
        "stature, proportions and build within 0.5 %.",
        "issue 16 (people who look alike)",
        lo=0,
        hi=25,
    )


@dataclass(frozen=True)
class MotionConfig:
    """Motion sources: procedural by default, or motion-capture clip files."""

    files: tuple[str, ...] = param(
        (), "Motion-capture CSV clips; clip i drives person i (the rest are procedural).", "issue"
    )
    units: str = param(
        "m",
        "Length unit of the clip coordinates.",
        "notes (H36M CSV: m)",
        options=("m", "cm", "mm"),
    )
    up_axis: str = param(
        "z",
        "Up axis of the clip coordinates.",
        "notes (H36M CSV: z up)",
        options=("x", "y", "z", "-x", "-y", "-z"),
    )
    time_column: str = param(
        "time", "Name of the time column (seconds); empty: use rate_hz.", "notes (H36M CSV: 'time')"
    )
    rate_hz: float = param(
        50.0,
        "Frame rate of clips without a time column.",
        "notes (H36M: 50 Hz)",
        unit="Hz",
        lo=1.0,
        hi=2000.0,
    )
    column_pattern: str = param(
        "{joint}:{axis}",
        "How coordinate columns are named; {axis} is X, Y or Z (any case).",
        "notes (H36M CSV)",
    )
    joint_map: tuple[str, ...] = param(
        (), "Extra 'ClipJoint=keypoint_name' pairs added to the built-in aliases.", "estimate"
    )
    floor: str = param(
        "keep",
        "'keep' the clip's floor, or 'auto' (lowest joints at ground level).",
        "estimate",
        options=("keep", "auto"),
    )
    random_start: bool = param(
        True, "Start a clip at a random time when it is longer than the scene.", "estimate"
    )
    replay: bool = param(
        False,
        "Every person replays a clip: person i takes clip i modulo the number of files, "
        "with its own placement and start time, and the clip's own skeleton (no person is "
        "built from the body model).",
        "issue 15 (a preset that replays motion capture with its own skeleton)",
    )


@dataclass(frozen=True)
class SimConfig:
    """Everything a scene depends on besides the seed."""

    seconds: float = param(20.0, "Scene duration.", "issue", unit="s", lo=0.1, hi=36000.0)
    people: int = param(3, "Number of people.", "issue", lo=1, hi=50)
    cameras: int = param(5, "Number of cameras.", "issue (1 to 10)", lo=1, hi=10)
    truth_rate_hz: float = param(
        30.0,
        "Rate of groundtruth.jsonl (timestamps k / rate).",
        "issue",
        unit="Hz",
        lo=1.0,
        hi=1000.0,
    )
    layout: str = param(
        "body12",
        "Keypoint layout of truth and measurements.",
        "issue; paper sec. 4.3 (12 keypoints)",
        options=("body12", "coco17", "coco19", "h36m17", "body25"),
    )
    room: RoomConfig = field(default_factory=RoomConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    population: PeopleConfig = field(default_factory=PeopleConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    device: DeviceConfig = field(default_factory=DeviceConfig)
    device_overrides: dict[str, dict[str, Any]] = field(
        default_factory=dict,
        metadata={
            "doc": "Per-device replacements of device.* fields, by device id (cam0, cam1...).",
            "source": "issue (per-camera error model)",
        },
    )

    def device_ids(self) -> list[str]:
        """Ids of the devices, ``cam0`` .. ``cam{M-1}``."""
        return [f"cam{i}" for i in range(self.cameras)]


def _clean() -> SimConfig:
    base = SimConfig()
    dev = replace(
        base.device,
        clock_offset_sd_s=0.0,
        clock_drift_sd_ppm=0.0,
        capture_jitter_sd_s=0.0,
        processing_latency_sd_s=0.0,
        network_delay_sigma=0.0,
        drop_prob=0.0,
        calib_rotation_sd_deg=0.0,
        calib_translation_sd_m=0.0,
        person_noise_sd=0.0,
        occlusion=False,
        surface_depth=False,
        occluded_missing_prob=0.0,
        visible_missing_prob=0.0,
        partial_missing_prob=0.0,
        flying_pixel_prob=0.0,
        swap_body_prob=0.0,
        swap_arms_prob=0.0,
        swap_legs_prob=0.0,
        snap_prob=0.0,
        miss_prob=0.0,
        min_visible_fraction=0.0,
        ghost_rate=0.0,
    )
    return replace(base, device=dev)


def _harsh() -> SimConfig:
    base = SimConfig()
    dev = replace(
        base.device,
        rate_hz=(30.0, 15.0),
        clock_offset_sd_s=0.03,
        clock_drift_sd_ppm=50.0,
        capture_jitter_sd_s=0.006,
        processing_latency_s=0.045,
        processing_latency_sd_s=0.015,
        network_delay_median_s=0.012,
        network_delay_sigma=1.0,
        drop_prob=0.05,
        calib_rotation_sd_deg=1.0,
        calib_translation_sd_m=0.03,
        kp2d_sigma_scale=1.0,
        person_noise_sd=0.35,
        occluded_missing_prob=0.3,
        visible_missing_prob=0.05,
        partial_missing_prob=0.2,
        depth_noise_scale=1.5,
        flying_pixel_prob=0.6,
        swap_body_prob=0.06,
        swap_arms_prob=0.03,
        swap_legs_prob=0.05,
        snap_prob=0.25,
        miss_prob=0.1,
        miss_burst_s=0.5,
        ghost_rate=0.1,
        ghost_duration_s=2.0,
    )
    return replace(base, device=dev)


def _crowd() -> SimConfig:
    """Seven people with close encounters, noise between ``panoptic`` and ``harsh``."""
    base = SimConfig()
    dev = replace(
        base.device,
        processing_latency_sd_s=0.008,
        network_delay_median_s=0.012,
        network_delay_sigma=1.0,
        kp2d_sigma_scale=0.8,
        depth_noise_scale=1.3,
        occluded_missing_prob=0.55,
        swap_body_prob=0.05,
        miss_prob=0.08,
        ghost_rate=0.04,
    )
    pop = replace(base.population, min_separation_m=0.25, encounter_prob=0.5)
    return replace(base, people=7, population=pop, device=dev)


def _absences() -> SimConfig:
    """The ``panoptic`` scene with people stepping out by the door and coming back."""
    base = SimConfig()
    return replace(base, population=replace(base.population, reenter_prob=0.3, offview_prob=0.15))


def preset(name: str) -> SimConfig:
    """The configuration of a named preset (``clean``, ``panoptic``, ``harsh``, ``mocap``,
    ``crowd`` or ``absences``).

    Raises:
        ConfigError: for an unknown name, listing the valid ones.
    """
    if name == "panoptic":
        return SimConfig()
    if name == "clean":
        return _clean()
    if name == "harsh":
        return _harsh()
    if name == "crowd":
        return _crowd()
    if name == "absences":
        return _absences()
    if name == "mocap":
        base = SimConfig()
        return replace(base, motion=replace(base.motion, replay=True))
    raise ConfigError(f"unknown preset {name!r}; valid presets: {choices(PRESETS)}")
