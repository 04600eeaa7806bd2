"""The fuser's body calibration end to end on small synthetic streams of bodies unlike
the model's mean: proportions converge, a surface-biased rig is corrected when (and only
when) it says so, keypoint conventions map a COCO-style hip onto the hip joint centre,
unseen limbs hold still, and one device's swapped view of a person joins the person."""

from __future__ import annotations

import numpy as np
import pytest

from cometh import Aggregator
from cometh.errors import ConfigError
from cometh.fusion import FusionConfig
from cometh.fusion.association import group_detections_swapped
from cometh.fusion.preprocess import preprocess_messages
from cometh.fusion.swap import swap_permutations
from cometh.io import Detection, Device, Message, Rig
from cometh.layouts import get_layout
from cometh.model import BodyModel, load_definition
from cometh.model.conventions import get_convention

RATE = 30.0
FACTORS = {"hip_width": 1.45, "shoulder_width": 1.15, "trunk_l": 0.92, "trunk_r": 0.92,
           "thigh": 1.04, "upper_arm": 0.88}  # fmt: skip


def rig(surface: float = 0.0, convention: str | None = None, cameras: int = 4) -> Rig:
    devices = []
    for c, a in enumerate(np.linspace(0, 2 * np.pi, cameras, endpoint=False)):
        pos = np.array([3.5 * np.cos(a), 3.5 * np.sin(a), 2.3])
        devices.append(Device(f"cam{c}", pos, np.eye(3), RATE, None, None, surface, convention))
    return Rig(tuple(devices))


def person(height: float = 1.8) -> BodyModel:
    body = BodyModel(height)
    body.set_proportions(FACTORS)
    return body


def pose(body: BodyModel, t: float) -> np.ndarray:
    ph = 2 * np.pi * 0.8 * t
    return body.configuration(
        position_m=[0.3 * np.cos(0.3 * t), 0.3 * np.sin(0.3 * t), body.neutral()[2]],
        yaw_rad=0.4 * t,
        angles={"hip_flexion_l": 0.4 * np.sin(ph), "hip_flexion_r": -0.4 * np.sin(ph),
                "knee_flexion_l": 0.4 + 0.3 * np.sin(ph + 1), "knee_flexion_r": 0.4,
                "shoulder_flexion_l": 0.3 * np.sin(ph), "elbow_flexion_r": 0.6},
    )  # fmt: skip


def stream(
    the_rig: Rig, seconds: float, *, noise_m: float = 0.02, seed: int = 0,
    surface_m: dict[str, float] | None = None, offsets: dict[str, np.ndarray] | None = None,
) -> tuple[list[Message], list[float], list[np.ndarray], BodyModel]:  # fmt: skip
    """Messages of one person (``surface_m``: keypoints moved toward each camera by these
    depths; ``offsets``: landmark name -> the convention's offset landmark reported)."""
    rng = np.random.default_rng(seed)
    body = person()
    names = list(get_layout("body12").keypoints)
    reported = [n if not offsets or n not in offsets else offsets[n] for n in names]
    msgs, ticks, truth = [], [], []
    for k in range(int(seconds * RATE)):
        t = k / RATE
        q = pose(body, t)
        kp = body.landmarks(q, reported)
        truth.append(body.landmarks(q, names))
        ticks.append(t)
        for dev in the_rig.devices:
            x = kp.copy()
            if surface_m:
                ray = x - dev.position_m
                ray /= np.linalg.norm(ray, axis=1, keepdims=True)
                x -= np.array([surface_m.get(n, 0.0) for n in names])[:, None] * ray
            x += rng.normal(0, noise_m, x.shape)
            msgs.append(Message(dev.id, t, "body12", [Detection(x, np.full(12, 0.9))]))
    return msgs, ticks, truth, body


def run(agg: Aggregator, msgs: list[Message], ticks: list[float]) -> list:
    frames, i = [], 0
    for t in ticks:
        while i < len(msgs) and msgs[i].timestamp <= t + 1e-9:
            agg.add(msgs[i])
            i += 1
        frames.append(agg.step(t))
    return frames


def hip_error(frames: list, truth: list[np.ndarray], skip: int = 60) -> np.ndarray:
    """(2,) mean error vector of the hips' midpoint... per hip: mean |error| (m)."""
    err = [np.linalg.norm(f.bodies[0].keypoints_m[6:8] - g[6:8], axis=1)
           for f, g in zip(frames[skip:], truth[skip:], strict=True) if f.bodies]  # fmt: skip
    return np.mean(err, axis=0)


def test_proportions_converge_to_the_person() -> None:
    the_rig = rig()
    msgs, ticks, truth, body = stream(the_rig, 6.0)
    agg = Aggregator(rig=the_rig, config={"warm_up": False})
    frames = run(agg, msgs, ticks)
    (tr,) = agg.tracks
    fitted = tr.body
    names = ["left_hip", "right_hip", "left_shoulder", "right_shoulder", "left_knee"]
    want = body.landmarks(body.configuration(position_m=[0, 0, 0]), names)
    got = fitted.landmarks(fitted.configuration(position_m=[0, 0, 0]), names)
    for a, b in [(0, 1), (2, 3), (0, 2), (0, 4)]:  # hip and shoulder widths, trunk, thigh
        assert np.linalg.norm(got[a] - got[b]) == pytest.approx(
            np.linalg.norm(want[a] - want[b]), abs=0.012), (names[a], names[b])  # fmt: skip
    assert hip_error(frames, truth).max() < 0.03
    # A fresh body starts at the model's mean proportions: without the calibration the
    # hips would stay 0.097 H apart, 4 cm narrower than this person's.
    assert fitted.proportions["hip_width"] == pytest.approx(1.45, rel=0.06)


def test_surface_correction_only_for_devices_that_declare_it() -> None:
    radius = {n: r * 1.70 for n, r in load_definition().surface_radius.items()}
    off, on = rig(0.0), rig(1.0)
    msgs, ticks, truth, _ = stream(off, 4.0, surface_m=radius, seed=1)
    plain = run(Aggregator(rig=off, config={"warm_up": False}), msgs, ticks)
    msgs_on = [Message(m.device, m.timestamp, m.layout, m.detections) for m in msgs]
    fixed = run(Aggregator(rig=on, config={"warm_up": False}), msgs_on, ticks)
    scaled = run(Aggregator(rig=on, config={"warm_up": False, "surface_correction_scale": 0.0}),
                 msgs_on, ticks)  # fmt: skip
    e_plain, e_fixed = hip_error(plain, truth).mean(), hip_error(fixed, truth).mean()
    assert e_fixed < 0.6 * e_plain, (e_fixed, e_plain)
    assert hip_error(scaled, truth).mean() == pytest.approx(e_plain, rel=1e-9)


def test_preprocess_pushes_keypoints_away_from_the_camera() -> None:
    dev = rig(1.5).devices[0]
    cfg = FusionConfig()
    names = get_layout("body12").keypoints
    x = np.random.default_rng(2).uniform(-1, 1, (12, 3)) + np.array([0.0, 0.0, 1.0])
    radius = np.linspace(0.01, 0.12, 12)
    msg = Message(dev.id, 0.0, "body12", [Detection(x, np.ones(12))])
    obs = preprocess_messages([msg], [dev], cfg, [np.arange(12)], 12, radius)
    ray = x - dev.position_m
    want = x + 1.5 * radius[:, None] * ray / np.linalg.norm(ray, axis=1, keepdims=True)
    np.testing.assert_allclose(obs.keypoints_m[0], want, atol=1e-12)
    plain = preprocess_messages([msg], [dev], cfg, [np.arange(12)], 12, None)
    np.testing.assert_array_equal(plain.keypoints_m[0], x)
    del names


def test_conventions_map_a_coco_hip_onto_the_joint_centre() -> None:
    coco = get_convention("coco")
    the_rig = rig()
    offsets = {n: f"{n}@coco" for n in coco.offsets}
    from cometh.model.conventions import with_conventions

    reporter = BodyModel(1.8, with_conventions(load_definition(), ["coco"]))
    reporter.set_proportions(FACTORS)

    # The stream's person reports COCO hips and shoulders (offset landmarks of its body).
    def coco_stream() -> tuple[list[Message], list[float], list[np.ndarray]]:
        rng = np.random.default_rng(3)
        names = list(get_layout("body12").keypoints)
        reported = [offsets.get(n, n) for n in names]
        msgs, ticks, truth = [], [], []
        for k in range(int(5 * RATE)):
            t = k / RATE
            q = pose(reporter, t)
            truth.append(reporter.landmarks(q, names))
            ticks.append(t)
            kp = reporter.landmarks(q, reported)
            for dev in the_rig.devices:
                x = kp + rng.normal(0, 0.02, kp.shape)
                msgs.append(Message(dev.id, t, "body12", [Detection(x, np.full(12, 0.9))]))
        return msgs, ticks, truth

    msgs, ticks, truth = coco_stream()
    naive = run(Aggregator(rig=the_rig, config={"warm_up": False}), msgs, ticks)
    told = run(Aggregator(rig=the_rig, config={"warm_up": False, "keypoint_convention": "coco",
                                               "output_convention": "joint_centres"}),
               msgs, ticks)  # fmt: skip
    # Told the convention, the fuser outputs hip joint centres; not told, COCO hips.
    assert hip_error(told, truth).max() < 0.025
    assert hip_error(naive, truth).min() > 0.03
    # The rig may say it per device; an unknown convention is an error listing the valid.
    per_device = run(Aggregator(rig=rig(convention="coco"), config={"warm_up": False}),
                     msgs, ticks)  # fmt: skip
    assert hip_error(per_device, truth).max() < 0.025
    with pytest.raises(ConfigError, match="keypoint_convention"):
        Aggregator(rig=rig(convention="kinect_v9"), config={"warm_up": False})
    with pytest.raises(ConfigError, match="coco"):
        FusionConfig(keypoint_convention="kinect_v9")


def test_an_unseen_leg_holds_still() -> None:
    the_rig = rig()
    msgs, ticks, _, _ = stream(the_rig, 3.0, noise_m=0.005)
    lay = get_layout("body12")
    legs = [lay.index(n) for n in ("left_knee", "left_ankle")]
    cut = int(2.0 * RATE) * len(the_rig.devices)
    for m in msgs[cut:]:  # from 2 s on nobody sees the left knee and ankle
        m.detections[0].keypoints_m[legs] = np.nan
    agg = Aggregator(rig=the_rig, config={"warm_up": False})
    frames = run(agg, msgs, ticks)
    knee = agg.tracks[0].body.dof_index("knee_flexion_l")
    rates = agg._states.kf_x[0, knee, 1:]
    np.testing.assert_array_equal(rates, 0.0)  # no rate of its own while unseen
    last = [f.bodies[0].joint_angles["knee_flexion_l"] for f in frames[int(2.1 * RATE) :]]
    assert np.ptp(last) < 1e-9


def test_a_swapped_view_joins_its_person() -> None:
    body = person()
    kp = body.keypoints(body.neutral(), "body12")
    other = kp + np.array([1.5, 0.0, 0.0])
    perm = swap_permutations("body12")["full"]
    sk = [kp, other, kp + 0.01, other[perm], kp[perm] + 0.01]
    dev = ["c0", "c0", "c1", "c1", "c2"]
    groups = group_detections_swapped(sk, dev, 0.1, perm)
    assert sorted(groups.members) == [[0, 2, 4], [1, 3]]
    assert groups.swapped == {3, 4}
    plain = group_detections_swapped(sk, dev, 0.1)  # without the swap: four "people"
    assert len(plain.members) == 4 and not plain.swapped


def test_a_body_learns_its_own_depth_below_the_skin() -> None:
    """A person whose keypoints are read 1.6 times the table depths in front of their
    joints: with four views each body learns that scale and its hips come closer to the
    truth than with the table alone; with one view there is nothing to learn from."""
    table = {n: r * 1.70 for n, r in load_definition().surface_radius.items()}
    deep = {n: 1.6 * r for n, r in table.items()}
    on = rig(1.0)
    msgs, ticks, truth, _ = stream(on, 8.0, surface_m=deep, seed=3)
    fixed = Aggregator(rig=on, config={"warm_up": False, "surface_prior_sd": 0.0})
    learnt = Aggregator(rig=on, config={"warm_up": False})
    e_fixed = hip_error(run(fixed, msgs, ticks), truth, skip=120).mean()
    e_learnt = hip_error(run(learnt, msgs, ticks), truth, skip=120).mean()
    (tr,) = learnt.tracks
    assert tr.surface is not None and tr.surface.scale == pytest.approx(1.6, abs=0.15)
    assert e_learnt < 0.8 * e_fixed, (e_learnt, e_fixed)
    one = rig(1.0, cameras=1)
    msgs1, ticks1, _, _ = stream(one, 3.0, surface_m=deep, seed=3)
    alone = Aggregator(rig=one, config={"warm_up": False})
    run(alone, msgs1, ticks1)
    (tr1,) = alone.tracks
    assert tr1.surface is not None and tr1.surface.scale == 1.0
