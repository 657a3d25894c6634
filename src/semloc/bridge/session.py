"""Key expressions and Zenoh session configuration.

Every key lives under ``semloc/<robot>/``; :class:`Keys` names them all so the
bridge, the monitor, the teleop and docs/bridge.md agree.
"""
from __future__ import annotations

from semloc.bridge.errors import SessionError

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Sequence

PREFIX = "semloc"
_ENDPOINT_RE = re.compile(r"^[a-z0-9]+/[^/\s]+")
_ROBOT_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def check_robot_name(name: str) -> str:
    """A robot name is one key chunk: letters, digits, ``_ . -`` (no ``/ * $ # ?``)."""
    if not isinstance(name, str) or not _ROBOT_RE.match(name):
        raise SessionError(f"robot name {name!r}: use 1-64 letters, digits, '_', '.' or '-'")
    return name


@dataclass(frozen=True)
class Keys:
    robot: str

    def __post_init__(self):
        check_robot_name(self.robot)

    @property
    def base(self) -> str:
        return f"{PREFIX}/{self.robot}"

    pose = property(lambda s: f"{s.base}/pose")
    supernodes = property(lambda s: f"{s.base}/supernodes")
    nodes = property(lambda s: f"{s.base}/nodes")
    nodes_g = property(lambda s: f"{s.base}/nodes_g")
    scene = property(lambda s: f"{s.base}/scene")
    status = property(lambda s: f"{s.base}/status")
    alive = property(lambda s: f"{s.base}/alive")
    map = property(lambda s: f"{s.base}/map")
    posterior = property(lambda s: f"{s.base}/posterior")
    cmd_vel = property(lambda s: f"{s.base}/cmd_vel")
    mark = property(lambda s: f"{s.base}/mark")
    claim = property(lambda s: f"{s.base}/teleop/claim")
    drivers = property(lambda s: f"{s.base}/teleop/drivers/*")

    def driver(self, token: str) -> str:
        """The liveliness token of the lease holder (``token`` = :func:`semloc.bridge.wire.token_tag`)."""
        return f"{self.base}/teleop/drivers/{token}"


ALL_ALIVE = f"{PREFIX}/*/alive"
ALL_TOPICS = f"{PREFIX}/*/*"


def robot_of(key: str) -> Optional[str]:
    parts = str(key).split("/")
    return parts[1] if len(parts) >= 3 and parts[0] == PREFIX else None


#: how a session without a config file reaches the routers given by ``connect``: it retries every
#: 0.25 s, backing off to 1 s, for ever; a robot (peer or router) opens even when none answers yet,
#: a client (monitor, teleop) fails at once if none answers at start (docs/bridge.md, "Faults")
CONNECT_RETRY = {
    "connect/exit_on_failure": False,
    "connect/timeout_ms": -1,
    "connect/retry": {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2},
}


def make_config(path=None, *, mode: Optional[str] = None, listen: Optional[Sequence[str]] = None,
                connect: Optional[Sequence[str]] = None, multicast: Optional[bool] = None,
                user: Optional[str] = None, password: Optional[str] = None, dictionary_file=None,
                overrides: Optional[Mapping[str, object]] = None):
    """A ``zenoh.Config`` from a JSON5 file (firmware_config/zenoh/*.json5) plus overrides.

    With no file the defaults are a peer with multicast scouting off and no
    endpoints. Overrides replace the file's values (``listen``/``connect`` are
    endpoint lists such as ``["tcp/127.0.0.1:7447"]``); ``overrides`` sets any
    other key by its path, e.g. ``{"transport/link/tls/root_ca_certificate":
    "/etc/semloc/ca.pem"}``, last.
    """
    import zenoh

    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise SessionError(f"zenoh config {path}: no such file")
        try:
            cfg = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:  # the parser's message
            raise SessionError(f"zenoh config {path}: {exc}") from None
    else:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", json.dumps(mode or "peer"))
        cfg.insert_json5("scouting/multicast/enabled", "false")
    if mode is not None:
        if mode not in ("peer", "client", "router"):
            raise SessionError(f"zenoh mode {mode!r}: use peer, client or router")
        cfg.insert_json5("mode", json.dumps(mode))
    if multicast is not None:
        cfg.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast)))
    for key, endpoints in (("listen", listen), ("connect", connect)):
        if endpoints is None:
            continue
        try:
            cfg.insert_json5(f"{key}/endpoints", json.dumps(list(endpoints)))
        except zenoh.ZError:
            bad = next((e for e in endpoints if not _ENDPOINT_RE.match(str(e))), ", ".join(map(str, endpoints)))
            raise SessionError(f"{key} endpoint {bad!r}: not a Zenoh endpoint (use PROTOCOL/ADDRESS:PORT, "
                               "e.g. tcp/127.0.0.1:7447)") from None
    if connect is not None:
        if path is None:  # routers come and go: retry often (the shipped files say the same)
            for key, value in CONNECT_RETRY.items():
                if key == "connect/retry" or (mode or "peer") != "client":
                    cfg.insert_json5(key, json.dumps(value))
    if user is not None or password is not None or dictionary_file is not None:
        auth = {}
        if user is not None:
            auth["user"] = user
            auth["password"] = password or ""
        if dictionary_file is not None:
            auth["dictionary_file"] = str(dictionary_file)
        cfg.insert_json5("transport/auth/usrpwd", json.dumps(auth))
    for key, value in (overrides or {}).items():
        try:
            cfg.insert_json5(key, json.dumps(value))
        except zenoh.ZError as exc:
            raise SessionError(f"zenoh config {path or '(defaults)'}: cannot set {key} = {value!r} ({exc})") from None
    return cfg


def auth_configured(cfg) -> bool:
    """Whether only authenticated sessions can reach a session of this config: it accepts logins
    from a dictionary of users, or it is a client that logs in to its router(s) (its only links;
    the router authenticates everyone else and enforces the access control, docs/bridge.md)."""
    import zenoh

    try:
        usrpwd = json.loads(cfg.get_json("transport/auth/usrpwd"))
        mode = json.loads(cfg.get_json("mode"))
    except zenoh.ZError:  # no such section in this zenoh version's schema
        return False
    if not isinstance(usrpwd, dict):
        return False
    return bool(usrpwd.get("dictionary_file") or (mode == "client" and usrpwd.get("user")))


def open_session(cfg, what: str = "zenoh"):
    import zenoh

    try:
        return zenoh.open(cfg)
    except zenoh.ZError as exc:
        raise SessionError(f"cannot open the Zenoh session for {what} ({exc})") from None
