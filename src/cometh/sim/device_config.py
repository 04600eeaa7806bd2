"""Per-device parameters: camera, clock, network and the errors of the edge device.

One :class:`DeviceConfig` applies to every device; ``SimConfig.device_overrides``
replaces fields for single devices, and the tuples ``camera_model`` and ``rate_hz`` are
cycled over the devices. Sources are abbreviated as in :mod:`cometh.sim.config`.
"""

from __future__ import annotations

from dataclasses import dataclass

from cometh.sim.params import param

__all__ = ["DeviceConfig"]


@dataclass(frozen=True)
class DeviceConfig:
    """One edge device: camera, clock and the errors of its pose estimator and depth."""

    camera_model: tuple[str, ...] = param(
        ("kinect_v2",),
        "Camera model per device (cycled).",
        "paper (Panoptic Kinect v2 nodes)",
        options=("kinect_v2", "zed2"),
    )
    rate_hz: tuple[float, ...] = param(
        (30.0,),
        "Frame rate per device (cycled).",
        "paper (Kinect v2 30 Hz; ZED2 on Jetson 15 Hz)",
        unit="Hz",
        lo=1.0,
        hi=120.0,
    )
    # -- clock and network
    clock_offset_sd_s: float = param(
        0.005,
        "SD of each device's constant clock offset.",
        "estimate (NTP-disciplined LAN clocks: ms)",
        unit="s",
        lo=0.0,
        hi=10.0,
    )
    clock_drift_sd_ppm: float = param(
        20.0,
        "SD of each device's clock rate error.",
        "estimate (quartz tolerance 20-50 ppm)",
        unit="ppm",
        lo=0.0,
        hi=1000.0,
    )
    capture_jitter_sd_s: float = param(
        0.002, "SD of the capture time around the frame grid.", "estimate", unit="s", lo=0.0, hi=0.1
    )
    processing_latency_s: float = param(
        0.030,
        "Mean time from capture to send (pose estimation + back-projection).",
        "estimate (edge GPU, paper sec. 4.1)",
        unit="s",
        lo=0.0,
        hi=2.0,
    )
    processing_latency_sd_s: float = param(
        0.005, "SD of the processing time.", "estimate", unit="s", lo=0.0, hi=1.0
    )
    network_delay_median_s: float = param(
        0.003, "Median network delay (log-normal).", "estimate (LAN)", unit="s", lo=0.0, hi=5.0
    )
    network_delay_sigma: float = param(
        0.5, "Log-normal shape of the network delay.", "estimate", lo=0.0, hi=3.0
    )
    drop_prob: float = param(
        0.01, "Probability that a message is lost.", "estimate", lo=0.0, hi=1.0
    )
    # -- calibration
    calib_rotation_sd_deg: float = param(
        0.3,
        "SD per axis of the constant extrinsic rotation error (rig.json vs truth).",
        "estimate",
        unit="deg",
        lo=0.0,
        hi=20.0,
    )
    calib_translation_sd_m: float = param(
        0.01,
        "SD per axis of the constant extrinsic translation error.",
        "estimate",
        unit="m",
        lo=0.0,
        hi=1.0,
    )
    # -- 2D keypoints
    kp2d_sigma_scale: float = param(
        0.5,
        "2D noise SD as a multiple of the COCO per-keypoint sigma times the person's image scale.",
        "coco (sigmas), ronchi ('jitter'); factor estimate",
        lo=0.0,
        hi=10.0,
    )
    kp2d_sigma_min_px: float = param(
        1.0, "Floor of the 2D noise SD.", "estimate", unit="px", lo=0.0, hi=50.0
    )
    kp2d_noise_tau_s: float = param(
        0.1,
        "Time constant of the 2D noise (first-order autoregressive over frames: the same image "
        "content gives similar errors); 0: independent frames.",
        "estimate",
        unit="s",
        lo=0.0,
        hi=10.0,
    )
    partial_sigma_factor: float = param(
        1.5, "2D noise factor of partly occluded keypoints.", "estimate", lo=1.0, hi=20.0
    )
    occluded_sigma_factor: float = param(
        3.0,
        "2D noise factor of hidden keypoints that are still reported.",
        "estimate",
        lo=1.0,
        hi=50.0,
    )
    person_noise_sd: float = param(
        0.2,
        "Log-normal SD of a per-person factor on 2D and depth noise (clothing, build).",
        "estimate",
        lo=0.0,
        hi=2.0,
    )
    # -- missing keypoints and occlusion
    occlusion: bool = param(True, "Model self- and inter-person occlusion.", "issue")
    occlusion_margin_m: float = param(
        0.05,
        "A keypoint is hidden when a surface is this much nearer than its own limb surface.",
        "estimate",
        unit="m",
        lo=0.0,
        hi=1.0,
    )
    occluded_missing_prob: float = param(
        0.5,
        "Probability that a hidden keypoint is missing "
        "(else it takes the depth at its pixel: the "
        "occluder's).",
        "estimate",
        lo=0.0,
        hi=1.0,
    )
    visible_missing_prob: float = param(
        0.02,
        "Probability that a visible keypoint is missing (low confidence).",
        "estimate",
        lo=0.0,
        hi=1.0,
    )
    partial_missing_prob: float = param(
        0.1, "Probability that a partly occluded keypoint is missing.", "estimate", lo=0.0, hi=1.0
    )
    # -- depth
    report_beyond_range: bool = param(
        True,
        "Report depths beyond the camera's reliable range "
        "(up to its hard limit, e.g. 8 m for Kinect v2); False "
        "drops them.",
        "msdn (Kinect v2 depth up to 8 m); paper sec. 3.1 (the fuser drops far keypoints)",
    )
    depth_noise_scale: float = param(
        1.0,
        "Multiplier on the camera model's depth noise a + b z^2.",
        "khoshelham (quadratic); per-model values in rig.py",
        lo=0.0,
        hi=100.0,
    )
    surface_depth: bool = param(
        True,
        "Depth is read on the body surface at the keypoint's pixel (else at the joint itself).",
        "paper sec. 4.3 (depth at the 2D keypoint)",
    )
    declare_surface: bool = param(
        True,
        "rig.json declares surface_correction for a device whose depth is read on the body "
        "surface (so the fuser corrects it); false: the rig does not say.",
        "issue 15 (surface-to-centre correction, per device)",
    )
    depth_patch_px: float = param(
        6.0,
        "Pixels off a silhouette still read the body's depth (robust depth window).",
        "estimate",
        unit="px",
        lo=0.0,
        hi=100.0,
    )
    flying_edge_band_px: float = param(
        3.0,
        "Width of the band along silhouette edges where "
        "depth pixels mix foreground and background.",
        "wasenmuller (flying pixels at depth edges)",
        unit="px",
        lo=0.0,
        hi=50.0,
    )
    flying_pixel_prob: float = param(
        0.3,
        "Probability that a keypoint on an edge band takes the depth behind the silhouette.",
        "estimate",
        lo=0.0,
        hi=1.0,
    )
    # -- detection-level mistakes
    swap_body_prob: float = param(
        0.02,
        "Mean probability of a whole-skeleton left/right swap per detection.",
        "ronchi ('inversion'); rate estimate",
        lo=0.0,
        hi=1.0,
    )
    swap_arms_prob: float = param(
        0.01, "Mean probability of swapping the arms.", "ronchi; rate estimate", lo=0.0, hi=1.0
    )
    swap_legs_prob: float = param(
        0.02, "Mean probability of swapping the legs.", "ronchi; rate estimate", lo=0.0, hi=1.0
    )
    swap_back_factor: float = param(
        3.0,
        "How much likelier swaps are seen from behind than "
        "from the front (the mean over views is kept).",
        "estimate",
        lo=1.0,
        hi=100.0,
    )
    swap_burst_s: float = param(
        0.3, "Mean duration of a swap episode.", "estimate", unit="s", lo=0.0, hi=60.0
    )
    snap_prob: float = param(
        0.1,
        "Probability that a keypoint near the same keypoint of another person snaps onto it.",
        "ronchi ('swap'); rate estimate",
        lo=0.0,
        hi=1.0,
    )
    snap_radius: float = param(
        0.15,
        "Snapping reach, as a fraction of the person's image scale.",
        "estimate",
        lo=0.0,
        hi=2.0,
    )
    miss_prob: float = param(
        0.03,
        "Probability that a person in view is not detected (besides heavy occlusion).",
        "ronchi ('miss'); rate estimate",
        lo=0.0,
        hi=1.0,
    )
    miss_burst_s: float = param(
        0.3, "Mean duration of a missed-detection episode.", "estimate", unit="s", lo=0.0, hi=60.0
    )
    min_visible_fraction: float = param(
        0.25,
        "Persons with a smaller fraction of unoccluded keypoints in view are not detected.",
        "estimate",
        lo=0.0,
        hi=1.0,
    )
    min_keypoints: int = param(
        3,
        "Detections with fewer valid keypoints are not sent.",
        "paper sec. 3.2 (k valid keypoints)",
        lo=1,
        hi=100,
    )
    ghost_rate: float = param(
        0.02, "Mean number of false (ghost) skeletons per frame.", "estimate", lo=0.0, hi=20.0
    )
    ghost_duration_s: float = param(
        1.0,
        "Mean lifetime of a ghost (they persist, like clutter).",
        "estimate",
        unit="s",
        lo=0.0,
        hi=600.0,
    )
    # -- appearance
    descriptor_dim: int = param(
        0,
        "Length of the appearance descriptor each detection carries (a hue histogram of the "
        "person's clothing, cometh.sim.appearance); 0: no descriptor.",
        "issue 16 (appearance descriptors)",
        lo=0,
        hi=1024,
    )
    descriptor_noise_sd: float = param(
        0.3,
        "Per-detection noise of the descriptor relative to its L2 length (light, pose): a "
        "detection's descriptor has cosine about 1/sqrt(1 + sd^2) to the person's own.",
        "estimate",
        lo=0.0,
        hi=10.0,
    )
    descriptor_occlusion_factor: float = param(
        2.0,
        "Growth of the descriptor noise with the fraction u of the person's keypoints not "
        "seen: sd * (1 + factor * u).",
        "estimate",
        lo=0.0,
        hi=50.0,
    )
