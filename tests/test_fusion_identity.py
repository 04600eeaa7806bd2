"""Identities through close encounters and absences (issue 16): the delayed decision's
mathematics, and the aggregator on constructed scenes whose answer is known."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from cometh.eval.compare import fuse_scene
from cometh.fusion import Aggregator
from cometh.fusion.encounters import Evidence, decide, identity_costs, summarise
from cometh.io import Frame, read_tracks
from cometh.sim import load_config, simulate
from crossing import IdentityScene, Walker, make_scene


def _replay(
    agg: Aggregator, scene: IdentityScene
) -> Iterator[tuple[float, dict[int, NDArray[np.float64]], Frame]]:
    """Feed ``scene``'s messages to ``agg`` tick by tick: (tick time, truth, frame)."""
    msgs = sorted(scene.messages, key=lambda m: m.timestamp)
    k = 0
    for t, truth in zip(scene.ticks, scene.truth, strict=True):
        while k < len(msgs) and msgs[k].timestamp <= t + 1e-9:
            agg.add(msgs[k])
            k += 1
        yield t, truth, agg.step(t + 0.035)


def _ids_over_time(
    scene: IdentityScene, config: dict[str, object]
) -> tuple[list[dict[int, int]], Aggregator]:
    """Run the aggregator over ``scene``; per tick, truth person -> output id (matched by
    mean keypoint distance under 0.3 m)."""
    agg = Aggregator(scene.rig, config)
    out = []
    for _, truth, frame in _replay(agg, scene):
        ids: dict[int, int] = {}
        if frame.bodies and truth:
            people = list(truth.items())
            d = np.array([[np.nanmean(np.linalg.norm(p - b.keypoints_m, axis=1))
                           for b in frame.bodies] for _, p in people])  # fmt: skip
            rows, cols = linear_sum_assignment(np.nan_to_num(d, nan=9.0))
            ids = {people[r][0]: frame.bodies[c].id for r, c in zip(rows, cols, strict=True)
                   if d[r, c] < 0.3}  # fmt: skip
        out.append(ids)
    return out, agg


def _changes(history: list[dict[int, int]]) -> int:
    last: dict[int, int] = {}
    n = 0
    for ids in history:
        for person, i in ids.items():
            n += person in last and last[person] != i
            last[person] = i
    return n


# ---------------------------------------------------------------- the decision
def _evidence(xy: tuple[float, float], v: tuple[float, float], t: float,
              lengths: list[float]) -> Evidence:  # fmt: skip
    n = len(lengths)
    return Evidence(t, np.array(xy), np.array(v), np.array(lengths), np.full(n, 0.005), None, 10)


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 5), st.integers(0, 10_000))
def test_decide_finds_the_brute_force_minimum(k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    c = rng.uniform(0, 20, size=(k, k))
    d = decide(c, margin=0.0)
    best = min(itertools.permutations(range(k)), key=lambda p: c[np.arange(k), list(p)].sum())
    best_cost = c[np.arange(k), list(best)].sum()
    assert d.kept_cost == pytest.approx(np.trace(c))
    if d.swapped:
        assert d.cost == pytest.approx(best_cost)
    else:  # kept: the best is keeping, or a runner-up ties with it (ambiguous)
        assert d.ambiguous or np.trace(c) == pytest.approx(best_cost)


def test_decide_needs_the_margin_per_moved_id() -> None:
    swap = np.array([[10.0, 0.0], [0.0, 10.0]])  # exchanging saves 20
    assert decide(swap, margin=4.0).assignment == (1, 0)
    assert not decide(swap, margin=11.0).swapped  # 20 <= 11 per moved id x 2
    tie = np.array([[5.0, 0.0, 0.0], [0.0, 5.0, 0.0], [0.0, 0.0, 5.0]])
    assert decide(tie, margin=1.0).ambiguous  # two 3-cycles cost the same


def test_identity_costs_prefer_the_walker_who_kept_her_heading() -> None:
    # Before: a at (-1, 0) going +x, b at (0, -1) going +y; 2 s later one track is at
    # (1, 0) going +x and the other at (0, 1) going +y.
    before = [_evidence((-1, 0), (1, 0), 0.0, [0.30, 0.26]),
              _evidence((0, -1), (0, 1), 0.0, [0.32, 0.28])]  # fmt: skip
    after = [_evidence((0, 1), (0, 1), 2.0, [0.32, 0.28]),
             _evidence((1, 0), (1, 0), 2.0, [0.30, 0.26])]  # fmt: skip
    c = identity_costs(before, after)
    assert c[0, 1] < c[0, 0] and c[1, 0] < c[1, 1]
    assert decide(c).assignment == (1, 0)  # a's id to the track now going +x


def test_summarise_fits_position_and_velocity() -> None:
    t = np.linspace(0, 1, 31)
    xy = np.stack([2 + 0.8 * t, -1 + 0.1 * t], axis=1)
    lengths = np.full((31, 3), 0.3)
    lengths[:, 2] = np.nan
    ev = summarise(t, xy, lengths, None, since_s=0.5)
    assert ev is not None and ev.samples == 15
    np.testing.assert_allclose(ev.xy_m, [2.8, -0.9], atol=1e-9)
    np.testing.assert_allclose(ev.v_mps, [0.8, 0.1], atol=1e-9)
    assert ev.lengths_m[0] == pytest.approx(0.3) and np.isnan(ev.lengths_m[2])
    assert summarise(t, xy, lengths, None, since_s=0.95) is None  # too few samples


# --------------------------------------------------------------- the aggregator
CROSSING = [Walker(1.75, (-2.5, 0.0), (1.0, 0.0)), Walker(1.72, (0.0, -2.5), (0.0, 1.0))]
NOISY = {"cameras": 3, "seconds": 5.0, "noise_m": 0.04, "offset_m": 0.08, "missing": 0.2,
         "swap_prob": 0.05}  # fmt: skip


def test_a_swap_made_during_a_crossing_is_undone() -> None:
    # κ₂ association (the paper's) swaps these two walkers at the crossing for seed 0;
    # the encounter re-check must exchange the ids back once they have separated.
    scene = make_scene(CROSSING, seed=0, **NOISY)  # type: ignore[arg-type]
    plain, _ = _ids_over_time(scene, {"association_cost": "kappa2", "encounter_m": 1e-6})
    assert plain[-1] == {0: plain[10][1], 1: plain[10][0]}, "the scene no longer swaps"
    fixed, agg = _ids_over_time(scene, {"association_cost": "kappa2"})
    assert fixed[-1] == fixed[10] and len(set(fixed[10].values())) == 2
    assert agg.stats.encounters_decided >= 1 and agg.stats.ids_exchanged == 1


@pytest.mark.parametrize("kind", ["side", "cross", "overtake"])
def test_close_passes_keep_their_ids(kind: str) -> None:
    walkers = {
        "side": [Walker(1.75, (-3, -0.2), (1.0, 0.0)), Walker(1.74, (-3, 0.2), (1.0, 0.0))],
        "cross": CROSSING,
        "overtake": [Walker(1.75, (-3, -0.15), (1.4, 0.0)), Walker(1.72, (-2, 0.15), (0.8, 0.0))],
    }[kind]
    for seed in range(3):
        history, agg = _ids_over_time(make_scene(walkers, seed=seed, **NOISY), {})  # type: ignore[arg-type]
        assert _changes(history) == 0, (kind, seed)
        assert agg.stats.bodies_created == 2


def _mostly_elsewhere(scene: IdentityScene, device: str, shift_m: float) -> IdentityScene:
    """``scene`` with ``device``'s detections replaced by ones that share only the
    shoulders with the person: every other keypoint ``shift_m`` away (as for someone
    behind her, or a detection whose hidden keypoints took an occluder's depth)."""
    msgs = []
    for m in scene.messages:
        if m.device == device:
            dets = []
            for d in m.detections:
                kp = d.keypoints_m.copy()
                kp[2:, 0] += shift_m
                dets.append(replace(d, keypoints_m=kp))
            m = replace(m, detections=dets)
        msgs.append(m)
    return replace(scene, messages=msgs)


@pytest.mark.parametrize("cost", ["quantile", "kappa2"])
def test_a_detection_with_only_two_keypoints_on_a_body_is_not_its(cost: str) -> None:
    # κ₂ (the second-smallest keypoint distance) lets through a detection two of whose
    # keypoints lie on the body; the quantile statistic is gated too, so it is not used.
    scene = make_scene([Walker(1.75, (-1.0, 0.0), (0.3, 0.0))], cameras=3, seconds=3.0,
                       missing=0.0, seed=1)  # fmt: skip
    scene = _mostly_elsewhere(scene, "cam1", 1.0)
    # (cam1 misses her all along: she would be hidden after hide_missed_s)
    history, agg = _ids_over_time(scene, {"association_cost": cost, "hide_missed_s": 10.0})
    per_device = len(scene.messages) // 3
    used = agg.stats.detections_used
    assert agg.stats.bodies_created == 1  # no birth: its two keypoints are on the body
    assert _changes(history) == 0 and history[-1]
    if cost == "quantile":
        assert used <= 2 * per_device, used  # cam0's and cam2's detections only
    else:
        assert used > 2.5 * per_device, used  # the paper's gate takes cam1's too


def test_the_close_gate_keeps_a_detection_pulled_onto_a_neighbour_away() -> None:
    # She walks 0.5 m behind him. After 1 s one camera reports her 0.45 m forward, on
    # him (as when the part of her it sees took his depth). With the close gate (0.7 *
    # 0.5 m = 0.35 m) that detection is not hers; without it, it pulls her forward.
    walkers = [Walker(1.75, (-1.5, 0.0), (0.4, 0.0)), Walker(1.72, (-1.0, 0.0), (0.4, 0.0))]
    scene = make_scene(walkers, cameras=3, seconds=3.0, missing=0.0, seed=2)
    forward_m = np.array([0.45, 0.0, 0.0])
    msgs = []
    for m in scene.messages:
        if m.device == "cam1" and m.timestamp > 1.0:
            her_x = walkers[0].xy(m.timestamp)[0]
            dets = [replace(d, keypoints_m=d.keypoints_m + forward_m)
                    if abs(np.nanmean(d.keypoints_m[:, 0]) - her_x) < 0.2 else d
                    for d in m.detections]  # fmt: skip
            m = replace(m, detections=dets)
        msgs.append(m)
    scene = replace(scene, messages=msgs)
    errors = {}
    for ratio in (0.0, 0.7):
        agg = Aggregator(scene.rig, {"close_gate_ratio": ratio, "hide_missed_s": 10.0})
        err = []
        for t, truth, frame in _replay(agg, scene):
            if t > 1.2 and len(frame.bodies) == 2:  # hers: the body behind
                x = min(float(b.keypoints_m[6:8, 0].mean()) for b in frame.bodies)
                err.append(abs(x - truth[0][6:8, 0].mean()))
        assert agg.stats.bodies_created == 2 and len(err) > 40, ratio
        errors[ratio] = float(np.mean(err))
    assert errors[0.7] < 0.05 < errors[0.0], errors


def test_a_person_who_leaves_longer_than_the_coast_timeout_returns_with_her_id() -> None:
    walkers = [
        Walker(1.80, (-1.0, -0.5), (0.1, 0.0), away=((2.5, 5.5),)),  # 3 s away
        Walker(1.60, (0.5, 1.0), (0.0, -0.05)),
    ]
    scene = make_scene(walkers, cameras=3, seconds=8.0, seed=1)
    history, agg = _ids_over_time(scene, {})
    before, after = history[60][0], history[-1][0]
    assert before == after and history[-1][1] == history[60][1]
    assert agg.stats.bodies_reidentified == 1 and agg.stats.bodies_deleted >= 1
    # Without the gallery the same scene gives her a new id.
    history, _ = _ids_over_time(scene, {"reid_window_s": 1e-6})
    assert history[-1][0] != before


def test_someone_else_appearing_where_a_lost_person_was_gets_a_new_id() -> None:
    walkers = [
        Walker(1.90, (0.0, 0.0), (0.05, 0.0), leave_s=1.5),
        Walker(1.55, (0.2, 0.0), (0.05, 0.0), enter_s=3.5),  # a much smaller person
    ]
    scene = make_scene(walkers, cameras=3, seconds=6.0, seed=2)
    history, agg = _ids_over_time(scene, {})
    assert history[30][0] != history[-1][1]
    assert agg.stats.bodies_reidentified == 0


def test_a_body_its_camera_should_see_but_does_not_is_not_output(tmp_path: Path) -> None:
    # One camera, one person who walks out by the door and comes back: while she is away
    # her body coasts, but the camera that should see it does not, so it is not shown.
    over = {"people": 1, "cameras": 1, "seconds": 30.0, "population.reenter_prob": 1.0,
            "population.offview_prob": 0.0, "population.enter_prob": 0.0,
            "population.leave_prob": 0.0}  # fmt: skip
    simulate(load_config(None, "absences", over), 1, tmp_path)
    tracks = read_tracks(tmp_path / "groundtruth.jsonl")
    away = {round(f.timestamp, 3) for f in tracks if not f.bodies}
    assert len(away) > 60, "the scene has no absence"

    def shown_while_away(config: dict[str, object]) -> int:
        frames, _ = fuse_scene(tmp_path, config)
        return sum(1 for f in frames if round(f.timestamp, 3) in away and f.bodies)

    hidden, coasting = shown_while_away({}), shown_while_away({"hide_missed_s": 1e9})
    assert coasting >= 20  # about a coast timeout of frames each time she leaves
    assert hidden <= coasting // 2
