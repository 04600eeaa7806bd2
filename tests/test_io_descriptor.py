"""The optional appearance ``descriptor`` of a detection: file and live round trips,
byte-identical files without it, and malformed descriptors."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from cometh.errors import FormatError
from cometh.io import (
    Detection,
    Message,
    ReadStats,
    parse_message,
    read_measurements,
    write_measurements,
)
from cometh.io.measurements import MAX_DESCRIPTOR_DIM, MeasurementWriter
from cometh.live.codecs import ComethInput
from cometh.live.payloads import PayloadError, decode_measurement, message_payload
from cometh.live.topics import Topics

K = 12  # body12


def _kp(shift: float = 0.0) -> np.ndarray:
    kp = np.column_stack([np.arange(K) * 0.1 + shift, np.full(K, 0.2), np.full(K, 1.0)])
    kp[3] = np.nan
    return kp


def _messages(with_descriptor: bool) -> list[Message]:
    rng = np.random.default_rng(4)
    out = []
    for i in range(3):
        dets = []
        for j in range(2):
            desc = rng.random(16) if with_descriptor and (i + j) % 3 else None
            dets.append(Detection(_kp(j), np.linspace(0.1, 0.9, K), desc))
        out.append(Message(f"cam{i}", 0.1 * i, "body12", dets))
    return out


def _line(detection: dict) -> dict:
    return {"device": "cam0", "timestamp": 1.0, "layout": "body12", "detections": [detection]}


def test_descriptors_round_trip_through_a_file(tmp_path: Path) -> None:
    msgs = _messages(with_descriptor=True)
    write_measurements(tmp_path / "m.jsonl", msgs)
    back = list(read_measurements(tmp_path / "m.jsonl"))
    n_with = 0
    for m, b in zip(msgs, back, strict=True):
        for d, e in zip(m.detections, b.detections, strict=True):
            if d.descriptor is None:
                assert e.descriptor is None
            else:
                n_with += 1
                assert e.descriptor is not None and e.descriptor.dtype == np.float64
                np.testing.assert_array_equal(e.descriptor, d.descriptor)  # repr round-trips
            np.testing.assert_array_equal(e.keypoints_m, d.keypoints_m)
    assert 0 < n_with < 6  # a mixed file: some detections have one, some not
    # writing what was read gives the same bytes
    write_measurements(tmp_path / "again.jsonl", back)
    assert (tmp_path / "again.jsonl").read_bytes() == (tmp_path / "m.jsonl").read_bytes()


def test_a_file_without_descriptors_is_written_as_before(tmp_path: Path) -> None:
    msgs = _messages(with_descriptor=False)
    write_measurements(tmp_path / "m.jsonl", msgs)
    text = (tmp_path / "m.jsonl").read_text()
    assert "descriptor" not in text
    # the bytes are exactly the compact JSON of the documented schema, keys in order
    expected = "".join(
        json.dumps(
            {
                "device": m.device,
                "timestamp": m.timestamp,
                "layout": "body12",
                "detections": [
                    {
                        "keypoints": [
                            None if np.isnan(p).any() else [float(c) for c in p]
                            for p in d.keypoints_m
                        ],
                        "confidence": [float(c) for c in d.confidence],  # type: ignore[union-attr]
                    }
                    for d in m.detections
                ],
            },
            separators=(",", ":"),
        )
        + "\n"
        for m in msgs
    )
    assert text == expected
    back = list(read_measurements(tmp_path / "m.jsonl"))
    assert all(d.descriptor is None for m in back for d in m.detections)


def test_a_null_descriptor_is_no_descriptor() -> None:
    msg = parse_message(_line({"keypoints": [None] * K, "descriptor": None}))
    assert msg.detections[0].descriptor is None
    assert "descriptor" not in msg.detections[0].to_obj()


def test_integers_and_any_scale_are_kept_as_sent() -> None:
    msg = parse_message(_line({"keypoints": [None] * K, "descriptor": [3, -1, 0.5]}))
    np.testing.assert_array_equal(msg.detections[0].descriptor, [3.0, -1.0, 0.5])
    msg = parse_message(_line({"keypoints": [None] * K, "descriptor": [0.0] * MAX_DESCRIPTOR_DIM}))
    assert msg.detections[0].descriptor is not None
    assert msg.detections[0].descriptor.shape == (MAX_DESCRIPTOR_DIM,)


@pytest.mark.parametrize(
    ("descriptor", "field", "problem"),
    [
        ([], "detections[0].descriptor", "expected 1 to 1024 numbers, got 0"),
        ([0.5] * 1025, "detections[0].descriptor", "got 1025"),
        ("abc", "detections[0].descriptor", "expected a list"),
        ({"a": 1}, "detections[0].descriptor", "expected a list"),
        (0.5, "detections[0].descriptor", "expected a list"),
        ([0.1, float("nan")], "detections[0].descriptor[1]", "finite"),
        ([float("inf")], "detections[0].descriptor[0]", "finite"),
        ([0.1, "x"], "detections[0].descriptor[1]", "expected a number"),
        ([True, 0.2], "detections[0].descriptor[0]", "expected a number"),
        ([[0.1]], "detections[0].descriptor[0]", "expected a number"),
        ([None, 0.2], "detections[0].descriptor[0]", "expected a number"),
        ([10**400], "detections[0].descriptor[0]", "finite"),
    ],
)
def test_malformed_descriptors_are_format_errors_naming_the_field(
    descriptor: object, field: str, problem: str
) -> None:
    with pytest.raises(FormatError, match=problem) as info:
        parse_message(_line({"keypoints": [None] * K, "descriptor": descriptor}))
    assert info.value.field == field


def test_a_bad_descriptor_line_is_skipped_and_the_rest_kept(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    good = json.dumps(_line({"keypoints": [None] * K, "descriptor": [1.0, 2.0]}))
    bad = json.dumps(_line({"keypoints": [None] * K, "descriptor": []}))
    p = tmp_path / "m.jsonl"
    p.write_text(good + "\n" + bad + "\n" + good + "\n")
    with pytest.raises(FormatError, match=r":2: field 'detections\[0\].descriptor'"):
        list(read_measurements(p))
    stats = ReadStats()
    with caplog.at_level(logging.WARNING, logger="cometh.io"):
        kept = list(read_measurements(p, on_error="skip", stats=stats))
    assert len(kept) == 2 and stats.skipped == 1
    assert "descriptor" in caplog.text


def test_writing_a_non_finite_descriptor_is_an_error_and_keeps_the_old_file(
    tmp_path: Path,
) -> None:
    p = tmp_path / "m.jsonl"
    write_measurements(p, _messages(with_descriptor=False))
    before = p.read_bytes()
    bad = Message("cam0", 0.0, "body12", [Detection(_kp(), None, np.array([0.1, np.nan]))])
    with pytest.raises(FormatError, match="finite"), MeasurementWriter(p) as w:
        w.write(bad)
    assert p.read_bytes() == before
    for desc in (np.zeros(0), np.zeros((2, 2)), np.zeros(MAX_DESCRIPTOR_DIM + 1)):
        with pytest.raises(ValueError, match="1-D with 1 to 1024"):
            Detection(_kp(), None, desc).to_obj()


def test_descriptors_travel_through_the_live_payload_codec() -> None:
    msgs = _messages(with_descriptor=True)
    codec = ComethInput(Topics("site"))
    for m in msgs:
        payload = message_payload(m, extra={"seq": 3})
        for got in (decode_measurement(payload, m.device), codec.decode(payload, m.device, 10**6)):
            for d, e in zip(m.detections, got.detections, strict=True):
                if d.descriptor is None:
                    assert e.descriptor is None
                else:
                    np.testing.assert_array_equal(e.descriptor, d.descriptor)


def test_a_bad_descriptor_payload_is_dropped_as_bad_schema_naming_the_field() -> None:
    obj = _line({"keypoints": [None] * K, "descriptor": [0.1, float("nan")]})
    payload = json.dumps(obj).encode()  # Python writes the NaN token
    with pytest.raises(PayloadError) as info:
        decode_measurement(payload, "cam0")
    assert info.value.reason == "bad_schema"
    assert "descriptor[1]" in info.value.detail
    bad = Message("cam0", 0.0, "body12", [Detection(_kp(), None, np.array([np.inf]))])
    with pytest.raises(ValueError, match="finite"):
        message_payload(bad)
