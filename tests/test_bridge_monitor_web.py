"""The web monitor in a real headless browser (Debian's chromium) against a live bridge on loopback."""
import shutil
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("zenoh")
cv2 = pytest.importorskip("cv2")

from semloc.bridge import Bridge, make_config  # noqa: E402
from semloc.bridge.demo import default_world, synthetic_steps  # noqa: E402

UC3M = default_world()
from semloc.util import free_port  # noqa: E402

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
pytestmark = [pytest.mark.zenoh, pytest.mark.browser, pytest.mark.slow,
              pytest.mark.skipif(not shutil.which(CHROMIUM), reason="chromium is not installed")]

SUP = list(UC3M.supernode_ids)


def chromium(tmp_path, url, *extra):
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1280,900", "--virtual-time-budget=4000",
           *extra, url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90)


@pytest.fixture
def live(tmp_path):
    port = free_port()
    bridge = Bridge("mobe", config=make_config(listen=[f"tcp/127.0.0.1:{port}"]), world=UC3M)
    stop = threading.Event()

    def publish():
        for res in synthetic_steps(UC3M, seed=5, dt=0.1):
            if stop.is_set():
                return
            bridge.publish_result(res)
            time.sleep(0.05)

    th = threading.Thread(target=publish, daemon=True)
    th.start()
    web = free_port()
    mon = subprocess.Popen([sys.executable, "-m", "semloc", "monitor", "--connect", f"tcp/127.0.0.1:{port}",
                            "--web-port", str(web), "--no-terminal", "--duration", "120"],
                           stderr=subprocess.PIPE, text=True)
    try:
        line = mon.stderr.readline()
        assert f"http://127.0.0.1:{web}/" in line
        time.sleep(1.5)  # a few samples and the map
        yield f"http://127.0.0.1:{web}/"
    finally:
        stop.set()
        th.join(2)
        mon.terminate()
        mon.wait(10)
        bridge.close()


def test_web_monitor_shows_the_robot_live(live, tmp_path):
    dom = chromium(tmp_path, live, "--dump-dom").stdout
    assert 'id="robot-mobe"' in dom
    assert "Fig. 7" in dom and "Fig. 8" in dom
    room = dom.split('class="big room">', 1)[1].split("<", 1)[0]
    assert room in SUP
    assert 'class="badge link ok"' in dom

    png = tmp_path / "monitor.png"
    r = chromium(tmp_path, live, f"--screenshot={png}")
    assert png.exists(), r.stderr[-2000:]
    img = cv2.imread(str(png))  # BGR
    assert img.shape[:2] == (900, 1280)

    def count(rgb, tol=12):
        return int(np.all(np.abs(img.astype(int) - np.array(rgb[::-1])) <= tol, axis=2).sum())

    # drawn plots, not an empty page: both bar colours and the scene colours are there
    assert count((0x1e, 0x7b, 0x34)) > 2000  # dark green: with semantics
    assert count((0x9f, 0xd8, 0x9f)) > 2000  # light green: without semantics
    assert count((0xe6, 0xc3, 0x00)) > 100  # garage yellow in the stacked chart
    assert count((0x1f, 0x3b, 0x2c)) > 10000  # the header bar
