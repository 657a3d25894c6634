"""semloc teleop: drive a robot from the keyboard over Zenoh.

    semloc teleop --connect tcp/ROBOT:7447 --robot mobe

Keys (one per step, no Enter needed in a terminal): w/s faster forward/back,
a/d turn left/right, space stop, q quit, m mark the room: type ``room`` or
``room/scene`` and Enter (an empty line ends the current room, Esc cancels;
the robot keeps its speed meanwhile); the mark goes to ``semloc/<robot>/mark``
under the lease (docs/mapping.md "Room marks"). Commands go to
``semloc/<robot>/cmd_vel`` at --rate Hz, clamped to the robot profile; the
robot's bridge stops it when they stop arriving (deadman) and accepts one
driver at a time: the claim reply gives this process the lease secret that
every command proves; others see only ``--name`` and a tag. Piped input (not
a terminal) is read as the same keys.
"""
from __future__ import annotations

import os
import select
import sys
import time

from semloc.cli import CLIError
from semloc.cli.monitor import add_connection_arguments, open_from_args


def add_arguments(p):
    add_connection_arguments(p)
    p.add_argument("--profile", metavar="FILE.yaml",
                   help="robot profile with the speed/acceleration limits (default firmware_config/robot/mobe.yaml)")
    p.add_argument("--rate", type=float, default=20.0, metavar="HZ", help="command rate (default 20 Hz)")
    p.add_argument("--linear-step", type=float, metavar="M_S", help="speed change per w/s key (default max/5)")
    p.add_argument("--angular-step", type=float, metavar="RAD_S", help="turn-rate change per a/d key (default max/5)")
    p.add_argument("--wait", type=float, default=5.0, metavar="S",
                   help="seconds to wait for the robot to appear (default 5)")
    p.add_argument("--name", metavar="NAME",
                   help="the public name others see while you drive, 1-32 of A-Z a-z 0-9 _ . @ - "
                        "(default user@host); a tag from the lease is added")


def _find_robot(session, wanted, wait: float) -> str:
    from semloc.bridge.session import ALL_ALIVE, Keys, robot_of

    key = Keys(wanted).alive if wanted else ALL_ALIVE
    t_end = time.monotonic() + wait
    while True:
        names = sorted({robot_of(r.ok.key_expr) for r in session.liveliness().get(key, timeout=1.0) if r.ok})
        names = [n for n in names if n]
        if wanted and wanted in names:
            return wanted
        if not wanted and len(names) == 1:
            return names[0]
        if not wanted and len(names) > 1:
            raise CLIError(f"several robots found ({', '.join(names)}): choose one with --robot")
        if time.monotonic() >= t_end:
            what = f"robot {wanted[:64]!r}" if wanted else "any robot"
            raise CLIError(f"no liveliness token from {what} within {wait} s: check --connect and that its bridge runs")
        time.sleep(0.2)


def _keys(stream):
    """Yield keys from a terminal in raw mode, or characters from piped input; None = idle tick."""
    fd = stream.fileno()
    if os.isatty(fd):
        import termios
        import tty

        old = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        try:
            while True:
                r, _, _ = select.select([fd], [], [], 0.1)
                yield os.read(fd, 1).decode("utf-8", "ignore") if r else None
        finally:
            termios.tcsetattr(fd, termios.TCSADRAIN, old)
    else:
        while True:
            r, _, _ = select.select([fd], [], [], 0.1)
            if not r:
                yield None
                continue
            ch = os.read(fd, 1).decode("utf-8", "ignore")
            if ch == "":
                yield "q"  # end of input: let go
                return
            yield ch


class MarkPrompt:
    """The line typed after ``m``: characters until Enter, Backspace edits, Esc cancels.

    :meth:`feed` returns None while typing, else ``("mark", room, scene)`` (room "" = end the current
    room; scene None = to be learned) or ``("cancel", "", None)``."""

    def __init__(self):
        self.active = False
        self.text = ""

    def start(self) -> None:
        self.active, self.text = True, ""

    def feed(self, ch: str):
        if ch in ("\r", "\n"):
            self.active = False
            room, _, scene = self.text.partition("/")
            return "mark", room.strip(), (scene.strip() or None)
        if ch == "\x1b" or ch in ("\x03", "\x04"):
            self.active = False
            return "cancel", "", None
        if ch in ("\x7f", "\b"):
            self.text = self.text[:-1]
        elif ch.isprintable():
            self.text += ch
        return None


#: seconds to wait for the robot's status to confirm a mark
MARK_CONFIRM_S = 3.0


def _send_mark(client, room: str, scene) -> str:
    """Send one mark; the line to show (a bad name or a lost lease is shown, never fatal)."""
    from semloc.bridge.teleop import TeleopRefused

    try:
        client.mark(room, scene)
    except (ValueError, TeleopRefused) as exc:
        return f"mark not sent: {exc}"
    if not room:
        return "mark sent: the current room ends here"
    return f"mark sent: room {room!r}" + (f", scene {scene!r}" if scene else " (scene to be learned)")


def run(args) -> int:
    from semloc.bridge.motion import load_profile
    from semloc.bridge.teleop import TeleopClient, TeleopRefused

    from semloc.bridge.wire import check_driver_name

    if args.robot is not None:
        from semloc.bridge.session import check_robot_name

        try:
            check_robot_name(args.robot)
        except ValueError as exc:
            raise CLIError(f"--robot: {exc} (teleop drives one robot: no glob)") from None
    try:
        profile = load_profile(args.profile)
        if args.name is not None:
            check_driver_name(args.name)
    except ValueError as exc:
        raise CLIError(str(exc) if args.name is None else f"--name: {exc}") from None
    if args.rate <= 1.0 / profile.deadman_timeout:
        raise CLIError(f"--rate {args.rate}: must exceed {1.0 / profile.deadman_timeout:g} Hz "
                       f"(the {profile.deadman_timeout} s deadman would stop the robot between commands)")
    session = open_from_args(args, "teleop")
    client = None
    try:
        robot = _find_robot(session, args.robot, args.wait)
        client = TeleopClient(session, robot, profile, rate_hz=args.rate, linear_step=args.linear_step,
                              angular_step=args.angular_step, name=args.name)
        try:
            client.start()
        except TeleopRefused as exc:
            raise CLIError(str(exc)) from None
        print(f"driving {robot!r} as {client.public_name} ({profile.name}: |v|<={profile.max_linear} m/s, "
              f"|w|<={profile.max_angular} rad/s) - w/s speed, a/d turn, space stop, m mark the room, q quit",
              file=sys.stderr, flush=True)
        shown = None
        prompt = MarkPrompt()
        pending = None  # (marks the robot had taken before ours, deadline) of a mark sent and not yet confirmed
        for k in _keys(sys.stdin):
            if pending is not None:
                taken = client.marks_confirmed()
                if taken is not None and taken > pending[0]:
                    print(f"\rthe robot took the mark ({taken} so far)\x1b[K", file=sys.stderr, flush=True)
                    pending = None
                elif time.monotonic() > pending[1]:
                    print(f"\rthe robot has not confirmed the mark within {MARK_CONFIRM_S:g} s (is it still ours? "
                          f"see its status)\x1b[K", file=sys.stderr, flush=True)
                    pending = None
            if k is not None and prompt.active:
                done = prompt.feed(k)
                if done is None:
                    print(f"\rroom[/scene]: {prompt.text}\x1b[K", end="", file=sys.stderr, flush=True)
                    continue
                what, room, scene = done
                before = client.marks_confirmed()
                line = _send_mark(client, room, scene) if what == "mark" else "mark cancelled"
                if line.startswith("mark sent") and before is not None:  # (no status yet: nothing to compare)
                    pending = (before, time.monotonic() + MARK_CONFIRM_S)
                print(f"\r{line}\x1b[K", file=sys.stderr, flush=True)
                shown = None
                continue
            if k in ("m", "M"):
                prompt.start()
                print("\rroom[/scene] (Enter: send, empty: end the room, Esc: cancel): \x1b[K", end="",
                      file=sys.stderr, flush=True)
                continue
            if k is not None and not client.key(k):
                break
            now = (round(client.limiter.v, 3), round(client.limiter.w, 3), client.target)
            if now != shown:
                shown = now
                print(f"\rtarget v={client.target[0]:+.2f} w={client.target[1]:+.2f}  "
                      f"sent v={client.limiter.v:+.2f} w={client.limiter.w:+.2f}   ", end="", file=sys.stderr,
                      flush=True)
        print(file=sys.stderr)
    finally:
        if client is not None:
            client.close()
        session.close()
    return 0
