"""docs/model.md §11 `min_view_s`: the shortest view in seconds, so that the view segmentation can mean the same
at the simulator's 10 Hz (where its defaults were tuned) and at the Xtion's 30 Hz (0.2 s: the span of the default
3 frames at 10 Hz). Real simulated recordings through the real pipeline."""
import dataclasses
import os

import pytest

from semloc.core import load_map
from semloc.pipeline import PipelineConfig

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    from semloc.sim.record import simulate

    world = load_map(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "worlds", "uc3m.yaml"))
    out = {}
    for fps in (10, 30):
        path = str(tmp_path_factory.mktemp(f"r{fps}") / "r.mcap")
        simulate(world, path, duration=40, seed=5, fps=fps)
        out[fps] = path
    return world, out


def _replay(world, path, **settings):
    from semloc.pipeline.replay import replay_recording

    return replay_recording(path, world, config=dataclasses.replace(PipelineConfig(), **settings))


def test_0_2_s_drops_nothing_at_10_hz_that_three_frames_keep(recordings):
    """At 10 Hz, three sightings span at least 0.2 s: the records are the same with min_view_s off."""
    world, rec = recordings
    on, off = _replay(world, rec[10], min_view_s=0.2), _replay(world, rec[10], min_view_s=0.0)
    assert PipelineConfig().min_view_s == 0.2 and PipelineConfig().min_view_frames == 3  # the defaults
    assert len(on.records) > 5
    assert on.records == off.records


def test_at_30_hz_0_2_s_drops_the_views_shorter_than_that(recordings):
    """At 30 Hz three frames are 0.067 s: without min_view_s the same walk makes more, shorter steps."""
    world, rec = recordings
    on, off = _replay(world, rec[30], min_view_s=0.2), _replay(world, rec[30], min_view_s=0.0)
    span = lambda r: r["t"] - r["t_start"]  # noqa: E731  (first to last frame of the view)
    assert len(off.records) > len(on.records)
    assert min(span(r) for r in off.records) < 0.2 - 1e-3
    assert all(span(r) >= 0.2 - 1e-3 for r in on.records)
    assert on.figures["dropped_views"] > off.figures["dropped_views"]
