"""BandLink against the software band over pseudo-terminals, with and without a faulty relay."""

import json
import os
import stat
import threading
import time

import pytest

from device import (
    ZERO_KEY,
    AckBody,
    AckStatus,
    BandLink,
    BandNotPairedError,
    BandRefusedError,
    BandServer,
    DeliveryAlarm,
    Faults,
    FrameDecoder,
    FrameType,
    KeyFileError,
    LinkState,
    Packet,
    PortError,
    Pty,
    Relay,
    SoftBand,
    StateDirBusy,
    WrongKeyError,
    encode_frame,
    load_key,
    write_key,
)

KEY = bytes(range(32))


def make_band(tmp_path, *, key=KEY, high_water=0, pairing=False) -> SoftBand:
    state = tmp_path / "eeprom.json"
    state.write_text(json.dumps({"key": key.hex() if key else None,
                                 "high_water_reserved": high_water, "tx_reserved": 0}))
    return SoftBand(state, pairing=pairing)


class Served:
    """A software band served on a pty in a thread."""

    def __init__(self, band: SoftBand, link=None) -> None:
        self.band = band
        self.pty = Pty(link)
        self.server = BandServer(band, self.pty).start()
        self.path = self.pty.name

    def close(self) -> None:
        self.server.stop()
        self.pty.close()


@pytest.fixture
def served(tmp_path):
    s = Served(make_band(tmp_path))
    yield s
    s.close()


def open_link(tmp_path, port, key=KEY, **kw) -> BandLink:
    kw.setdefault("ping_interval", None)
    return BandLink(port, key, state_dir=tmp_path / "host", **kw)


def log_events(tmp_path) -> list[dict]:
    lines = (tmp_path / "host" / "delivery.log").read_text().splitlines()
    return [json.loads(x) for x in lines]


def test_goal_is_delivered_and_logged(tmp_path, served):
    with open_link(tmp_path, served.path) as link:
        d = link.goal(7, crossing_ms=1234, margin_mm=-5)
        assert d.ok and d.attempts == 1 and d.status == AckStatus.OK
        assert d.latency_s < 0.2 and d.band_high_water == d.seq
        assert link.clear(7).ok and link.test(0x01).ok and link.ping().ok
    kinds = [a.ftype for a in served.band.actions]
    assert kinds == [FrameType.GOAL, FrameType.CLEAR, FrameType.TEST, FrameType.PING]
    assert served.band.actions[0].body == (7, 1234, -5)
    events = [(e["event"], e.get("type")) for e in log_events(tmp_path) if e["event"] != "port"]
    assert events[:2] == [("send", "GOAL"), ("ack", "GOAL")]
    assert ("send", "CLEAR") in events and ("ack", "TEST") in events


def test_log_is_appended_and_fsynced(tmp_path, served, monkeypatch):
    import device._files as files

    synced = []
    real = os.fsync
    monkeypatch.setattr(files.os, "fsync", lambda fd: (synced.append(fd), real(fd)))
    for decision in (1, 2):
        with open_link(tmp_path, served.path) as link:
            log_fd = link.log._fd
            before = synced.count(log_fd)
            link.goal(decision)
            assert synced.count(log_fd) - before >= 2  # send and ack, each fsynced
    goals = [e for e in log_events(tmp_path) if e["event"] == "ack"]
    assert [e["decision_id"] for e in goals] == [1, 2]  # the second session appended


@pytest.mark.parametrize("faults", [
    Faults(drop=0.3),
    Faults(corrupt=0.3),
    Faults(delay=0.3, delay_s=0.15),
    Faults(duplicate=0.5),
    Faults(drop=0.15, corrupt=0.1, delay=0.1, duplicate=0.2, delay_s=0.12),
], ids=["drop", "corrupt", "delay", "duplicate", "mixed"])
def test_retransmission_recovers_faults(tmp_path, served, faults):
    with Relay(served.path, to_band=faults, to_host=faults, seed=4) as relay:
        with open_link(tmp_path, relay.path) as link:
            results = [link.goal(i) for i in range(12)]
    assert all(r.ok for r in results)
    stats = relay.stats
    assert sum(getattr(s, f) for s in stats.values()
               for f in ("dropped", "corrupted", "delayed", "duplicated")) > 0
    # every decision acted on exactly once, however often its frame arrived
    goals = [a.body.decision_id for a in served.band.actions if a.ftype == FrameType.GOAL]
    assert goals == list(range(12))
    retries = [e for e in log_events(tmp_path) if e["event"] == "retry"]
    if faults.drop or faults.corrupt:
        assert retries


def test_give_up_raises_alarm_within_a_second(tmp_path, served):
    alarms = []
    with Relay(served.path, to_band=Faults(drop=1.0)) as relay:
        with open_link(tmp_path, relay.path, on_alarm=alarms.append) as link:
            t0 = time.monotonic()
            with pytest.raises(DeliveryAlarm) as err:
                link.goal(3)
            elapsed = time.monotonic() - t0
            link.raise_on_alarm = False
            quiet = link.goal(4)
    assert 0.95 <= elapsed <= 1.3
    assert err.value.delivery.attempts == 10 and not err.value.delivery.ok
    assert "GOAL" in str(err.value) and "no ACK within 1 s" in str(err.value)
    assert not quiet.ok and quiet.alarm and len(alarms) == 2
    events = [e["event"] for e in log_events(tmp_path) if e.get("decision_id") == 3]
    assert events == ["send"] + ["retry"] * 9 + ["alarm"]
    assert served.band.actions == []


def test_host_restart_keeps_seq_growing(tmp_path, served):
    with open_link(tmp_path, served.path) as link:
        first = [link.goal(i).seq for i in range(3)]
    state = json.loads((tmp_path / "host" / "host-state.json").read_text())
    assert state["host_seq"] == first[-1]
    with open_link(tmp_path, served.path) as link:
        again = link.goal(9)
    assert again.ok and not again.resynced and again.seq > first[-1]


def test_lost_host_state_is_resynced_on_status_2(tmp_path):
    s = Served(make_band(tmp_path, high_water=500))
    try:
        with open_link(tmp_path, s.path) as link:
            d = link.goal(1)
    finally:
        s.close()
    assert d.ok and d.resynced and d.seq == 501 and d.attempts == 2
    resync = [e for e in log_events(tmp_path) if e["event"] == "resync"]
    assert resync and resync[0]["band_high_water"] == 500 and resync[0]["new_seq"] == 501
    assert [a.seq for a in s.band.actions] == [501]


class FakeBand:
    """Answers every frame with an ACK built by ``make_ack(packet)``."""

    def __init__(self, make_ack) -> None:
        self.pty = Pty()
        self.make_ack = make_ack
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self) -> None:
        dec = FrameDecoder(KEY)
        while not self.stop.is_set():
            for pkt in dec.feed(self.pty.read(0.02)):
                if isinstance(pkt, Packet):
                    self.pty.write(self.make_ack(pkt))

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        self.pty.close()


@pytest.mark.parametrize("forgery", ["wrong_key", "stale_band_seq", "other_seq"])
def test_forged_acks_are_rejected(tmp_path, forgery):
    def make_ack(pkt):
        body = AckBody(pkt.seq, AckStatus.OK, pkt.seq).pack()
        if forgery == "wrong_key":
            return encode_frame(FrameType.ACK, 1000, body, bytes(32 * [9]))
        if forgery == "stale_band_seq":  # a genuine-looking ACK with an old band seq
            return encode_frame(FrameType.ACK, 3, body, KEY)
        return encode_frame(FrameType.ACK, 1000 + pkt.seq,
                            AckBody(pkt.seq + 1, AckStatus.OK, 0).pack(), KEY)

    fake = FakeBand(make_ack)
    state = tmp_path / "host"
    state.mkdir()
    from device._link import _fingerprint

    (state / "host-state.json").write_text(
        json.dumps({"host_seq": 10, "band_seqs": {_fingerprint(KEY): 50}}))
    try:
        with open_link(tmp_path, fake.pty.path, give_up_after=0.3) as link:
            with pytest.raises(DeliveryAlarm) as err:
                link.goal(1)
    finally:
        fake.close()
    assert isinstance(err.value, WrongKeyError) == (forgery == "wrong_key")
    ignored = [e["reason"] for e in log_events(tmp_path) if e["event"] == "ignored"]
    assert ignored


def test_unpaired_band_and_refused_pair(tmp_path):
    s = Served(SoftBand(tmp_path / "eeprom.json"))  # never paired, button not held
    try:
        with open_link(tmp_path, s.path, give_up_after=0.3) as link:
            with pytest.raises(BandNotPairedError):
                link.goal(1)
            with pytest.raises(BandRefusedError) as err:
                link.pair(KEY)
            assert err.value.delivery.status == AckStatus.NOT_PAIRING
    finally:
        s.close()
    assert s.band.actions == []


def test_pair_then_goal_with_the_new_key(tmp_path):
    s = Served(SoftBand(tmp_path / "eeprom.json", pairing=True))
    try:
        with open_link(tmp_path, s.path, ZERO_KEY) as link:
            d = link.pair(KEY)
            assert d.ok and link.key == KEY
            assert link.goal(5).ok
        with open_link(tmp_path, s.path, KEY) as link:  # a later session with the key
            assert link.goal(6).ok
    finally:
        s.close()
    assert [a.ftype for a in s.band.actions] == [FrameType.PAIR, FrameType.GOAL, FrameType.GOAL]


def test_wrong_key_is_reported(tmp_path, served):
    with open_link(tmp_path, served.path, bytes(32 * [3]), give_up_after=0.3) as link:
        with pytest.raises(WrongKeyError):
            link.goal(1)
    assert served.band.actions == []


def test_ping_thread_tracks_link_state_and_reconnects(tmp_path):
    band = make_band(tmp_path)
    port = tmp_path / "band-port"
    s = Served(band)
    relay = Relay(s.path, link=str(port)).start()
    states = []
    link = open_link(tmp_path, str(port), ping_interval=0.2, down_after=0.6,
                     on_state=states.append)

    def wait_for(pred, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if pred():
                return True
            time.sleep(0.05)
        return False

    try:
        assert wait_for(lambda: link.state == LinkState.UP, 3)
        assert link.rtt_s is not None and link.rtt_s < 0.1
        relay.close()  # the port disappears (USB unplugged)
        assert not port.exists()
        assert wait_for(lambda: link.state == LinkState.DOWN, 3)
        link.raise_on_alarm = False
        assert not link.goal(1).ok
        relay = Relay(s.path, link=str(port)).start()  # and comes back
        assert wait_for(lambda: link.status().port_open and link.state != LinkState.DOWN, 3)
        link.raise_on_alarm = True
        assert link.goal(2).ok
    finally:
        link.close()
        relay.close()
        s.close()
    assert LinkState.DOWN in states and states[-1] in (LinkState.UP, LinkState.DEGRADED)
    ports = [e["state"] for e in log_events(tmp_path) if e["event"] == "port"]
    assert "lost" in ports and ports.count("open") >= 2
    assert [a.body.decision_id for a in band.actions if a.ftype == FrameType.GOAL] == [2]


def test_missing_port_busy_state_dir_and_key_files(tmp_path, served):
    with pytest.raises(PortError):
        open_link(tmp_path, str(tmp_path / "no-such-port"))
    with open_link(tmp_path, served.path):
        with pytest.raises(StateDirBusy):
            open_link(tmp_path, served.path)
    key_file = tmp_path / "band.key"
    write_key(key_file, KEY)
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    assert load_key(key_file) == KEY
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    assert load_key(raw) == KEY
    (tmp_path / "bad.key").write_text("abc")
    with pytest.raises(KeyFileError):
        load_key(tmp_path / "bad.key")
    with pytest.raises(KeyFileError):
        load_key(tmp_path / "missing.key")


def test_band_served_over_a_pyserial_port(tmp_path):
    import serial

    from device import SerialAdapter

    pty = Pty()  # the host writes on the master side; the band opens the slave with pyserial
    port = serial.Serial(pty.path, timeout=0.01)
    band = make_band(tmp_path)
    try:
        with BandServer(band, SerialAdapter(port)):
            pty.write(encode_frame(FrameType.GOAL, 1, bytes(10), KEY))
            dec, got, end = FrameDecoder(KEY), [], time.monotonic() + 2
            while not got and time.monotonic() < end:
                got = dec.feed(pty.read(0.05))
    finally:
        port.close()
        pty.close()
    assert AckBody.unpack(got[0].body).status == AckStatus.OK
    assert [a.ftype for a in band.actions] == [FrameType.GOAL]
