"""The wire format of docs/bridge.md: sizes, round trips, and rejection of bad payloads."""
import struct

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from semloc.bridge import wire

Q = 1.0 / wire.QMAX


def test_header_layout_is_as_documented():
    b = wire.encode_nodes(7, 12.5, [0.25, 0.75])
    assert wire.HEADER_SIZE == 16
    assert struct.unpack_from("<BBHId", b) == (1, wire.NODES, wire.F_DENSE, 7, 12.5)
    # body: u32 n, u16 k, then n little-endian u16 quanta
    assert struct.unpack_from("<IHHH", b, 16) == (2, 2, 16384, 49151)


def test_20_node_posterior_under_64_bytes_and_exact_within_quantization():
    rng = np.random.default_rng(3)
    p = rng.dirichlet(np.ones(20))
    b = wire.encode_nodes(1, 0.0, p)
    assert len(b) < 64
    m = wire.decode(b)
    assert m.dense and m.n == 20 and m.rest == 0.0
    assert np.max(np.abs(m.full() - p)) <= Q
    assert list(m.index[:3]) == list(np.argsort(-p)[:3])


def test_100k_node_posterior_top32_under_256_bytes():
    rng = np.random.default_rng(4)
    p = rng.dirichlet(np.full(100_000, 0.05))
    b = wire.encode_nodes(1, 0.0, p, k=32)
    assert len(b) < 256
    m = wire.decode(b)
    top = np.argsort(-p)[:32]
    assert not m.dense and m.n == 100_000
    assert set(m.index.tolist()) == set(top.tolist())
    assert np.max(np.abs(m.p - p[m.index])) <= Q
    assert abs(m.rest - (1 - p[top].sum())) <= Q


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0, 1e6, allow_nan=False), min_size=1, max_size=300).filter(lambda v: sum(v) > 0))
def test_quantize_sums_exactly_and_stays_within_one_quantum(values):
    p = np.array(values)
    q = wire.quantize(p)
    assert int(q.astype(np.int64).sum()) == wire.QMAX
    assert np.max(np.abs(q / wire.QMAX - p / p.sum())) < Q


def test_every_message_type_round_trips():
    cases = [
        (wire.encode_pose(1, 2.0, "n7", "garage", None, 0.5, 0.75, 1.25, tie=True), wire.Pose),
        (wire.encode_supernodes(2, 2.0, [0.2, 0.8], [0.1, 0.9]), wire.Supernodes),
        (wire.encode_scene(3, 2.0, ["lab", "garage"], [0.5, 0.5], [0.3, 0.7]), wire.Scene),
        (wire.encode_status(4, 2.0, {"rates": {"pipeline": 30.0}}, lost=True), wire.Status),
        (wire.encode_cmd_vel(5, 2.0, 0xABCDEF, 0.25, -0.5), wire.CmdVel),
        (wire.encode_nodes_full(6, 2.0, [0.5, 0.5], [0.25, 0.75]), wire.NodesFull),
        (wire.encode_claim(7, 2.0, 42, release=True), wire.Claim),
        (wire.encode_claim_reply(8, 2.0, 42, True, "granted"), wire.ClaimReply),
    ]
    for payload, cls in cases:
        assert isinstance(wire.decode(payload), cls)
    pose = wire.decode(cases[0][0])
    assert (pose.node, pose.supernode, pose.scene_label, pose.tie, pose.lost) == ("n7", "garage", None, True, False)
    assert wire.decode(cases[3][0]).lost and wire.decode(cases[3][0]).data["rates"]["pipeline"] == 30.0
    cmd = wire.decode(cases[4][0])
    assert (cmd.driver, cmd.linear_x, cmd.angular_z, cmd.release) == (0xABCDEF, 0.25, -0.5, False)
    assert len(cases[4][0]) == 32


def test_decoder_rejects_and_counts():
    d = wire.Decoder()
    good = wire.encode_nodes(1, 0.0, [0.1, 0.2, 0.7])
    assert d(good) is not None
    bad_version = bytes([2]) + good[1:]
    short = good[:-1]
    long = good + b"\0"
    bad_sum = good[:-2] + struct.pack("<H", struct.unpack("<H", good[-2:])[0] + 1)
    sparse = wire.encode_nodes(1, 0.0, np.arange(1, 101, dtype=float), k=8)
    bad_index = sparse[:22] + struct.pack("<H", 999) + sparse[24:]
    for payload in (bad_version, short, long, bad_sum, bad_index, b"", b"\x01\x63" + bytes(14),
                    bytes(wire.MAX_PAYLOAD + 1)):
        assert d(payload) is None
    assert d.rejected == {"version": 1, "short": 2, "long": 1, "sum": 1, "index": 1, "type": 1, "oversize": 1}
    assert d(wire.encode_pose(1, 0, "a", "b", None, 0.1, 0.1, 0.0), expect=wire.CMD_VEL) is None
    assert d.rejected["type"] == 2
    assert d.accepted["nodes"] == 1


def test_full_posterior_must_sum_to_one():
    with pytest.raises(wire.WireError, match="sum"):
        wire.decode(wire.encode_nodes_full(1, 0.0, [0.5, 0.6]))


def test_encoding_refuses_bad_probabilities():
    for bad in ([], [0.0, 0.0], [np.nan, 1.0], [-0.1, 1.1]):
        with pytest.raises(ValueError):
            wire.encode_nodes(1, 0.0, bad)
