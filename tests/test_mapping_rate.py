"""docs/model.md §16 "Frame rate" (`max_rate_hz`): the builder's frame counts were set on 5 Hz tours, so it takes a
frame only when 1/max_rate_hz has passed since the last one it took. Hand cases of the rule, a 30 Hz stream that
builds what its 5 Hz subset builds, a 5 Hz stream (as the evaluation's tours) unchanged, and a real simulated tour
through `semloc.mapping.tour.build_map` (frames not taken are not recognized)."""
import os

import pytest

from semloc.core import Detection, load_map
from semloc.mapping import MapBuilder, MappingConfig

HERE = os.path.dirname(os.path.abspath(__file__))
UC3M = os.path.join(HERE, "..", "worlds", "uc3m.yaml")
T0 = 1_700_000_000.0  # a recording's stamps: float64 steps of 2.4e-7 s


def test_the_rule_by_hand():
    world = load_map(UC3M)
    assert MappingConfig().max_rate_hz == 5.0
    b = MapBuilder(world.objects, world.scenes)
    assert b.takes(T0)
    b.add_frame(T0, [], (0.0, 0.0, 0.0), 0)
    assert not b.takes(T0 + 0.1) and not b.takes(T0 + 0.198)
    assert b.takes(T0 + 0.1995)  # 0.2 s less the 1 ms tolerance
    assert b.takes(T0 - 5.0)  # the stamp went back (another recording fed without new_tour)
    b.add_frame(T0 + 0.1, [], (0.0, 0.0, 0.0), 1)  # skipped: counted, not used
    assert b.counts["frames"] == 2 and b.counts["frames_skipped"] == 1
    b.new_tour()
    assert b.takes(T0 + 0.15)  # a new tour starts afresh
    every = MapBuilder(world.objects, world.scenes, MappingConfig(max_rate_hz=0.0))
    every.add_frame(T0, [], None, 0)
    assert every.takes(T0 + 1e-6)


def _stream(rate, seconds_per_part=(2.0, 3.0, 2.0, 3.0, 2.0)):
    """(t, detections, pose) at ``rate`` Hz: a chair faced, a transit, a monitor, a transit, the chair again."""
    parts = [([Detection("chair", 0.9, position=(0.0, 0.0, 2.0))], (0.0, 0.0, 0.0)),
             ([], (0.0, 0.0, 0.8)),
             ([Detection("monitor", 0.9, position=(0.1, 0.0, 2.0))], (0.0, 0.0, 1.5708)),
             ([], (0.0, 0.0, 0.8)),
             ([Detection("chair", 0.9, position=(0.0, 0.0, 2.0))], (0.0, 0.0, 0.0))]
    out, k = [], 0
    for (dets, pose), secs in zip(parts, seconds_per_part):
        for _ in range(int(round(secs * rate))):
            out.append((T0 + k / rate, dets, pose))
            k += 1
    return out


def _built(cfg, frames):
    world = load_map(UC3M)
    b = MapBuilder(world.objects, world.scenes, cfg)
    for seq, (t, dets, pose) in enumerate(frames):
        b.add_frame(t, dets, pose, seq)
    b.flush()
    w = b.world()
    return b, sorted((n.object, n.supernode) for n in w.nodes), sorted((e.a, e.b) for e in w.edges)


def test_a_30_hz_stream_builds_what_its_5_hz_frames_build():
    frames = _stream(30.0)
    fast, nodes, edges = _built(MappingConfig(), frames)
    # the reference: a literal loop keeping a frame when 0.2 s (less 1 ms) has passed since the last one kept
    kept, last = [], None
    for f in frames:
        if last is None or f[0] - last >= 0.2 - 1e-3:
            kept.append(f)
            last = f[0]
    assert len(kept) < len(frames) / 5
    _, nodes_ref, edges_ref = _built(MappingConfig(max_rate_hz=0.0), kept)
    assert (nodes, edges) == (nodes_ref, edges_ref)
    assert fast.counts["frames_skipped"] == len(frames) - len(kept)
    assert [n for n, _ in nodes] == ["chair", "monitor"]


def test_a_5_hz_stream_is_built_from_every_frame():
    frames = _stream(5.0)
    b, nodes, edges = _built(MappingConfig(), frames)
    _, nodes0, edges0 = _built(MappingConfig(max_rate_hz=0.0), frames)
    assert b.counts["frames_skipped"] == 0
    assert (nodes, edges) == (nodes0, edges0)


@pytest.mark.slow
def test_a_real_30_fps_tour_recognizes_and_builds_only_the_frames_taken(tmp_path):
    from semloc.mapping.tour import build_map
    from semloc.sim.record import simulate

    world = load_map(UC3M)
    path = str(tmp_path / "tour.mcap")
    simulate(world, path, duration=40, seed=151, fps=30, walk="cover")  # a training seed: arithmetic, not accuracy
    calls = []
    from semloc.perception import recognizer as rmod

    real = rmod.Recognizer.recognize

    def counting(self, *a, **k):
        calls.append(1)
        return real(self, *a, **k)

    rmod.Recognizer.recognize = counting
    try:
        w5, s5 = build_map([path], world.objects, world.scenes)
    finally:
        rmod.Recognizer.recognize = real
    n = s5["tours"][0]["frames"]
    assert n >= 1100  # 40 s at 30 fps
    assert len(calls) <= n / 5  # only the frames taken (about one in six) went through the recognizer
    assert s5["tours"][0]["frames_skipped"] == n - len(calls)
    assert len(w5.nodes) >= 2  # the 40 s tour's objects are still found from the frames taken
