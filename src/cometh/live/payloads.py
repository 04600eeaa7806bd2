"""Payloads on the wire: one JSON document per MQTT message (docs/live.md).

A measurement payload is exactly one ``measurements.jsonl`` line (docs/formats.md), UTF-8;
a tracks payload is one ``tracks.jsonl`` line. Every field of a line travels, including a
detection's optional appearance ``descriptor``. Decoding never raises anything but
:class:`PayloadError`, whose ``reason`` is one of :data:`PAYLOAD_DROP_REASONS`, so a
network thread can count and skip whatever arrives.
"""

from __future__ import annotations

import json
from typing import Any

from cometh.errors import CometError
from cometh.io import Frame, Message, parse_message

__all__ = [
    "DEFAULT_MAX_PAYLOAD_BYTES",
    "PAYLOAD_DROP_REASONS",
    "PayloadError",
    "decode_json",
    "decode_measurement",
    "encode_json",
    "frame_payload",
    "message_payload",
]

DEFAULT_MAX_PAYLOAD_BYTES = 1_000_000
"""Largest accepted measurement payload (a 7-person coco17 message is ~ 4 KB)."""

PAYLOAD_DROP_REASONS = ("too_large", "not_utf8", "bad_json", "bad_schema", "wrong_device")
"""Why a payload was dropped before reaching the aggregator:

- ``too_large``: more bytes than the limit (``--max-payload``);
- ``not_utf8`` / ``bad_json``: not a UTF-8 JSON document;
- ``bad_schema``: JSON, but not a valid measurements line (the log names the field);
- ``wrong_device``: its ``device`` differs from the device level of its topic.
"""


class PayloadError(CometError):
    """A payload that cannot be used.

    Attributes:
        reason: one of :data:`PAYLOAD_DROP_REASONS`.
        detail: what is wrong, for the log.
    """

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}")


def decode_json(payload: bytes, max_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES) -> Any:
    """Size-check, UTF-8-decode and parse one JSON document.

    Raises:
        PayloadError: ``too_large``, ``not_utf8`` or ``bad_json``.
    """
    if len(payload) > max_bytes:
        raise PayloadError("too_large", f"{len(payload)} bytes (limit {max_bytes})")
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PayloadError("not_utf8", str(exc)) from None
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise PayloadError("bad_json", str(exc)[:200]) from None


def decode_measurement(
    payload: bytes, device: str | None = None, max_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES
) -> Message:
    """One measurement payload -> :class:`~cometh.io.Message`.

    Args:
        payload: the MQTT payload.
        device: the device level of its topic; the payload's ``device`` must equal it.
        max_bytes: size limit.

    Raises:
        PayloadError: with the reason it was dropped.
    """
    obj = decode_json(payload, max_bytes)
    try:
        msg = parse_message(obj)
    except (CometError, TypeError, ValueError, KeyError, AttributeError) as exc:
        raise PayloadError("bad_schema", str(exc)[:300]) from None
    if device is not None and msg.device != device:
        raise PayloadError(
            "wrong_device", f"payload of device {msg.device!r} on the topic of {device!r}"
        )
    return msg


def encode_json(obj: Any) -> bytes:
    """Compact JSON (no NaN tokens), UTF-8."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")


def message_payload(message: Message, extra: dict[str, Any] | None = None) -> bytes:
    """A measurement payload; ``extra`` fields are appended (readers ignore them).

    Raises:
        ValueError: a detection's descriptor is not 1 to 1024 finite numbers.
    """
    obj = message.to_obj()
    if extra:
        obj.update(extra)
    return encode_json(obj)


def frame_payload(frame: Frame) -> bytes:
    """A tracks payload: one ``tracks.jsonl`` line."""
    return encode_json(frame.to_obj())
