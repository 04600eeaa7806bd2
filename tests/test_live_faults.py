"""Faults the live system survives, each against a real mosquitto (issue 12): the broker
killed and restarted mid-stream, a device that vanishes, hostile or broken input, and a
service started before its broker. Real time, bounded waits, 127.0.0.1 only."""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import live_helpers
from cometh.io import Detection, Message
from cometh.live.brokers import Mosquitto, free_port
from cometh.live.mqtt import MqttTransport, parse_broker
from cometh.live.payloads import message_payload
from cometh.live.topics import Topics
from live_helpers import LiveSite, Probe, Procs, ReplayThread, make_scene, wait_for

broker = live_helpers.broker
procs = live_helpers.procs


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_scene(tmp_path_factory.mktemp("faults") / "scene", 2, 3, 12.0, 4)


def _ids(frame: dict[str, object]) -> set[int]:
    return {int(b["id"]) for b in frame["bodies"]}  # type: ignore[attr-defined, index]


def _ids_since(site: LiveSite, t_wall: float) -> list[set[int]]:
    return [_ids(f) for f, a in site.frames() if a >= t_wall]


def test_broker_killed_and_restarted_mid_stream(broker: Mosquitto, scene: Path) -> None:
    site = LiveSite(broker.address, "k", scene / "rig.json").start()
    rep = ReplayThread(scene / "measurements.jsonl", broker.address, "k").start()
    try:
        wait_for(lambda: any(len(_ids(f)) == 2 for f, _ in site.frames()[-5:]), 20,
                 "both people tracked")  # fmt: skip
        time.sleep(1.0)
        before = _ids(site.frames()[-1][0])
        broker.kill()
        time.sleep(0.2)
        broker.start()
        up = time.time()
        # serve, the replayed devices and the subscriber are back within 3 s
        wait_for(lambda: site.transport.connections >= 2, 3, "serve reconnected")
        wait_for(lambda: all(t.connections >= 2 for t in rep.replayer.transports.values()),  # type: ignore[attr-defined]
                 3, "replay reconnected")  # fmt: skip
        wait_for(lambda: any(_ids_since(site, up)), 3, "fused frames with bodies again")
        time.sleep(1.0)
        after = _ids_since(site, up + 0.5)
    finally:
        rep.close()
        site.close()
    assert len(before) == 2
    assert after and all(ids == before for ids in after)  # outage < coast timeout: same ids


def test_a_device_that_vanishes_is_reported_offline_and_never_blocks_ticks(
    broker: Mosquitto, scene: Path, procs: Procs, tmp_path: Path
) -> None:
    site = LiveSite(broker.address, "v", scene / "rig.json").start()
    try:
        rep = procs.start("replay", str(scene / "measurements.jsonl"), "--loop", "--site", "v",
                          "--broker", broker.address, log=tmp_path / "replay.log")  # fmt: skip
        wait_for(lambda: all(site.status().get("devices", {}).get(f"cam{i}", {}).get("state")
                             == "online" for i in range(3)), 30, "devices online")  # fmt: skip
        time.sleep(1.0)
        rep.send_signal(signal.SIGKILL)  # no clean disconnect: the broker sends the wills
        rep.wait(10)
        killed = time.time()
        wait_for(lambda: all(site.service.stats.devices[f"cam{i}"].state == "offline"
                             for i in range(3)), 5, "offline by the wills")  # fmt: skip
        ticks = site.service.stats.ticks
        time.sleep(1.0)
        ticked = site.service.stats.ticks - ticks
        status = wait_for(lambda: (s := site.status()) and s["devices"]["cam0"]["state"]
                          == "offline" and s, 3, "status naming them offline")  # fmt: skip
        # the bodies coast, then go after the coast timeout (1 s), while frames go on
        wait_for(lambda: site.frames()[-1][0]["bodies"] == [], 3, "unseen bodies deleted")
        gone = time.time() - killed
    finally:
        site.close()
    assert 25 <= ticked <= 35  # 30 Hz, unaffected
    assert status["devices"]["cam1"]["state"] == "offline"
    assert gone < 3.0


def _msg(device: str, t: float) -> bytes:
    kp = np.zeros((12, 3))
    return message_payload(Message(device, t, "body12", [Detection(kp)]))


def test_hostile_input_is_counted_and_the_other_devices_bodies_go_on(
    broker: Mosquitto, scene: Path, procs: Procs, tmp_path: Path
) -> None:
    """serve and the devices are processes of their own, as deployed; the attacker is here."""
    probe = Probe(broker.address, "cometh/h/tracks", "cometh/h/aggregator/status")
    attacker = MqttTransport(parse_broker(broker.address), "attacker")
    attacker.start()
    t = Topics("h")

    def status() -> dict[str, Any]:
        return probe.get(t.aggregator_status) or {}

    def ids_since(t_wall: float) -> list[set[int]]:
        return [_ids(f) for f, a in probe.of(t.tracks) if a >= t_wall]

    try:
        serve = procs.start("serve", "--site", "h", "--broker", broker.address, "--rig",
                            str(scene / "rig.json"), log=tmp_path / "serve.log")  # fmt: skip
        wait_for(lambda: status().get("state") == "online", 60, "serve online")
        procs.start("replay", str(scene / "measurements.jsonl"), "--site", "h", "--broker",
                    broker.address, log=tmp_path / "replay.log")  # fmt: skip
        assert attacker.wait_connected(5)
        wait_for(lambda: any(len(ids) == 2 for ids in ids_since(time.time() - 0.2)), 20,
                 "both people tracked")  # fmt: skip
        before = ids_since(0)[-1]
        start = time.time()
        attacker.publish(t.measurements("cam0"), b"\x00\x01garbage\xff")
        attacker.publish(t.measurements("cam0"), b'{"device": "cam0", "timestamp": "soon"}')
        attacker.publish(t.measurements("cam0"), b'{"pad":"' + b"x" * 2_000_000 + b'"}')
        attacker.publish(t.measurements("ghost"), _msg("ghost", time.time()))
        attacker.publish(t.measurements("cam2"), _msg("cam1", time.time()))
        attacker.flush(10)
        start = time.time()
        # A flood on cam0's topic, within one second. serve reads it at what its MQTT
        # client reads per second (paho: about 9000 small messages/s on this session's
        # 2-vCPU machine, measured), and the backlog delays every device's messages. With
        # 10 000 messages after a 10 MB payload, cam1's and cam2's were 0.6-0.9 s late
        # there, past the latency allowance, and the bodies were lost after the 1 s coast
        # timeout in 7 of 8 runs (at 39ee450 too). 3000 messages are 10 times cam0's
        # allowed rate, and a 2 MB payload is twice the limit.
        n = 3_000
        for i in range(n):
            attacker.publish(t.measurements("cam0"), b"[%d]" % i)
        attacker.flush(10)
        flood_s = time.time() - start

        def flood_counted() -> int:
            d = status().get("drops", {})
            return int(d.get("rate_limited", 0) + d.get("bad_schema", 0))

        def settled() -> bool:  # no new drop over one status period
            now = flood_counted()
            time.sleep(1.2)
            return flood_counted() == now > 0

        wait_for(settled, 20, "the drop counts to settle")
        drops = status()["drops"]
        time.sleep(1.0)
        after = ids_since(time.time() - 1.0)
        final = status()
    finally:
        attacker.stop()
        probe.close()
    assert live_helpers.stop(serve) == 0  # it stayed up and stops cleanly
    assert flood_s < 1.0
    assert drops["not_utf8"] == 1 and drops["too_large"] == 1
    assert drops["unknown_device"] == 1 and drops["wrong_device"] == 1
    # Every flood message that reached serve was counted (throttled at 300 messages/s,
    # cheaply, or rejected; cam0's own messages share its bucket during the flood);
    # mosquitto itself drops QoS-0 messages queued beyond 1000 for a subscriber that is
    # behind (max_queued_messages), and says so in its log.
    counted = drops["rate_limited"] + drops["bad_schema"] - 1
    assert counted >= n or (
        counted > n // 2 and "Outgoing messages are being dropped" in broker.log_path.read_text()
    )
    assert "ghost" not in final["devices"]
    assert len(before) == 2 and after and all(ids == before for ids in after)
    delays = {d: final["devices"][d]["delay_ms"]["p99"] for d in ("cam1", "cam2")}
    print(f"flood sent in {flood_s:.2f} s; drops {drops}; other devices' delay p99 {delays}")


def test_serve_started_before_the_broker_connects_when_it_comes_up() -> None:
    live_helpers.require_live()
    port = free_port()
    address = f"127.0.0.1:{port}"
    from cometh.fusion import Aggregator
    from cometh.live import LiveService, ServiceConfig
    from cometh.live.service import offline_will

    transport = MqttTransport(parse_broker(address), "early", offline_will("e"))
    svc = LiveService(Aggregator(), transport, ServiceConfig("e"))
    svc.start()
    mosq = Mosquitto(port)
    try:
        time.sleep(1.5)
        assert not transport.connected
        assert svc.stats.ticks > 20  # the clock ticks regardless
        mosq.start()
        up = time.time()
        assert transport.wait_connected(3.0)
        probe = Probe(address, "cometh/e/aggregator/status")
        try:
            status = wait_for(lambda: probe.get("cometh/e/aggregator/status"), 3, "status")
        finally:
            probe.close()
        connected_after_s = time.time() - up
    finally:
        svc.stop()
        mosq.close()
    assert status["state"] == "online"
    assert connected_after_s < 3.0
