"""The teleop state machine of the robot side: :class:`TeleopLease` (no Zenoh, no threads).

One driver at a time holds the *lease*. A claim that finds the lease free
gets a fresh random secret (128 bits from :mod:`secrets`), which only that
driver receives (the claim reply goes to the querier alone); every command,
renewal and release must prove the secret (an HMAC under it, docs/bridge.md
"Wire format"), with a sequence number above the last one accepted, so that
neither a guess, a replay nor the holder's public name moves the robot.
Outputs go through ``emit(linear_x, angular_z)``:

* an accepted command is clamped (:class:`~semloc.bridge.motion.VelocityLimiter`)
  and emitted;
* no accepted command for ``deadman_timeout`` (the *deadman*), a release, the
  driver's liveliness token going (*link drop*) or :meth:`halt` emit zero at
  once, and zero is re-emitted at ``hold_hz`` until the next command
  (*zero-hold*);
* a lease with no accepted command or claim for ``lease_timeout`` expires and
  the next claim may take it.

Time comes from the injected ``clock``; :meth:`tick` runs the timers (the
bridge calls it from a watchdog thread every 10 ms, tests call it with a fake
clock). Every decision is counted in :attr:`counts`. Thread-safe (one lock;
``emit`` is called under it, so outputs keep their order).
"""
from __future__ import annotations

import secrets
import threading
import time
from collections import Counter
from dataclasses import dataclass
from typing import Callable, List, Optional, Tuple

from . import wire
from .motion import Profile, VelocityLimiter

#: how many stop events are kept (newest last)
STOP_HISTORY = 100


@dataclass
class Holder:
    """The driver that holds the lease (``secret`` never leaves the robot but in the claim reply)."""

    name: str
    secret: bytes
    since: float
    last_seen: float  # last accepted command, claim or renewal
    last_seq: int  # commands and proofs must come with a higher seq (no replays)
    last_mark_seq: int = -1  # marks likewise, on their own (they travel at another priority and may be overtaken)

    @property
    def public(self) -> str:
        return wire.public_name(self.name, self.secret)

    @property
    def token(self) -> str:
        return wire.token_tag(self.secret)


@dataclass(frozen=True)
class ClaimOutcome:
    """What the claim reply says: ``secret`` only to a granted claim."""

    granted: bool
    secret: Optional[bytes]
    holder: Optional[str]  # public name of the holder after the request
    reason: str


class TeleopLease:
    def __init__(self, profile: Profile, emit: Optional[Callable[[float, float], None]] = None,
                 clock: Callable[[], float] = time.monotonic, deadman_timeout: Optional[float] = None,
                 lease_timeout: Optional[float] = None, hold_hz: float = 5.0,
                 new_secret: Callable[[int], bytes] = secrets.token_bytes):
        self.profile = profile
        self.emit = emit
        self.clock = clock
        self.deadman_timeout = float(deadman_timeout if deadman_timeout is not None else profile.deadman_timeout)
        self.lease_timeout = float(lease_timeout if lease_timeout is not None else 2 * self.deadman_timeout)
        if not (self.deadman_timeout > 0 and self.lease_timeout > 0):
            raise ValueError("deadman_timeout and lease_timeout must be positive")
        self.hold_hz = float(hold_hz)
        self._new_secret = new_secret
        self._lock = threading.RLock()
        self._limiter = VelocityLimiter(profile)
        self.holder: Optional[Holder] = None
        self.counts: Counter = Counter()  # accepted, clamped, refused, bad_proof, replayed, no_lease, deadman, ...
        self.active = False  # a command is in force (deadman armed)
        self.stopped = False  # stopped by deadman/release/link drop/halt: zero is held
        self.last_cmd_t: Optional[float] = None
        self.last_output: Tuple[float, float] = (0.0, 0.0)
        self.stop_events: List[Tuple[float, str]] = []  # (clock time, reason), newest last
        self._last_zero = 0.0
        self.last_mark: Optional[Tuple[str, Optional[str]]] = None  # (room, scene) of the last accepted MARK

    # ------------------------------------------------------------ requests
    def claim(self, msg: wire.Claim) -> ClaimOutcome:
        """A CLAIM from a driver: take a free lease, renew or release one's own (with proof)."""
        with self._lock:
            now = self.clock()
            self._expire(now)
            h = self.holder
            if msg.release:
                if h is None:
                    return ClaimOutcome(False, None, None, "nobody holds the lease")
                if self._refusal(msg, h):
                    return ClaimOutcome(False, None, h.public, f"release refused: robot is driven by {h.public}")
                self._drop(now, "release")
                return ClaimOutcome(True, None, None, "released")
            if h is None:
                secret = self._new_secret(wire.SECRET_SIZE)
                self.holder = h = Holder(msg.name, secret, now, now, msg.seq)
                self.counts["granted"] += 1
                return ClaimOutcome(True, secret, h.public, "granted")
            if msg.has_proof and not self._refusal(msg, h):
                h.last_seen = now
                self.counts["renewed"] += 1
                return ClaimOutcome(True, h.secret, h.public, "renewed")
            if not msg.has_proof:
                self.counts["refused"] += 1
            return ClaimOutcome(False, None, h.public, f"robot is driven by {h.public}")

    def command(self, msg: wire.CmdVel) -> str:
        """A CMD_VEL: emitted (clamped) only with the holder's proof. Returns what was done:
        ``accepted``, ``released``, or the refusal counted (``no_lease``, ``bad_proof``, ``replayed``)."""
        with self._lock:
            now, h, refused = self._from_holder(msg)
            if refused:
                return refused
            if msg.release:
                self._drop(now, "release")
                return "released"
            h.last_seen = now
            self.counts["accepted"] += 1
            self.last_cmd_t = now
            self.active = True
            self.stopped = False
            v, w = self._limiter(msg.linear_x, msg.angular_z, now)
            if (v, w) != (msg.linear_x, msg.angular_z):
                self.counts["clamped"] += 1
            self._emit(v, w)
            return "accepted"

    def mark(self, msg: wire.Mark) -> str:
        """A MARK (room mark, docs/mapping.md): taken only from the holder, proving the secret with a new
        seq, like a command; it moves nothing but keeps the lease. Returns ``accepted`` or the refusal
        counted (``no_lease``, ``bad_proof``, ``replayed``); the caller publishes an accepted mark."""
        with self._lock:
            now, h, refused = self._from_holder(msg, "last_mark_seq")
            if refused:
                return refused
            h.last_seen = now
            self.counts["marks"] += 1
            self.last_mark = (msg.room, msg.scene)
            return "accepted"

    def driver_gone(self, token: str) -> bool:
        """The liveliness token ``semloc/<robot>/teleop/drivers/<token>`` went: if it is the
        holder's, stop and free the lease ("link_drop")."""
        with self._lock:
            if self.holder is None or token != self.holder.token:
                return False
            self._drop(self.clock(), "link_drop")
            return True

    def halt(self, reason: str = "halt") -> None:
        """Stop now if a command is in force (e.g. the bridge closes)."""
        with self._lock:
            if self.active:
                self._stop(self.clock(), reason)

    # ------------------------------------------------------------ timers
    def tick(self) -> None:
        """Deadman, zero-hold and lease expiry at the clock's current time."""
        with self._lock:
            now = self.clock()
            if self.active and self.last_cmd_t is not None and now - self.last_cmd_t > self.deadman_timeout:
                self._stop(now, "deadman")
            elif self.stopped and self.hold_hz > 0 and now - self._last_zero >= 1.0 / self.hold_hz:
                self._last_zero = now
                self.counts["zero_hold"] += 1
                self._emit(0.0, 0.0)
            self._expire(now)

    # ------------------------------------------------------------ views
    @property
    def holder_name(self) -> Optional[str]:
        with self._lock:
            return None if self.holder is None else self.holder.public

    def status(self) -> dict:
        """The ``teleop`` part of the bridge status (no secret in it)."""
        with self._lock:
            return {"driver": self.holder_name, "active": self.active, "stopped": self.stopped,
                    "cmd_vel": list(self.last_output), "counts": dict(self.counts),
                    "mark": None if self.last_mark is None else list(self.last_mark)}

    # ------------------------------------------------------------ internals
    def _from_holder(self, msg, seq_field: str = "last_seq") -> tuple:
        """(now, holder, None) when ``msg`` proves the current lease (see :meth:`_refusal`), else
        (now, holder or None, the reason counted: ``no_lease``, ``bad_proof``, ``replayed``)."""
        now = self.clock()
        self._expire(now)
        h = self.holder
        if h is None:
            self.counts["no_lease"] += 1
            return now, None, "no_lease"
        return now, h, self._refusal(msg, h, seq_field)

    def _refusal(self, msg, h: Holder, seq_field: str = "last_seq") -> Optional[str]:
        """None if ``msg`` proves the holder's secret with a new seq (which it then uses up),
        else the reason, counted. Marks keep their own last seq (``seq_field``): the MAC covers the
        message type, so a mark cannot be replayed as a command or a claim."""
        if not msg.proves(h.secret):
            reason = "bad_proof"
        elif msg.seq <= getattr(h, seq_field):
            reason = "replayed"
        else:
            setattr(h, seq_field, msg.seq)
            return None
        self.counts[reason] += 1
        return reason

    def _expire(self, now: float) -> None:
        h = self.holder
        if h is not None and now - h.last_seen > self.lease_timeout:
            self.counts["lease_expired"] += 1
            self.holder = None
            if self.active:  # cannot happen with lease_timeout > deadman_timeout, but never drive unheld
                self._stop(now, "lease_expired")

    def _drop(self, now: float, reason: str) -> None:
        self.holder = None
        self._stop(now, reason)

    def _stop(self, now: float, reason: str) -> None:
        self._limiter.stop(now)
        self.active = False
        self.stopped = True
        self._last_zero = now
        self.counts[reason] += 1
        self.stop_events.append((now, reason))
        del self.stop_events[:-STOP_HISTORY]
        self._emit(0.0, 0.0)

    def _emit(self, v: float, w: float) -> None:
        self.last_output = (v, w)
        if self.emit is not None:
            self.emit(v, w)
