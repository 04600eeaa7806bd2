"""Synchronisation queue: window, out-of-order arrival, late, superseded, duplicates."""

from __future__ import annotations

from cometh.fusion.sync import MeasurementQueue
from cometh.io import Message


def msg(device: str, t: float) -> Message:
    return Message(device, t, "body12", [])


def test_window_and_out_of_order() -> None:
    q = MeasurementQueue(window_s=0.07)
    for m in [msg("a", 1.00), msg("b", 0.99), msg("a", 1.04), msg("c", 1.10), msg("b", 0.90)]:
        q.push(m)
    ready = q.pop_ready(1.05)
    assert sorted((m.device, m.timestamp) for m in ready) == [("a", 1.04), ("b", 0.99)]
    assert q.stats.superseded == 1  # a@1.00 replaced by a@1.04
    assert q.stats.late == 1  # b@0.90 is older than the window
    assert len(q) == 1  # c@1.10 waits for a later tick
    assert [m.device for m in q.pop_ready(1.12)] == ["c"]


def test_duplicates_and_overflow() -> None:
    q = MeasurementQueue(window_s=0.07, max_size=3)
    assert q.push(msg("a", 1.0))
    assert not q.push(msg("a", 1.0))
    for t in (1.1, 1.2, 1.3):
        q.push(msg("a", t))
    assert len(q) == 3 and q.stats.overflow == 1 and q.stats.duplicate == 1


def test_silent_device_never_blocks() -> None:
    q = MeasurementQueue(window_s=0.07)
    q.push(msg("a", 5.0))
    assert [m.device for m in q.pop_ready(5.01)] == ["a"]
    assert q.pop_ready(6.0) == []
