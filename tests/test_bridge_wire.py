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
    assert struct.unpack_from("<BBHId", b) == (2, wire.NODES, wire.F_DENSE, 7, 12.5)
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


SECRET = bytes(range(16))


def test_every_message_type_round_trips():
    cases = [
        (wire.encode_pose(1, 2.0, "n7", "garage", None, 0.5, 0.75, 1.25, tie=True), wire.Pose),
        (wire.encode_supernodes(2, 2.0, [0.2, 0.8], [0.1, 0.9]), wire.Supernodes),
        (wire.encode_scene(3, 2.0, ["lab", "garage"], [0.5, 0.5], [0.3, 0.7]), wire.Scene),
        (wire.encode_status(4, 2.0, {"rates": {"pipeline": 30.0}}, lost=True), wire.Status),
        (wire.encode_cmd_vel(5, 2.0, SECRET, 0.25, -0.5), wire.CmdVel),
        (wire.encode_nodes_full(6, 2.0, [0.5, 0.5], [0.25, 0.75]), wire.NodesFull),
        (wire.encode_claim(7, 2.0, "alice@laptop", SECRET, release=True), wire.Claim),
        (wire.encode_claim_reply(8, 2.0, True, SECRET, "alice@laptop#01234567", "granted"), wire.ClaimReply),
        (wire.encode_mark(9, 2.0, SECRET, "lab", "laboratory"), wire.Mark),
    ]
    for payload, cls in cases:
        assert isinstance(wire.decode(payload), cls)
    pose = wire.decode(cases[0][0])
    assert (pose.node, pose.supernode, pose.scene_label, pose.tie, pose.lost) == ("n7", "garage", None, True, False)
    assert wire.decode(cases[3][0]).lost and wire.decode(cases[3][0]).data["rates"]["pipeline"] == 30.0
    cmd = wire.decode(cases[4][0])
    assert (cmd.linear_x, cmd.angular_z, cmd.release) == (0.25, -0.5, False)
    assert len(cases[4][0]) == 40 and cmd.proves(SECRET) and not cmd.proves(bytes(16))
    claim = wire.decode(cases[6][0])
    assert (claim.name, claim.release, claim.has_proof) == ("alice@laptop", True, True) and claim.proves(SECRET)
    reply = wire.decode(cases[7][0])
    assert (reply.granted, reply.secret, reply.holder, reply.reason) == (True, SECRET, "alice@laptop#01234567",
                                                                         "granted")


def test_teleop_layouts_are_as_documented():
    """docs/bridge.md: CMD_VEL = header, f32 v, f32 w, MAC; CLAIM = header, str8 name, proof;
    CLAIM_REPLY = header, secret, str8 holder, str8 reason; MAC = HMAC-SHA256(secret, bytes before it)[:16]."""
    import hashlib
    import hmac

    def mac(b):
        return hmac.new(SECRET, b, hashlib.sha256).digest()[:16]

    cmd = wire.encode_cmd_vel(9, 1.5, SECRET, 0.25, -0.5, release=True)
    assert struct.unpack_from("<BBHIdff", cmd) == (2, wire.CMD_VEL, wire.F_RELEASE, 9, 1.5, 0.25, -0.5)
    assert cmd[24:] == mac(cmd[:24])
    claim = wire.encode_claim(3, 0.0, "bob", None)
    assert claim[16:20] == b"\x03bob" and claim[20:] == bytes(16) and len(claim) == 36
    assert not wire.decode(claim).has_proof and not wire.decode(claim).proves(SECRET)
    renew = wire.encode_claim(4, 0.0, "bob", SECRET)
    assert renew[20:] == mac(renew[:20])
    refused = wire.encode_claim_reply(0, 0.0, False, None, "bob#0badf00d", "robot is driven by bob#0badf00d")
    assert refused[16:32] == bytes(16) and refused[32] == 12 and refused[33:45] == b"bob#0badf00d"
    assert wire.decode(refused).secret is None


def test_mark_layout_is_as_documented():
    """docs/bridge.md: MARK (11) = header, str8 room, str8 scene, MAC of the bytes before it."""
    import hashlib
    import hmac

    m = wire.encode_mark(12, 3.5, SECRET, "lab", "laboratory")
    assert struct.unpack_from("<BBHId", m) == (2, wire.MARK, 0, 12, 3.5)
    assert m[16:20] == b"\x03lab" and m[20:31] == b"\x0alaboratory" and len(m) == 31 + 16
    assert m[31:] == hmac.new(SECRET, m[:31], hashlib.sha256).digest()[:16]
    msg = wire.decode(m)
    assert isinstance(msg, wire.Mark) and (msg.room, msg.scene, msg.seq) == ("lab", "laboratory", 12)
    assert msg.proves(SECRET) and not msg.proves(bytes(16))
    end = wire.decode(wire.encode_mark(13, 0.0, SECRET, ""))  # the end of the current room: 16 + 2 + 16 bytes
    assert (end.room, end.scene) == ("", None) and len(wire.encode_mark(13, 0.0, SECRET, "")) == 34
    assert wire.decode(wire.encode_mark(14, 0.0, SECRET, " kitchen ", "")).room == "kitchen"  # trimmed, no scene
    # a mark is not a command: the MAC covers the type, so a mark's bytes relabelled CMD_VEL do not prove
    tampered = bytearray(m)
    tampered[17] ^= 1  # "lab" -> "mab"
    assert not wire.decode(bytes(tampered)).proves(SECRET)
    for room, scene in (("a" * 65, None), ("a\nb", None), ("lab", "x\x7f"), ("", "laboratory")):
        with pytest.raises(ValueError):
            wire.encode_mark(1, 0.0, SECRET, room, scene)
    body = wire.encode_mark(1, 0.0, SECRET, "ab")
    for bad, why in ((body[:16] + b"\x02a\n" + body[19:], "control"),
                     (body[:16] + b"\x02 a" + body[19:], "blanks"),
                     (body[:16] + b"\x00\x03lab" + body[-16:], "has no scene"),
                     (body[:-1], "short"), (body + b"x", "long")):
        with pytest.raises(wire.WireError, match=why):
            wire.decode(bad)


def test_public_names_reveal_nothing_of_the_secret():
    name = wire.public_name("alice", SECRET)
    assert name == "alice#" + wire.lease_tag(SECRET) and len(wire.lease_tag(SECRET)) == 8
    assert SECRET.hex()[:8] not in name and wire.token_tag(SECRET) != wire.lease_tag(SECRET)
    for bad in ("", "a" * 33, "al ice", "a/b", "é", "x#1"):
        with pytest.raises(ValueError):
            wire.check_driver_name(bad)
    body = wire.encode_claim(1, 0.0, "ok", None)
    bad_name = body[:16] + b"\x02a/" + body[19:]
    with pytest.raises(wire.WireError, match="value"):
        wire.decode(bad_name)


def test_version_1_is_recognised_and_refused_clearly():
    v1_claim = struct.pack("<BBHId", 1, wire.CLAIM, 0, 1, 0.0) + struct.pack("<Q", 0xE613)
    v1_cmd = struct.pack("<BBHId", 1, wire.CMD_VEL, 0, 1, 0.0) + struct.pack("<Qff", 0xE613, 0.2, 0.0)
    for payload in (v1_claim, v1_cmd):
        with pytest.raises(wire.WireError, match="wire version 1 is no longer accepted: upgrade semloc"):
            wire.decode(payload)
        assert wire.is_version_1(payload)
    with pytest.raises(wire.WireError, match="wire version 7 is unknown"):
        wire.decode(bytes([7]) + v1_cmd[1:])
    # what the robot answers a v1 claim: a v1 CLAIM_REPLY (not granted) that a v1 teleop can print
    ans = wire.encode_v1_claim_refusal()
    v, t, flags = struct.unpack_from("<BBH", ans)
    assert (v, t, flags) == (1, wire.CLAIM_REPLY, 0) and struct.unpack_from("<Q", ans, 16) == (0,)
    assert ans[25:].decode() == wire.V1_REFUSAL and ans[24] == len(wire.V1_REFUSAL)


def test_decoder_rejects_and_counts():
    d = wire.Decoder()
    good = wire.encode_nodes(1, 0.0, [0.1, 0.2, 0.7])
    assert d(good) is not None
    bad_version = bytes([1]) + good[1:]
    short = good[:-1]
    long = good + b"\0"
    bad_sum = good[:-2] + struct.pack("<H", struct.unpack("<H", good[-2:])[0] + 1)
    sparse = wire.encode_nodes(1, 0.0, np.arange(1, 101, dtype=float), k=8)
    bad_index = sparse[:22] + struct.pack("<H", 999) + sparse[24:]
    for payload in (bad_version, short, long, bad_sum, bad_index, b"", b"\x02\x63" + bytes(14),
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


_TYPES = st.sampled_from(sorted(wire.TYPE_NAMES))


@settings(max_examples=400, deadline=None)
@given(st.one_of(st.binary(max_size=300),
                 st.tuples(st.sampled_from([1, 2]), _TYPES, st.integers(0, 0xFFFF), st.binary(max_size=200)).map(
                     lambda t: struct.pack("<BBHId", t[0], t[1], t[2], 1, 0.0) + t[3])))
def test_decoder_never_raises_on_any_bytes(payload):
    d = wire.Decoder()
    msg = d(payload)
    assert (msg is None) == (d.total_rejected == 1)


def test_docs_bridge_examples_run():
    """The self-contained examples of docs/bridge.md (the wire format and the teleop lease) run as written."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "bridge.md").read_text(encoding="utf-8")
    blocks = [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S)
              if b.startswith("from semloc.bridge import wire\n")]
    assert len(blocks) == 2
    for b in blocks:
        exec(compile(b, "docs/bridge.md", "exec"), {})
