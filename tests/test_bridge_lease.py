"""The teleop state machine (semloc.bridge.lease.TeleopLease) on a fake clock: no Zenoh, no sleeps."""
import pytest

from semloc.bridge import wire
from semloc.bridge.lease import TeleopLease
from semloc.bridge.motion import Profile


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t

    def advance(self, dt):
        self.t += dt


class Robot:
    """A lease with a fake clock and the outputs it emitted."""

    def __init__(self, **kw):
        self.clock = Clock()
        self.out = []
        self.lease = TeleopLease(Profile(), lambda v, w: self.out.append((self.clock.t, v, w)), self.clock, **kw)

    def tick_for(self, seconds, step=0.01):
        for _ in range(round(seconds / step)):
            self.clock.advance(step)
            self.lease.tick()


class Driver:
    """What a TeleopClient sends, without Zenoh."""

    def __init__(self, name="alice@laptop"):
        self.name, self.seq, self.secret = name, 0, None

    def _seq(self):
        self.seq += 1
        return self.seq

    def claim(self, release=False, secret=None):
        return wire.decode(wire.encode_claim(self._seq(), 0.0, self.name, secret or self.secret, release))

    def cmd(self, v, w, release=False, secret=None):
        return wire.decode(wire.encode_cmd_vel(self._seq(), 0.0, secret or self.secret, v, w, release))

    def mark(self, room, scene=None, secret=None):
        return wire.decode(wire.encode_mark(self._seq(), 0.0, secret or self.secret, room, scene))


def take(robot, driver):
    out = robot.lease.claim(driver.claim())
    assert out.granted and len(out.secret) == wire.SECRET_SIZE
    driver.secret = out.secret
    return out


def test_claim_gives_a_secret_and_only_a_public_name_is_shown():
    r, a = Robot(), Driver("alice@laptop")
    out = take(r, a)
    public = r.lease.holder_name
    assert out.holder == public and public.startswith("alice@laptop#") and len(public) == len("alice@laptop#") + 8
    st = r.lease.status()
    assert st["driver"] == public
    assert out.secret.hex() not in repr(st) and out.secret.hex()[:8] not in public  # the tag is a hash, not the secret
    # a second driver is refused, and told only the public name
    b = Driver("bob")
    refused = r.lease.claim(b.claim())
    assert not refused.granted and refused.secret is None
    assert refused.reason == f"robot is driven by {public}" and out.secret.hex() not in refused.reason
    assert r.lease.counts["refused"] == 1


def test_only_the_holders_proof_moves_the_robot():
    r, a, b = Robot(), Driver(), Driver("bob")
    take(r, a)
    assert r.lease.command(a.cmd(0.0625, 0.0)) == "accepted"
    assert r.out[-1][1:] == (0.0625, 0.0)
    n = len(r.out)
    # a driver that knows the public name (and any guess at a secret) is refused
    for guess in (b"\0" * 16, r.lease.holder_name.encode()[:16].ljust(16, b"\0"), bytes(range(16))):
        assert r.lease.command(b.cmd(-0.4, 0.0, secret=guess)) == "bad_proof"
    assert r.lease.command(b.cmd(0.0, 0.0, release=True, secret=b"x" * 16)) == "bad_proof"
    rel = r.lease.claim(b.claim(release=True, secret=b"y" * 16))
    assert not rel.granted and "release refused" in rel.reason
    assert len(r.out) == n and r.lease.holder_name is not None and r.lease.counts["bad_proof"] == 5
    # a replayed command of the holder (same bytes) is refused too
    msg = a.cmd(0.1, 0.0)
    assert r.lease.command(msg) == "accepted"
    assert r.lease.command(msg) == "replayed"
    # a tampered command (velocity changed, MAC kept) fails the proof
    raw = bytearray(wire.encode_cmd_vel(a._seq(), 0.0, a.secret, 0.1, 0.0))
    raw[16:20] = wire.CMD_BODY.pack(0.5, 0.0)[:4]
    assert r.lease.command(wire.decode(bytes(raw))) == "bad_proof"


def test_only_the_holder_marks_rooms_and_a_mark_moves_nothing():
    r, a, b = Robot(), Driver(), Driver("bob")
    assert r.lease.mark(a.mark("lab", secret=b"k" * 16)) == "no_lease"
    take(r, a)
    assert r.lease.command(a.cmd(0.05, 0.0)) == "accepted"
    n = len(r.out)
    early = a.mark("lab", "laboratory")  # made before the next command, delivered after it (lower priority)
    assert r.lease.command(a.cmd(0.05, 0.0)) == "accepted"
    assert r.lease.mark(early) == "accepted"  # marks keep their own seq: an overtaken mark still counts
    assert r.lease.status()["mark"] == ["lab", "laboratory"] and r.lease.counts["marks"] == 1
    assert r.lease.mark(early) == "replayed"  # but the same mark twice does not
    for guess in (bytes(16), r.lease.holder_name.encode()[:16].ljust(16, b"\0")):
        assert r.lease.mark(b.mark("garage", secret=guess)) == "bad_proof"
    assert r.lease.status()["mark"] == ["lab", "laboratory"] and len(r.out) == n + 1  # no output from a mark
    # a mark renews the lease like a command
    r.clock.advance(0.9 * r.lease.lease_timeout)
    assert r.lease.mark(a.mark("")) == "accepted"
    r.clock.advance(0.9 * r.lease.lease_timeout)
    r.lease.tick()
    assert r.lease.holder_name is not None and r.lease.status()["mark"] == ["", None]


def test_no_command_without_a_lease():
    r, a = Robot(), Driver()
    assert r.lease.command(a.cmd(0.1, 0.0, secret=b"k" * 16)) == "no_lease"
    assert r.out == [] and r.lease.counts["no_lease"] == 1


def test_commands_are_clamped_to_speed_and_acceleration():
    r, a = Robot(), Driver()
    take(r, a)
    for _ in range(20):
        r.clock.advance(0.05)
        r.lease.command(a.cmd(9.0, -9.0))
    vs = [v for _, v, _ in r.out]
    assert max(vs) == 0.5 and min(w for _, _, w in r.out) == -1.5
    # acceleration limit: over 0.1 s at most for the first command, then over the 0.05 s elapsed
    assert vs[0] == pytest.approx(0.8 * 0.1) and vs[1] - vs[0] == pytest.approx(0.8 * 0.05)
    assert r.lease.counts["clamped"] == 20


def test_deadman_stops_after_the_timeout_and_zero_is_held():
    r, a = Robot(lease_timeout=10.0), Driver()
    take(r, a)
    r.lease.command(a.cmd(0.0625, 0.25))
    t_last = r.clock.t
    r.tick_for(0.49)
    assert r.out[-1][1:] == (0.0625, 0.25) and r.lease.active
    r.tick_for(0.03)
    t_stop, v, w = next(o for o in r.out if o[1:] == (0.0, 0.0))
    assert 0.5 < t_stop - t_last <= 0.51 and r.lease.stop_events[-1][1] == "deadman"
    assert not r.lease.active and r.lease.stopped
    # zero-hold: zero again at 5 Hz until the next command
    r.tick_for(1.0)
    zeros = [t for t, v, w in r.out if (v, w) == (0.0, 0.0)]
    assert len(zeros) == 1 + 5 and r.lease.counts["zero_hold"] == 5
    assert all(0.19 <= b - a_ <= 0.21 for a_, b in zip(zeros, zeros[1:]))
    # the next command of the holder drives again and ends the hold
    r.lease.command(a.cmd(0.03125, 0.0))
    assert r.out[-1][1:] == (0.03125, 0.0) and not r.lease.stopped
    r.tick_for(0.3)
    assert r.out[-1][1:] == (0.03125, 0.0)


def test_a_stopped_robot_whose_lease_expires_stays_stopped():
    r, a = Robot(), Driver()
    take(r, a)
    r.lease.command(a.cmd(0.0625, 0.0))
    r.tick_for(2.0)
    assert r.lease.holder_name is None and r.lease.counts["lease_expired"] == 1
    assert r.lease.command(a.cmd(0.0625, 0.0)) == "no_lease"
    assert r.out[-1][1:] == (0.0, 0.0) and r.lease.counts["zero_hold"] >= 7


def test_release_stops_at_once_and_frees_the_lease():
    for by in ("cmd_vel", "claim"):
        r, a, b = Robot(), Driver(), Driver("bob")
        take(r, a)
        r.lease.command(a.cmd(0.0625, 0.0))
        if by == "cmd_vel":
            assert r.lease.command(a.cmd(0.0, 0.0, release=True)) == "released"
        else:
            assert r.lease.claim(a.claim(release=True)).granted
        assert r.out[-1][1:] == (0.0, 0.0) and r.lease.stop_events[-1][1] == "release"
        assert r.lease.holder_name is None
        # the old secret is worth nothing now, and another driver may claim
        assert r.lease.command(a.cmd(0.1, 0.0)) == "no_lease"
        take(r, b)
        assert r.lease.holder_name.startswith("bob#")


def test_lease_expires_after_silence_and_renewal_keeps_it():
    r, a, b = Robot(), Driver(), Driver("bob")
    take(r, a)
    assert r.lease.lease_timeout == 1.0  # twice the deadman by default
    r.tick_for(0.9)
    renewed = r.lease.claim(a.claim())  # with proof: the same lease, same secret
    assert renewed.granted and renewed.secret == a.secret and renewed.reason == "renewed"
    r.tick_for(0.9)
    assert not r.lease.claim(b.claim()).granted  # 0.9 s after the renewal: still held
    r.tick_for(0.2)
    assert r.lease.holder_name is None and r.lease.counts["lease_expired"] == 1
    assert r.lease.command(a.cmd(0.1, 0.0)) == "no_lease"  # an expired secret does not drive
    take(r, b)


def test_link_drop_of_the_holders_token_stops_and_frees():
    r, a = Robot(), Driver()
    take(r, a)
    r.lease.command(a.cmd(0.0625, 0.0))
    assert not r.lease.driver_gone("0123456789abcdef")  # someone else's token
    assert r.lease.active
    assert r.lease.driver_gone(wire.token_tag(a.secret))
    assert r.out[-1][1:] == (0.0, 0.0) and r.lease.stop_events[-1][1] == "link_drop"
    assert r.lease.holder_name is None


def test_halt_stops_only_a_moving_robot():
    r, a = Robot(), Driver()
    r.lease.halt("close")
    assert r.out == []
    take(r, a)
    r.lease.command(a.cmd(0.0625, 0.0))
    r.lease.halt("close")
    assert r.out[-1][1:] == (0.0, 0.0) and r.lease.stop_events[-1][1] == "close"


def test_bad_timeouts_are_refused():
    with pytest.raises(ValueError):
        TeleopLease(Profile(), deadman_timeout=0)
