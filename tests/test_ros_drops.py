"""semloc.ros.common.BadMessages without a master: drops by reason and topic, sequence gaps per publisher."""
from __future__ import annotations

import pytest

from semloc.ros.common import DROP_REASONS, BadMessages


class _Msg:
    def __init__(self, seq, caller="/pub_a"):
        self.header = type("H", (), {"seq": seq})()
        self._connection_header = {"callerid": caller}


def test_counts_by_reason_and_topic():
    bad = BadMessages(publish=False)
    bad.drop("/r/detections", "NaN probability")
    bad.drop("/r/camera/rgb/image_raw", "busy", reason="superseded", n=2)
    assert bad.total == bad.count == 3
    c = bad.counts()
    assert set(c) == set(DROP_REASONS) and c["bad_content"] == 1 and c["superseded"] == 2 and c["unpaired"] == 0
    assert bad.by_topic() == {"/r/detections": {"bad_content": 1}, "/r/camera/rgb/image_raw": {"superseded": 2}}
    with pytest.raises(ValueError, match="unknown drop reason"):
        bad.drop("/x", "?", reason="lost")


def test_sequence_gaps_per_publisher_are_counted_once():
    bad = BadMessages(publish=False)
    for seq in (1, 2, 3, 7, 8):  # 4, 5, 6 never arrived
        bad.watch("/t", _Msg(seq))
    for seq in (10, 11, 15):  # another publisher on the same topic: its own numbering
        bad.watch("/t", _Msg(seq, "/pub_b"))
    assert bad.counts()["queue_overflow"] == 3 + 3
    bad.watch("/t", _Msg(1))  # publisher restarted: numbering starts again, nothing lost
    bad.watch("/t", _Msg(2))
    bad.watch("/t", _Msg(0, "/pub_c"))  # a publisher that does not number its messages
    bad.watch("/t", _Msg(0, "/pub_c"))
    bad.watch("/t", object())  # no header at all
    assert bad.counts()["queue_overflow"] == 6 and bad.total == 6
