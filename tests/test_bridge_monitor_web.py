"""The web monitor in a real headless browser (Debian's chromium) against two live bridges on loopback:
the fleet table, two robot cards side by side, node bars labelled with id, class and room, the map
drawn on its node positions (one mark per node; a schematic layout for a map without positions),
legends of their own for rooms and scenes, and the rates as a table."""
import os
import re
import shutil
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("zenoh")
cv2 = pytest.importorskip("cv2")

from bridge_helpers import layout_map  # noqa: E402
from semloc.bridge import Bridge, make_config  # noqa: E402
from semloc.bridge.demo import default_world, synthetic_steps  # noqa: E402
from semloc.core import load_map  # noqa: E402
from semloc.util import free_port  # noqa: E402

UC3M = default_world()


def without_layout(world):
    """The same map with no positions or extents (the monitor then draws a schematic layout)."""
    from dataclasses import replace

    return replace(world, nodes=[replace(n, position=None) for n in world.nodes],
                   supernodes=[replace(s, extent=None) for s in world.supernodes])
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
pytestmark = [pytest.mark.zenoh, pytest.mark.browser, pytest.mark.slow,
              pytest.mark.skipif(not shutil.which(CHROMIUM), reason="chromium is not installed")]

SUP = list(UC3M.supernode_ids)


def chromium(tmp_path, url, *extra):
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1280,1000", "--virtual-time-budget=4000",
           *extra, url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90)


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("web")
    world = load_map(layout_map(tmp))  # mobe: a map with positions; mobe2: the bundled map without them
    plain = without_layout(UC3M)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    bridges = [Bridge("mobe", config=make_config(listen=[endpoint]), world=world),
               Bridge("mobe2", config=make_config(connect=[endpoint], listen=[]), world=plain)]
    stop = threading.Event()

    def publish(bridge, w, seed):
        for res in synthetic_steps(w, seed=seed, dt=0.1):
            if stop.is_set():
                return
            bridge.publish_result(res)
            bridge.publish_status(rates={"pipeline": 10.0, "camera": 30.0})
            time.sleep(0.05)

    threads = [threading.Thread(target=publish, args=(b, w, k), daemon=True)
               for k, (b, w) in enumerate(zip(bridges, [world, plain]))]
    for th in threads:
        th.start()
    web = free_port()
    mon = subprocess.Popen([sys.executable, "-m", "semloc", "monitor", "--connect", endpoint,
                            "--web-port", str(web), "--no-terminal", "--duration", "120"],
                           stderr=subprocess.PIPE, text=True)
    try:
        line = mon.stderr.readline()
        assert f"http://127.0.0.1:{web}/" in line
        time.sleep(2.0)  # a few samples and both maps
        yield f"http://127.0.0.1:{web}/"
    finally:
        stop.set()
        for th in threads:
            th.join(2)
        mon.terminate()
        mon.wait(10)
        for b in bridges:
            b.close()


def card(dom, name):
    start = dom.index(f'id="robot-{name}"')
    nxt = dom.find('class="robot', start + 10)
    return dom[start: nxt if nxt > 0 else len(dom)]


def test_web_monitor_shows_two_robots_side_by_side_with_labels_map_and_rates(live, tmp_path):
    dom = re.sub(r"<script>.*?</script>", "", chromium(tmp_path, live, "--dump-dom").stdout, flags=re.S)
    assert 'id="robot-mobe"' in dom and 'id="robot-mobe2"' in dom
    # the fleet table: one row per robot, both online
    rows = re.findall(r'<tr class="fleet-row" data-robot="([^"]+)">.*?badge (ok|gone)', dom, re.S)
    assert rows == [("mobe", "ok"), ("mobe2", "ok")]
    # side by side: the two cards share a top and not a left
    tops = {n: (int(re.search(r'data-top="(\d+)"', card(dom, n)[:400]).group(1)),
                int(re.search(r'data-left="(\d+)"', card(dom, n)[:400]).group(1))) for n in ("mobe", "mobe2")}
    assert tops["mobe"][0] == tops["mobe2"][0] and tops["mobe"][1] != tops["mobe2"][1]
    for name in ("mobe", "mobe2"):
        c = card(dom, name)
        room = c.split('class="big room">', 1)[1].split("<", 1)[0]
        assert room in SUP
        assert "Fig. 7" in c and "Fig. 8" in c
        # every node bar labelled "id · class · room", as in the map
        labels = re.findall(r'class="bar-label node-label"[^>]*>([^<]+)<', c)
        assert len(labels) == UC3M.N
        expected = {f"{n.id} · {n.object} · {n.supernode}" for n in UC3M.nodes}
        assert set(labels) == expected
        # rooms and scenes, each with its own legend (no "with semantics" legend on the scene bars)
        assert set(re.findall(r'class="bar-label room-label"[^>]*>([^<]+)<', c)) == set(SUP)
        assert set(re.findall(r'class="bar-label scene-label"[^>]*>([^<]+)<', c)) == set(UC3M.scenes)
        assert "P<sub>0</sub>(ξ): scene classifier" in c and "P(ξ|O): after reclassification" in c
        # the map: one mark per node
        marks = re.findall(r'<circle class="node-mark" data-node="([^"]+)"', c)
        assert sorted(marks, key=int) == [str(n.id) for n in UC3M.nodes]
        # rates as a table, not JSON
        assert '<table class="rates">' in c and '<table class="pipeline-rates">' in c
        assert "{&quot;" not in c and '{"' not in c.split('class="health"', 1)[1]
    assert "schematic layout by room" in card(dom, "mobe2") and "schematic" not in card(dom, "mobe")
    assert card(dom, "mobe").count('class="room"') == 3  # the rooms' extents

    png = tmp_path / "monitor.png"  # docs/img/monitor.png is this screenshot
    r = chromium(tmp_path, live, f"--screenshot={png}")
    if os.environ.get("SEMLOC_SCREENSHOT"):  # SEMLOC_SCREENSHOT=docs/img/monitor.png pytest ...: refresh the docs' picture
        shutil.copyfile(png, os.environ["SEMLOC_SCREENSHOT"])
    assert png.exists(), r.stderr[-2000:]
    img = cv2.imread(str(png))  # BGR
    assert img.shape[:2] == (1000, 1280)

    def count(rgb, tol=12, region=None):
        a = img if region is None else img[:, region]
        return int(np.all(np.abs(a.astype(int) - np.array(rgb[::-1])) <= tol, axis=2).sum())

    # drawn plots in both halves of the page (two cards side by side), not an empty page
    for half in (slice(0, 640), slice(640, 1280)):
        assert count((0x1e, 0x7b, 0x34), region=half) > 500  # dark green: with semantics
        assert count((0x9f, 0xd8, 0x9f), region=half) > 200  # light green: without semantics
    assert count((0x2b, 0x5d, 0x8f)) > 50  # the scene posterior bars
    assert count((0x1f, 0x3b, 0x2c)) > 10000  # the header bar


def test_the_page_redraws_a_map_being_built_when_the_robot_serves_a_new_one(tmp_path):
    """Mapping live (docs/mapping.md): a robot serving the map so far (Bridge.set_map) and no posterior yet;
    the page draws the map it has, and after the robot serves a bigger one, the new one."""
    def built(n):
        ids = [str(i) for i in range(n)]
        return {"node_ids": ids, "supernode_ids": ["lab"], "scenes": list(UC3M.scenes),
                "node_supernode": ["lab"] * n, "node_objects": ["chair"] * n,
                "positions": [[float(i), 0.5 * (i % 2)] for i in range(n)],
                "edges": [[a, b] for a, b in zip(ids, ids[1:])], "frame": "odom"}

    port, web = free_port(), free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    bridge = Bridge("mapper", config=make_config(listen=[endpoint]), world=built(3), status_hz=5.0)
    mon = subprocess.Popen([sys.executable, "-m", "semloc", "monitor", "--connect", endpoint, "--web-port", str(web),
                            "--no-terminal", "--duration", "60"], stderr=subprocess.PIPE, text=True)
    url = f"http://127.0.0.1:{web}/"

    def marks():
        dom = re.sub(r"<script>.*?</script>", "", chromium(tmp_path, url, "--dump-dom").stdout, flags=re.S)
        return dom, sorted(re.findall(r'<circle class="node-mark" data-node="([^"]+)"', dom), key=int)

    try:
        assert url in mon.stderr.readline()
        time.sleep(1.5)
        dom, nodes = marks()
        assert nodes == ["0", "1", "2"] and "map version" not in dom
        bridge.set_map(built(6))
        time.sleep(2.0)  # the status names version 1, the monitor asks for the map again
        dom, nodes = marks()
        assert nodes == [str(i) for i in range(6)]
        assert re.search(r'map version <span class="map-version">1</span> \(6 nodes\)', dom)
    finally:
        mon.terminate()
        mon.wait(10)
        bridge.close()
