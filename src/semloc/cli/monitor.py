"""semloc monitor: live view of every robot found over Zenoh (terminal and web page).

    semloc monitor --connect tcp/ROBOT:7447 [--robot NAME]

finds robots through their ``semloc/<robot>/alive`` liveliness tokens and
shows, per robot, the current room and scene, node and supernode bars with
and without semantics, the MAP-node probability over time and link health,
in the terminal and on http://127.0.0.1:8765/ (served by this process).
"""
from __future__ import annotations

import json
import shutil
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from semloc.cli import CLIError


def add_connection_arguments(p):
    """Zenoh flags shared by ``monitor`` and ``teleop``."""
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="Zenoh endpoint of the robot or of a router, e.g. tcp/192.168.1.20:7447 (repeatable)")
    p.add_argument("--robot", metavar="NAME",
                   help="only this robot, or the robots matching a glob such as 'mobe*' (monitor; default: every "
                        "robot found)")
    p.add_argument("--config", metavar="FILE.json5",
                   help="Zenoh config file, e.g. firmware_config/zenoh/laptop.json5 (TLS, user/password)")
    p.add_argument("--mode", choices=["peer", "client"],
                   help="Zenoh mode (default: the config's, else client when --connect is given, else peer "
                        "with multicast scouting)")
    p.add_argument("--user", help="user name for Zenoh user/password authentication")
    p.add_argument("--password", help="password for --user (prefer the config file: it stays out of `ps`)")


def open_from_args(args, what: str):
    from semloc.bridge.session import make_config, open_session

    mode = args.mode
    multicast = None
    if args.config is None:
        if mode is None:
            mode = "client" if args.connect else "peer"
        multicast = not args.connect
    if args.password is not None and args.user is None:
        raise CLIError("--password needs --user")
    try:
        cfg = make_config(args.config, mode=mode, connect=args.connect, multicast=multicast,
                          user=args.user, password=args.password)
        return open_session(cfg, what)
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def add_arguments(p):
    add_connection_arguments(p)
    p.add_argument("--web-port", type=int, default=8765, metavar="PORT",
                   help="port of the local web page (default 8765; 0 picks a free one)")
    p.add_argument("--web-host", default="127.0.0.1", metavar="ADDR",
                   help="address the web page binds (default 127.0.0.1: this laptop only)")
    p.add_argument("--no-web", action="store_true", help="no web page, terminal only")
    p.add_argument("--no-terminal", action="store_true", help="no terminal view, web page only")
    p.add_argument("--interval", type=float, default=0.5, metavar="S",
                   help="terminal refresh period in seconds (default 0.5)")
    p.add_argument("--duration", type=float, default=0.0, metavar="S",
                   help="exit after S seconds (default 0: until Ctrl-C)")
    p.add_argument("--history", type=int, default=300, metavar="N", help="samples kept for the plots (default 300)")
    p.add_argument("--record", metavar="FLEET.mcap",
                   help="record every robot's pose, posteriors, scene, status, map and online/offline changes "
                        "as MCAP (docs/bridge.md, Fleet recordings); written beside the target and renamed when "
                        "the monitor ends (Ctrl-C and SIGTERM included)")


# ---------------------------------------------------------------- web
class _Handler(BaseHTTPRequestHandler):
    monitor = None  # set on the subclass

    def log_message(self, *a):  # quiet
        pass

    def do_GET(self):
        from semloc.bridge.monitor_page import PAGE

        path = self.path.split("?", 1)[0]
        if path in ("/", "/index.html"):
            body, ctype = PAGE.encode("utf-8"), "text/html; charset=utf-8"
        elif path == "/api/state":
            body, ctype = json.dumps(self.monitor.snapshot()).encode("utf-8"), "application/json"
        else:
            self.send_error(404, "not found")
            return
        self.send_response(200)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)


def serve_web(monitor, host: str, port: int) -> ThreadingHTTPServer:
    handler = type("Handler", (_Handler,), {"monitor": monitor})
    try:
        httpd = ThreadingHTTPServer((host, port), handler)
    except OSError as exc:
        raise CLIError(f"--web-port {port}: cannot listen on {host}:{port} ({exc.strerror})") from None
    httpd.daemon_threads = True
    threading.Thread(target=httpd.serve_forever, name="monitor-web", daemon=True).start()
    return httpd


# ---------------------------------------------------------------- terminal
def _bar(p: float, width: int) -> str:
    p = max(0.0, min(1.0, p or 0.0))
    full = p * width
    n = int(full)
    frac = " ▏▎▍▌▋▊▉"[int((full - n) * 8)] if n < width else ""
    return ("█" * n + frac).ljust(width)


def _state(r: dict) -> str:
    return "ONLINE" if r["online"] else ("OFFLINE" if r["link"] == "gone" else r["link"])


def fleet_table(snap: dict) -> list:
    """One line per robot: the fleet at a glance."""
    rows = [f"{'robot':<14} {'state':<8} {'room':<14} {'scene':<12} {'node':<10} {'P(s^G)':>6} {'age s':>6} "
            f"{'pose Hz':>7} {'back':>4}"]
    for r in snap["robots"]:
        pose, sc = r["pose"] or {}, r["scene"] or {}
        age = "-" if r["age"] is None else f"{r['age']:.1f}"
        rows.append(f"{r['name'][:14]:<14} {_state(r):<8} {str(pose.get('supernode', '-'))[:14]:<14} "
                    f"{str(pose.get('scene_label') or sc.get('best') or '-')[:12]:<12} {str(pose.get('node', '-'))[:10]:<10} "
                    f"{pose.get('p_node', 0):6.2f} {age:>6} {r['rates'].get('pose', 0):7.1f} {r['comebacks']:>4}")
    return rows


def robot_block(r: dict, width: int, max_rows: int = 8) -> list:
    """One robot's detail view as lines of at most ``width`` characters."""
    pose, sc = r["pose"] or {}, r["scene"] or {}
    bw = max(6, (width - 16) // 2 - 5)
    lines = [f"== {r['name']}  {_state(r)}  age {r['age'] if r['age'] is not None else '-'} s"
             f"{'  LOST' if pose.get('lost') else ''}{'  TIE' if pose.get('tie') else ''}",
             f" room {pose.get('supernode', '-')}  scene {pose.get('scene_label') or sc.get('best', '-')}",
             f" node {pose.get('node', '-')} p={pose.get('p_node', 0):.2f} P(S*)={pose.get('p_supernode', 0):.2f}"
             f" H={pose.get('entropy', 0):.2f}"]
    sup = r["supernodes"]
    if sup:
        lines.append(f" {'room':<14} {'P(S)':<{bw + 5}} P(S^G)")
        for i, p, pg in zip(sup["ids"], sup["p"], sup["p_g"]):
            lines.append(f" {str(i)[:14]:<14} {_bar(p, bw)}{p:5.2f} {_bar(pg, bw)}{pg:5.2f}")
    nodes = r["nodes"]
    if nodes:
        order = sorted(range(len(nodes["ids"])), key=lambda k: -(nodes["p_g"] or nodes["p"])[k])[:max_rows]
        lines.append(f" {'node (class)':<14} {'P(s)':<{bw + 5}} P(s^G)  top {len(order)}/{nodes['n']}")
        for k in order:
            p = nodes["p"][k]
            pg = nodes["p_g"][k] if nodes["p_g"] else p
            label = str(nodes["ids"][k]) + (f" {nodes['classes'][k]}" if nodes.get("classes") else "")
            lines.append(f" {label[:14]:<14} {_bar(p, bw)}{p:5.2f} {_bar(pg, bw)}{pg:5.2f}")
    hist = r["history"]
    if hist:
        n = max(1, width - 14)
        lines.append(" MAP P(s^G) " + "".join(" ▁▂▃▄▅▆▇█"[min(8, int(e[2] * 8.999))] for e in hist[-n:]))
    st = r["status"] or {}
    rates = " ".join(f"{t}={v:g}" for t, v in r["rates"].items() if v)
    lines.append(f" rx Hz {rates or '-'}")
    lines.append(f" gaps {sum(r['gaps'].values())}  rejected {sum(r['rejected'].values())}  "
                 f"not from the robot {r['ignored'].get('foreign', 0)}")
    if st.get("rates"):
        lines.append(" pipeline " + " ".join(f"{k}={v:g}" for k, v in st["rates"].items()))
    if r.get("map_error"):
        lines.append(f" map: {r['map_error']}")
    if st.get("last_error"):
        lines.append(f" last error: {st['last_error']}")
    tele = st.get("teleop") or {}
    if tele:
        mark = tele.get("mark")
        room = f"  room mark {mark[0] or '(none)'}" + (f" ({mark[1]})" if mark[1] else "") if mark else ""
        lines.append(f" teleop driver {tele.get('driver') or '-'}  cmd_vel {tele.get('cmd_vel')}{room}")
    if r.get("map_version"):
        lines.append(f" map version {r['map_version']}: {len((r.get('layout') or {}).get('node_ids') or [])} nodes")
    return [ln[:width] for ln in lines]


def render_text(snap: dict, width: int = 100, max_rows: int = 8, column: int = 56) -> str:
    """The terminal view: the fleet table, then the robots' detail views side by side
    (as many columns of at least ``column`` characters as ``width`` holds)."""
    if not snap["robots"]:
        return "semloc monitor: waiting for robots (liveliness semloc/*/alive)...\n"
    lines = [ln[:width] for ln in fleet_table(snap)] + [""]
    ncol = max(1, min(len(snap["robots"]), width // column))
    colw = width // ncol
    robots = snap["robots"]
    for start in range(0, len(robots), ncol):
        blocks = [robot_block(r, colw - 2, max_rows) for r in robots[start:start + ncol]]
        for row in range(max(len(b) for b in blocks)):
            lines.append("".join((b[row] if row < len(b) else "").ljust(colw) for b in blocks).rstrip())
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------- run
def run(args) -> int:
    import signal

    from semloc.bridge.monitor import check_robot_pattern

    if args.no_web and args.no_terminal and not args.record:
        raise CLIError("--no-web and --no-terminal together leave nothing to show (add --record FILE to record)")
    if not (0 <= args.web_port <= 65535):
        raise CLIError(f"--web-port {args.web_port}: not a port number")
    if args.interval <= 0:
        raise CLIError(f"--interval {args.interval}: must be positive")
    if args.robot is not None:
        try:
            check_robot_pattern(args.robot)
        except ValueError as exc:
            raise CLIError(f"--robot: {exc}") from None
    if args.record:
        from semloc.bridge.record import RecordingError, check_recording_path

        try:
            check_recording_path(args.record)
        except RecordingError as exc:
            raise CLIError(str(exc)) from None
    session = open_from_args(args, "the monitor")
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())  # SIGTERM ends it like Ctrl-C: file finished
    try:
        if args.record:
            from semloc.bridge.record import FleetRecorder, open_recording

            with open_recording(args.record) as fh:
                recorder = FleetRecorder(fh)
                try:
                    _monitor(args, session, stop, recorder)
                finally:
                    recorder.close()  # a finished, readable MCAP on every way out (Ctrl-C, SIGTERM, an error)
                    st = recorder.stats()
                print(f"semloc monitor: recorded {st['messages']} messages to {args.record}"
                      + (f" ({st['dropped']} dropped: the disk was too slow)" if st["dropped"] else ""),
                      file=sys.stderr, flush=True)
        else:
            _monitor(args, session, stop, None)
    finally:
        signal.signal(signal.SIGTERM, previous)
        session.close()
    return 0


def _monitor(args, session, stop, recorder) -> None:
    from semloc.bridge.monitor import MonitorClient

    monitor = MonitorClient(session, robot=args.robot, history=args.history, recorder=recorder)
    httpd = None
    try:
        if not args.no_web:
            httpd = serve_web(monitor, args.web_host, args.web_port)
            host, port = httpd.server_address[:2]
            print(f"semloc monitor: web page on http://{host}:{port}/", file=sys.stderr, flush=True)
        if recorder is not None:
            print(f"semloc monitor: recording to {args.record}", file=sys.stderr, flush=True)
        tty = sys.stdout.isatty()
        t_end = time.monotonic() + args.duration if args.duration > 0 else None
        try:
            while not stop.is_set() and (t_end is None or time.monotonic() < t_end):
                if not args.no_terminal:
                    text = render_text(monitor.snapshot(), width=shutil.get_terminal_size((100, 40)).columns)
                    sys.stdout.write(("\x1b[H\x1b[2J" + text) if tty else text)
                    sys.stdout.flush()
                wait = args.interval if t_end is None else max(0.0, min(args.interval, t_end - time.monotonic()))
                stop.wait(wait)
        except KeyboardInterrupt:  # Ctrl-C is how a monitor ends: not an error, the recording is kept
            pass
    finally:
        if httpd is not None:
            httpd.shutdown()
            httpd.server_close()
        monitor.close()
