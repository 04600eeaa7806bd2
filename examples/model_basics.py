"""Pose a body, read keypoints and Jacobians, rescale a segment, estimate a stature.

Run: ``.venv/bin/python examples/model_basics.py``
"""

from __future__ import annotations

import numpy as np

from cometh import BodyModel, estimate_height, get_layout


def main() -> None:
    body = BodyModel(height_m=1.80)
    q = body.configuration(
        position_m=[1.0, 2.0, 0.95],
        yaw_rad=np.pi / 4,
        angles={"hip_flexion_r": 0.4, "knee_flexion_r": 0.6, "elbow_flexion_l": 1.2},
    )
    layout = get_layout("body12")
    kin = body.fk(q, layout, jacobians=True)
    assert kin.jacobians is not None
    print(f"{len(layout)} keypoints; Jacobians of shape {kin.jacobians.shape}")
    wrist = layout.index("left_wrist")
    print("left wrist at", np.round(kin.positions_m[wrist], 3), "m")

    body.set_segment_scales({"ulna_l": 1.05})  # a 5 % longer left forearm
    print("after scaling:", np.round(body.landmarks(q, ["left_wrist"])[0], 3), "m")

    est = estimate_height(body.keypoints(q, layout), layout)
    print(f"stature from bone lengths: {est.height_m:.3f} m (bones used: {', '.join(est.used)})")


if __name__ == "__main__":
    main()
