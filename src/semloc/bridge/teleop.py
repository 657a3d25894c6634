"""The laptop side of teleoperation: :class:`TeleopClient` (no terminal needed).

It claims the robot's single-driver lease (the reply brings the lease secret,
which only this client receives), holds a liveliness token so the bridge sees
it leave, and sends ``cmd_vel`` at a steady rate, each command proving the
secret (docs/bridge.md); the bridge's deadman stops the robot when these
stop. Others see only its public name, ``<name>#<tag>``. Keys map to target
velocities:

    w / s   faster forward / backward (one linear step)
    a / d   turn left / right (one angular step)
    space   stop (targets to zero)
    q       quit (release the robot)

:meth:`TeleopClient.mark` sends a room mark ("this is the kitchen", docs/mapping.md) under the
same lease: only the driver marks.
"""
from __future__ import annotations

from semloc.bridge.errors import BridgeError

import getpass
import logging
import re
import socket
import threading
import time
from typing import Callable, Optional

from . import wire
from .bridge import qos
from .motion import Profile, VelocityLimiter
from .session import Keys


log = logging.getLogger("semloc.teleop")


class TeleopRefused(BridgeError, RuntimeError):
    """The robot is driven by someone else, refused us, or did not answer."""


def default_driver_name() -> str:
    """``user@host`` reduced to what a driver name may hold (docs/bridge.md), at most 32 characters."""
    try:
        user = getpass.getuser()
    except (KeyError, OSError):  # no passwd entry / no login name
        user = "driver"
    raw = f"{user}@{socket.gethostname().split('.')[0]}"
    name = re.sub(r"[^A-Za-z0-9_.@-]", "-", raw)[:32]
    return name or "driver"


class TeleopClient:
    def __init__(self, session, robot: str, profile: Optional[Profile] = None, rate_hz: float = 20.0,
                 linear_step: Optional[float] = None, angular_step: Optional[float] = None,
                 name: Optional[str] = None, clock: Callable[[], float] = time.monotonic):
        import zenoh

        self._zenoh = zenoh
        self.session = session
        self.keys = Keys(robot)
        self.robot = robot
        self.profile = profile or Profile()
        self.rate_hz = float(rate_hz)
        if not self.rate_hz > 1.0 / self.profile.deadman_timeout:
            raise ValueError(f"send rate {rate_hz} Hz is too slow for a {self.profile.deadman_timeout} s deadman")
        self.linear_step = linear_step if linear_step is not None else self.profile.max_linear / 5
        self.angular_step = angular_step if angular_step is not None else self.profile.max_angular / 5
        self.name = wire.check_driver_name(name if name is not None else default_driver_name())
        self.clock = clock
        self.target = (0.0, 0.0)
        self.limiter = VelocityLimiter(self.profile)
        self.sent = 0
        self.seq = 0
        self.secret: Optional[bytes] = None  # the lease secret, from a granted claim
        self.holder: Optional[str] = None  # public name of the holder, as the robot last said
        self._lock = threading.Lock()
        self._seq_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._token = None
        self._pub = session.declare_publisher(self.keys.cmd_vel, **qos("cmd_vel"))
        self._mark_pub = session.declare_publisher(self.keys.mark, **qos("mark"))
        self.marks_sent = 0
        self._robot_marks: Optional[int] = None  # the robot's count of accepted marks, from its last status
        self._status_sub = session.declare_subscriber(self.keys.status, self._on_status)  # it confirms marks

    @property
    def public_name(self) -> Optional[str]:
        """What the robot shows for us while we hold the lease (``<name>#<tag>``)."""
        return None if self.secret is None else wire.public_name(self.name, self.secret)

    # ------------------------------------------------------------ lease
    def _next_seq(self) -> int:
        with self._seq_lock:
            self.seq += 1
            return self.seq

    def _claim_query(self, release: bool, timeout: float):
        payload = wire.encode_claim(self._next_seq(), time.time(), self.name, self.secret, release)
        replies = self.session.get(self.keys.claim, payload=payload, timeout=timeout)
        for reply in replies:
            if reply.ok is not None:
                body = reply.ok.payload.to_bytes()
                d = wire.Decoder()
                msg = d(body, expect=wire.CLAIM_REPLY)
                if msg is not None:
                    return msg
                if wire.is_version_1(body):
                    raise TeleopRefused(f"robot {self.robot!r} runs an old semloc (wire version 1): "
                                        "upgrade semloc on the robot")
                raise TeleopRefused(f"robot {self.robot!r} sent a bad claim reply ({d.last_error})")
            if reply.err is not None:
                raise TeleopRefused(f"robot {self.robot!r} refused the claim: "
                                    f"{reply.err.payload.to_bytes().decode('utf-8', 'replace')}")
        return None

    def claim(self, timeout: float = 2.0) -> bool:
        """Take (or renew) the robot's lease. Raises :class:`TeleopRefused` when another driver
        holds it or when no bridge answers within ``timeout``."""
        msg = self._claim_query(False, timeout)
        if msg is None:
            raise TeleopRefused(f"no bridge for robot {self.robot!r} answered on {self.keys.claim} within {timeout} s")
        self.holder = msg.holder
        if not msg.granted:
            raise TeleopRefused(f"robot {self.robot!r} refused: {msg.reason}")
        if msg.secret != self.secret:  # a new lease: its own liveliness token
            self._drop_token()
            self.secret = msg.secret
        if self._token is None:
            self._token = self.session.liveliness().declare_token(self.keys.driver(wire.token_tag(self.secret)))
        return True

    def release(self, timeout: float = 2.0) -> bool:
        """Give the lease back by a claim query (the robot stops at once); True if it was ours."""
        if self.secret is None:
            return False
        msg = self._claim_query(True, timeout)
        self.secret = None
        self._drop_token()
        return msg is not None and msg.granted

    # ------------------------------------------------------------ commands
    def send(self, v: float, w: float, release: bool = False):
        """Send one command now (clamped to the profile's limits) under our lease."""
        if self.secret is None:
            raise TeleopRefused(f"no lease on robot {self.robot!r}: claim() first")
        now = self.clock()
        if release:
            self.limiter.stop(now)
            v = w = 0.0
        else:
            v, w = self.limiter(v, w, now)
        self._pub.put(wire.encode_cmd_vel(self._next_seq(), time.time(), self.secret, v, w, release))
        self.sent += 1
        return v, w

    def mark(self, room: str, scene: Optional[str] = None) -> None:
        """Send a room mark under our lease: from now on the robot is in ``room`` (its scene ``scene``,
        None to learn it); ``room`` "" ends the current room. ValueError for a bad name (over 64
        characters, control characters), TeleopRefused without a lease."""
        if self.secret is None:
            raise TeleopRefused(f"no lease on robot {self.robot!r}: claim() first")
        payload = wire.encode_mark(self._next_seq(), time.time(), self.secret, room, scene)
        self._mark_pub.put(payload)
        self.marks_sent += 1

    def marks_confirmed(self) -> Optional[int]:
        """How many room marks the robot says it has taken (``teleop.counts.marks`` of its latest status,
        at most a status period old), None before its first status."""
        return self._robot_marks

    def _on_status(self, sample):
        msg = wire.Decoder()(sample.payload.to_bytes(), expect=wire.STATUS)
        if msg is None or str(sample.key_expr) != self.keys.status:
            return
        counts = (msg.data.get("teleop") or {}).get("counts") or {}
        n = counts.get("marks", 0)
        if isinstance(n, int) and not isinstance(n, bool):
            self._robot_marks = n

    def set_target(self, v: float, w: float):
        p = self.profile
        with self._lock:
            self.target = (max(-p.max_linear, min(p.max_linear, v)), max(-p.max_angular, min(p.max_angular, w)))

    def key(self, k: str) -> bool:
        """Apply one key; returns False for quit."""
        v, w = self.target
        if k in ("w", "W"):
            v += self.linear_step
        elif k in ("s", "S"):
            v -= self.linear_step
        elif k in ("a", "A"):
            w += self.angular_step
        elif k in ("d", "D"):
            w -= self.angular_step
        elif k == " ":
            v = w = 0.0
        elif k in ("q", "Q", "\x03", "\x04"):
            return False
        else:
            return True
        self.set_target(round(v, 6), round(w, 6))
        return True

    def start(self):
        """Claim the robot and start sending the target at ``rate_hz``."""
        self.claim()
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="teleop-sender", daemon=True)
        self._thread.start()

    def _loop(self):
        period = 1.0 / self.rate_hz
        nxt = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                v, w = self.target
            try:
                self.send(v, w)
            except self._zenoh.ZError as exc:  # a closed session: the bridge's deadman takes over
                log.warning("teleop: cannot send (%s); the robot's deadman stops it", exc)
                return
            nxt += period
            self._stop.wait(max(0.0, nxt - time.monotonic()))

    def pause(self):
        """Stop sending without releasing (what a frozen laptop looks like)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def close(self, release: bool = True, timeout: float = 0.5):
        """Stop sending, release the lease (the robot stops at once) and drop the token.

        The release goes as a claim query, whose reply confirms it before the
        token goes (a token's end can overtake a last command); without a reply
        within ``timeout`` a RELEASE command is sent instead. Either way the
        robot stops: by the release, the token's end or the deadman."""
        self.pause()
        if release and self.secret is not None:
            try:
                confirmed = self._claim_query(True, timeout) is not None
            except (self._zenoh.ZError, TeleopRefused) as exc:  # the session or the robot is gone
                log.debug("teleop: release not confirmed (%s)", exc)
                confirmed = False
            if not confirmed:
                try:
                    self.send(0.0, 0.0, release=True)
                except self._zenoh.ZError as exc:
                    log.debug("teleop: release not sent (%s)", exc)
        self.secret = None
        self._drop_token()
        for pub in (self._pub, self._mark_pub, self._status_sub):
            if pub is None:
                continue
            try:
                pub.undeclare()
            except self._zenoh.ZError as exc:
                log.debug("teleop: publisher already undeclared (%s)", exc)

    def _drop_token(self):
        if self._token is not None:
            try:
                self._token.undeclare()
            except self._zenoh.ZError as exc:
                log.debug("teleop: token already undeclared (%s)", exc)
            self._token = None

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()
