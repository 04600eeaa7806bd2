"""The input side every fuser shares: validation, a thread-safe inbox, the Δ queue, the
clock guards and the counters of everything dropped.

Thread contract: one thread owns a fuser and calls ``add`` and ``step``; any other
thread may hand it messages with ``submit``, which only appends to a bounded, locked
inbox that the owner drains at the start of its next ``step`` (in arrival order).
Nothing else of a fuser may be touched from another thread.

Every message that cannot be used is dropped for one of :data:`DROP_REASONS`, counted
in the fuser's ``stats`` (in total and per device) and logged — the first time a device
has that problem, then at its 10th, 100th, 1000th … occurrence, with the count, so a
misbehaving device cannot flood the log.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cometh.errors import CometError
from cometh.fusion.sync import MeasurementQueue, SyncStats
from cometh.io import Detection, Message, Rig, parse_message
from cometh.io._jsonl import Ctx
from cometh.layouts import get_layout

__all__ = ["DROP_REASONS", "TICK_REASONS", "Intake", "IntakeStats", "decade"]

DROP_REASONS: dict[str, str] = {
    "malformed": "not a message: a field missing or of the wrong type, an unknown layout",
    "bad_shape": "an in-memory Message whose keypoints or confidences do not fit its layout",
    "unknown_device": "a device the rig does not list",
    "clock_jump": "a timestamp farther than max_clock_jump_s from the stream time",
    "out_of_range": "a coordinate beyond max_coordinate_m (wrong units?)",
    "late": "stamped at or before the previous tick minus Δ: too old to be fused",
    "duplicate": "a repeat of a (device, timestamp) already queued",
    "overflow": "the oldest queued message, dropped when the queue was full",
    "inbox_full": "submitted from another thread while the inbox was full",
}
"""Why a message is dropped, by the name its counter has in ``stats.drops``."""

TICK_REASONS: dict[str, str] = {
    "not_finite": "the tick time is not a finite number",
    "not_after": "at or before the previous tick",
    "clock_jump": "farther than max_clock_jump_s after the previous tick or the messages",
}
"""Why a ``step(t)`` is ignored (it returns the previous frame), by counter name."""

_MAX_DEVICES = 256  # per-device counters kept; further device ids share "<other>"


@dataclass
class IntakeStats:
    """What happened to the messages and ticks a fuser was given.

    Attributes:
        messages: messages given to ``add`` (directly or through ``submit``).
        accepted: messages queued for fusion.
        rejected: messages dropped (the sum of ``drops``).
        drops: count per reason of :data:`DROP_REASONS`.
        drops_by_device: the same per device id (at most 256 ids; then ``"<other>"``).
        nonfinite_keypoints: keypoints given as NaN/Infinity, read as missing (the rest of
            their message is used).
        ticks: ticks fused.
        ticks_rejected: count per reason of :data:`TICK_REASONS`.
        sync: the queue's counters (queued, used, superseded, …).
    """

    messages: int = 0
    accepted: int = 0
    rejected: int = 0
    drops: dict[str, int] = field(default_factory=dict)
    drops_by_device: dict[str, dict[str, int]] = field(default_factory=dict)
    nonfinite_keypoints: int = 0
    ticks: int = 0
    ticks_rejected: dict[str, int] = field(default_factory=dict)
    sync: SyncStats = field(default_factory=SyncStats)

    def to_dict(self) -> dict[str, Any]:
        """Every counter as JSON-able values (nested dicts for the tables)."""
        out: dict[str, Any] = {}
        for name, value in vars(self).items():
            if isinstance(value, SyncStats):
                out[name] = dict(vars(value))
            elif isinstance(value, dict):
                out[name] = {k: dict(v) if isinstance(v, dict) else v for k, v in value.items()}
            else:
                out[name] = value
        return out


class _Drop(Exception):
    def __init__(self, reason: str, detail: str, message: Message | None = None) -> None:
        self.reason, self.detail, self.message = reason, detail, message
        super().__init__(detail)


class Intake:
    """Validated, Δ-synchronised input of one fuser (see the module docstring).

    Args:
        rig: the devices (others are dropped as ``unknown_device``), or ``None``.
        stats: the fuser's stats object, updated in place.
        log: the fuser's logger.
        window_s: Δ (s). queue_size: messages the queue holds at most.
        max_clock_jump_s: a message or tick this far from the stream time is a clock jump.
        max_coordinate_m: coordinates beyond this (m) drop the message (``out_of_range``).
        inbox_size: messages the inbox holds at most between two ticks.
    """

    def __init__(
        self,
        rig: Rig | None,
        stats: IntakeStats,
        log: logging.Logger,
        *,
        window_s: float,
        queue_size: int = 10_000,
        max_clock_jump_s: float = 60.0,
        max_coordinate_m: float = 1e4,
        inbox_size: int = 100_000,
    ) -> None:
        self.rig = rig
        self.stats = stats
        self._log = log
        self.window_s = float(window_s)
        self.max_clock_jump_s = float(max_clock_jump_s)
        self.max_coordinate_m = float(max_coordinate_m)
        self._queue = MeasurementQueue(self.window_s, int(queue_size), on_drop=self._queue_drop)
        stats.sync = self._queue.stats
        self.t: float | None = None  # the last tick
        self._lock = threading.Lock()
        self._inbox: deque[Any] = deque()
        self._inbox_size = int(inbox_size)
        self._inbox_full = 0  # counted under the lock by producers, folded in by drain
        self._nonfinite_logged: set[str] = set()
        # Valid messages rejected as clock jumps, newest last: the evidence that a tick far
        # from the previous one is the stream resuming after a pause, not a bogus time.
        self._jumped: deque[Message] = deque(maxlen=1000)
        self._fresh = True  # no message queued since the stream time was set

    # ------------------------------------------------------------- other threads
    def submit(self, message: Message | Mapping[str, Any]) -> bool:
        """Hand a message over from any thread; False when the inbox is full (counted)."""
        with self._lock:
            if len(self._inbox) >= self._inbox_size:
                self._inbox_full += 1
                return False
            self._inbox.append(message)
            return True

    def drain(self) -> list[Any]:
        """The owner's side: everything submitted since the last drain, in order."""
        with self._lock:
            items = list(self._inbox)
            self._inbox.clear()
            full, self._inbox_full = self._inbox_full, 0
        for _ in range(full):
            self._count("inbox_full", "<inbox>", "inbox full: message submitted from a thread lost")
        return items

    # ------------------------------------------------------------------- owner
    def accept(self, message: Any) -> Message | None:
        """Validate one message: the :class:`Message` to queue, or ``None`` (dropped,
        counted and logged)."""
        self.stats.messages += 1
        device = _device_of(message)
        try:
            msg = self._validate(message)
        except _Drop as drop:
            if drop.reason == "late":
                self.stats.sync.late += 1
            if drop.message is not None:
                self._jumped.append(drop.message)
            self._count(drop.reason, device, drop.detail)
            return None
        return msg

    def push(self, msg: Message) -> bool:
        """Queue an accepted message (False: a duplicate, counted)."""
        if self._queue.push(msg):
            self.stats.accepted += 1
            self._fresh = False
            return True
        return False

    def begin_tick(self, t: Any) -> list[Message] | None:
        """Advance to tick ``t``: the messages synchronised there, or ``None`` when the
        tick is rejected (counted and logged; the caller returns its previous frame)."""
        real = isinstance(t, (int, float, np.integer, np.floating)) and not isinstance(t, bool)
        t_s = float(t) if real else math.nan
        if not math.isfinite(t_s):
            return self._reject_tick("not_finite", f"step({t!r}) ignored: time must be finite")
        ref = self.t if self.t is not None else self._queue.newest()
        backward = self.t is not None and t_s <= self.t
        if backward or (ref is not None and t_s - ref > self.max_clock_jump_s):
            assert ref is not None
            support = [m for m in self._jumped if abs(m.timestamp - t_s) <= self.max_clock_jump_s]
            # A jump is taken when messages stamped near it came in (the stream resumed
            # after a pause); back in time only while nothing has been fused since the
            # stream time was set (a bogus first tick), so no body holds a future time.
            far_back = backward and ref - t_s > self.max_clock_jump_s
            if not support or (backward and not (far_back and self._fresh)):
                if backward:
                    return self._reject_tick(
                        "not_after",
                        f"step({t_s:.3f}) ignored: not after the previous tick {ref:.3f}",
                    )
                what = "the previous tick" if self.t is not None else "the newest message"
                return self._reject_tick(
                    "clock_jump",
                    f"step({t_s:.3f}) ignored: a clock jump of {t_s - ref:.1f} s from {what} "
                    f"{ref:.3f} with no message near it (max_clock_jump_s = "
                    f"{self.max_clock_jump_s})",
                )
            self._log.warning(
                "stream time moves from %.3f to %.3f s (%d messages stamped near it)",
                ref, t_s, len(support),
            )  # fmt: skip
            self.t = t_s
            self._jumped.clear()
            for m in support:
                if m.timestamp > t_s - self.window_s:
                    self.push(m)
        self.t = t_s
        self.stats.ticks += 1
        return self._queue.pop_ready(t_s)

    # -------------------------------------------------------------- internals
    def _validate(self, message: Any) -> Message:
        if isinstance(message, Message):
            msg = _checked(message)
        elif isinstance(message, Mapping):
            ctx = Ctx("<message>", None)
            try:
                msg = parse_message(dict(message), ctx)
            except (CometError, TypeError, ValueError, RecursionError) as exc:
                raise _Drop("malformed", f"malformed message: {exc}") from None
            self._nonfinite(msg.device, getattr(ctx, "nonfinite", 0))
        else:
            raise _Drop("malformed", f"not a message: a {type(message).__name__}")
        msg = self._sanitised(msg)
        if self.rig is not None and self.rig.get(msg.device) is None:
            raise _Drop(
                "unknown_device",
                f"unknown device {msg.device!r} (rig has {', '.join(self.rig.ids())})",
            )
        if self.t is not None and abs(msg.timestamp - self.t) > self.max_clock_jump_s:
            raise _Drop(
                "clock_jump",
                f"timestamp {msg.timestamp:.3f} is a clock jump from the stream time "
                f"{self.t:.3f} (max_clock_jump_s = {self.max_clock_jump_s})",
                msg,
            )
        if self.t is not None and msg.timestamp <= self.t - self.window_s:
            raise _Drop(
                "late", f"timestamp {msg.timestamp:.3f} is before the window of tick {self.t:.3f}"
            )
        return msg

    def _sanitised(self, msg: Message) -> Message:
        """Non-finite keypoints read as missing (counted); a coordinate beyond
        ``max_coordinate_m`` drops the message. One pass over the message's detections
        stacked (D, K, 3)."""
        dets = msg.detections
        if not dets:
            return msg
        kp = np.stack([d.keypoints_m for d in dets])
        with np.errstate(invalid="ignore"):
            big = np.nanmax(np.abs(kp), initial=0.0)
        confs = [d.confidence for d in dets if d.confidence is not None]
        if big <= self.max_coordinate_m and (not confs or np.isfinite(np.stack(confs)).all()):
            return msg  # every value finite or NaN, and in range: the usual message
        finite: NDArray[np.bool_] = np.asarray(np.isfinite(kp).all(axis=2))  # (D, K)
        for j, d in enumerate(dets):
            if d.confidence is not None:
                finite[j] &= np.isfinite(d.confidence)
        missing = np.isnan(kp).all(axis=2)
        bad = ~finite & ~missing
        fix = [
            j
            for j, d in enumerate(dets)
            if bad[j].any() or (d.confidence is not None and not np.isfinite(d.confidence).all())
        ]
        if fix:
            dets = list(dets)
            for j in fix:
                d = dets[j]
                ok = finite[j]
                conf = None if d.confidence is None else np.where(ok, d.confidence, 0.0)
                dets[j] = Detection(
                    np.where(ok[:, None], d.keypoints_m, np.nan), conf, d.descriptor
                )
                kp[j][~ok] = np.nan
        self._nonfinite(msg.device, int(bad.sum()))
        with np.errstate(invalid="ignore"):
            big = np.nanmax(np.abs(kp), initial=0.0)
        if big > self.max_coordinate_m:
            raise _Drop(
                "out_of_range",
                f"a coordinate of {big:.3g} m, beyond max_coordinate_m = "
                f"{self.max_coordinate_m:g} (wrong units?)",
            )
        if dets is msg.detections:
            return msg
        return Message(msg.device, msg.timestamp, msg.layout, dets)

    def _nonfinite(self, device: str, n: int) -> None:
        if n <= 0:
            return
        self.stats.nonfinite_keypoints += n
        if device not in self._nonfinite_logged and len(self._nonfinite_logged) < _MAX_DEVICES:
            self._nonfinite_logged.add(device)
            self._log.warning(
                "device %r sends non-finite keypoints (NaN/Infinity): read as missing, the "
                "rest of each message is used (counted in stats.nonfinite_keypoints)",
                device,
            )

    def _queue_drop(self, reason: str, msg: Message) -> None:
        self._count(reason, msg.device, f"timestamp {msg.timestamp:.3f}: {DROP_REASONS[reason]}")

    def _count(self, reason: str, device: str, detail: str) -> None:
        st = self.stats
        st.rejected += 1
        st.drops[reason] = st.drops.get(reason, 0) + 1
        table = st.drops_by_device
        key = device if device in table or len(table) < _MAX_DEVICES else "<other>"
        per = table.setdefault(key, {})
        n = per[reason] = per.get(reason, 0) + 1
        if decade(n):
            self._log.warning(
                "device %r: message dropped (%s, %d so far): %s", key, reason, n, detail
            )

    def _reject_tick(self, reason: str, detail: str) -> list[Message] | None:
        """Count and log a rejected tick; ``None``, for ``begin_tick`` to return."""
        n = self.stats.ticks_rejected[reason] = self.stats.ticks_rejected.get(reason, 0) + 1
        if decade(n):
            self._log.warning("%s (%s, %d so far)", detail, reason, n)
        return None


def decade(n: int) -> bool:
    """1, 10, 100, 1000, …: when a repeated problem is logged again."""
    while n % 10 == 0:
        n //= 10
    return n == 1


def _device_of(message: Any) -> str:
    dev = message.device if isinstance(message, Message) else None
    if dev is None and isinstance(message, Mapping):
        dev = message.get("device")
    return dev[:64] if isinstance(dev, str) and dev else "<unnamed>"


def _checked(msg: Message) -> Message:
    """An in-memory :class:`Message` (not parsed from JSON) with its types and shapes
    checked; a copy with float arrays."""
    if not isinstance(msg.device, str) or not msg.device:
        raise _Drop("malformed", f"device must be a non-empty string, got {msg.device!r}")
    ts = msg.timestamp
    if isinstance(ts, bool) or not isinstance(ts, (int, float, np.floating, np.integer)):
        raise _Drop("malformed", f"timestamp must be a number, got {ts!r}")
    if not math.isfinite(float(ts)):
        raise _Drop("malformed", f"timestamp must be finite, got {ts!r}")
    try:
        n = len(get_layout(msg.layout))
    except (CometError, TypeError) as exc:
        raise _Drop("malformed", str(exc)) from None
    if not isinstance(msg.detections, (list, tuple)):
        raise _Drop("malformed", f"detections must be a list, got {type(msg.detections).__name__}")
    dets = []
    for j, det in enumerate(msg.detections):
        if not isinstance(det, Detection):
            raise _Drop("bad_shape", f"detection {j} is a {type(det).__name__}, not a Detection")
        try:
            kp = np.asarray(det.keypoints_m, dtype=float)
            conf = None if det.confidence is None else np.asarray(det.confidence, dtype=float)
        except (TypeError, ValueError, OverflowError) as exc:
            raise _Drop("bad_shape", f"detection {j} is not numeric: {exc}") from None
        if kp.shape != (n, 3):
            raise _Drop(
                "bad_shape", f"detection {j} has keypoints of shape {kp.shape}, "
                f"layout {msg.layout} needs ({n}, 3)",
            )  # fmt: skip
        if conf is not None:
            if conf.shape != (n,):
                raise _Drop(
                    "bad_shape", f"detection {j} has confidences of shape {conf.shape}, "
                    f"layout {msg.layout} needs ({n},)",
                )  # fmt: skip
            ok = np.isfinite(conf)
            if ((conf[ok] < 0.0) | (conf[ok] > 1.0)).any():
                raise _Drop("malformed", f"detection {j} has confidences outside [0, 1]")
        same = kp is det.keypoints_m and conf is det.confidence
        dets.append(det if same else Detection(kp, conf, det.descriptor))
    name = get_layout(msg.layout).name
    unchanged = all(a is b for a, b in zip(dets, msg.detections, strict=True))
    if isinstance(ts, float) and name == msg.layout and unchanged:
        if isinstance(msg.detections, list):
            return msg  # already as the fuser needs it: no copy
    return Message(msg.device, float(ts), name, dets)
