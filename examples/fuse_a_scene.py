"""Simulate a short scene, fuse it message by message with the Aggregator, score it.

Run: ``.venv/bin/python examples/fuse_a_scene.py``
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from cometh import Aggregator, read_measurements, read_tracks
from cometh.eval import evaluate
from cometh.sim import load_config, simulate


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        scene = Path(tmp)
        simulate(
            load_config(None, "panoptic", {"people": 2, "cameras": 3, "seconds": 5.0}), 7, scene
        )
        messages = list(read_measurements(scene / "measurements.jsonl"))
        truth = list(read_tracks(scene / "groundtruth.jsonl"))

        agg = Aggregator(rig=scene / "rig.json")
        frames, i = [], 0
        for tick in truth:  # tick on the truth's 30 Hz grid
            # feed what a live aggregator would have received by then (35 ms latency)
            while i < len(messages) and messages[i].timestamp <= tick.timestamp + 0.05:
                agg.add(messages[i])
                i += 1
            frames.append(agg.step(tick.timestamp))

    last = frames[-1]
    print(f"{len(last.bodies)} bodies at t = {last.timestamp:.2f} s")
    for body in last.bodies:
        assert body.joint_angles is not None and body.height is not None
        knee = body.joint_angles["knee_flexion_l"]
        print(f"  id {body.id}: height {body.height:.2f} m, left knee {knee:.2f} rad")
    result = evaluate(frames, truth)
    print(f"HOTA {100 * result.hota.hota:.1f}, MPJPE {100 * result.pose.mpjpe_m:.1f} cm")


if __name__ == "__main__":
    main()
