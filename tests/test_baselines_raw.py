"""Raw per-device output and the fuser registry."""

import numpy as np
import pytest

from cometh.baselines import METHODS, RawFuser, make_fuser
from cometh.errors import ConfigError
from cometh.io import Detection, Message


def test_raw_outputs_every_detection_once_with_fresh_ids() -> None:
    f = RawFuser()
    kp = np.zeros((12, 3))
    f.add(Message("a", 0.0, "body12", [Detection(kp), Detection(kp + 1)]))
    f.add(Message("b", 0.01, "body12", [Detection(kp)]))
    assert [b.id for b in f.step(0.02).bodies] == [1, 2, 3]
    assert f.step(0.05).bodies == []  # used once
    f.add(Message("a", 0.06, "body12", [Detection(kp)]))
    assert [b.id for b in f.step(0.07).bodies] == [4]


def test_registry_builds_every_method_and_rejects_bad_input() -> None:
    for m in METHODS:
        f = make_fuser(m, None, layout="coco17")
        assert f.add({"device": "a", "timestamp": 0.0, "layout": "body12", "detections": []})
        assert not f.add({"device": "a"})  # malformed: logged, False
        assert f.step(0.0).layout == "coco17"
    with pytest.raises(ConfigError, match="valid methods"):
        make_fuser("nope")
    with pytest.raises(ConfigError, match="unknown"):
        make_fuser("befine", None, {"no_such_field": 1})
