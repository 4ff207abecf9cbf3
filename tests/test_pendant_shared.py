"""Shared memory between the page and the loop: named fields, and every read one whole write
while another process writes as fast as it can (the sequence lock)."""

import multiprocessing
import time

import numpy as np
import pytest

from leadthrough.pendant.shared import HAND_FIELDS, SharedBlock, snapshot_fields


def test_fields_are_named_views_and_a_read_is_a_copy_of_the_last_write():
    block = SharedBlock((("a", 1), ("v", 3), ("b", 1)))
    assert block.size == 5 and block.index("b") == 4
    views = block.views()
    views["v"][:] = [1.0, 2.0, 3.0]
    views["b"][0] = 7.0
    assert block.writes == 0
    block.publish()
    views["b"][0] = 8.0  # not published yet
    copy = block.read()
    assert block.writes == 1 and copy.tolist() == [0.0, 1.0, 2.0, 3.0, 7.0] and block.peek("b") == 7.0
    with pytest.raises(KeyError):
        block.index("v")


def test_the_snapshot_layout_fits_the_arm():
    names = dict(snapshot_fields(7))
    assert names["q"] == names["qd"] == 7 and names["tcp_rotation"] == 9 and names["wrench"] == 6
    assert dict(HAND_FIELDS)["handle_wxyz"] == 4


def _writer(block: SharedBlock, count: int, burst: int) -> None:
    values = block.local
    for k in range(1, count + 1):
        values[:] = k  # every field of write k holds k
        block.publish()
        if k % burst == 0:
            time.sleep(0.001)  # like a loop between cycles: a reader's copy can complete only in a gap


def test_reads_are_never_torn_while_another_process_writes():
    ctx = multiprocessing.get_context("spawn")
    block = SharedBlock([("x", 200_000)], ctx)  # large: a copy takes long enough to overlap writes
    count, burst = 1500, 10
    writer = ctx.Process(target=_writer, args=(block, count, burst))
    writer.start()
    seen = set()
    out = np.empty(block.size)
    while writer.is_alive() or not seen:
        block.read(out)
        assert out.min() == out.max(), "a read mixed two writes"
        seen.add(out[0])
    writer.join(30)
    assert writer.exitcode == 0
    assert block.read()[0] == count and block.writes == count
    assert len(seen) > 2  # the reads really overlapped the writes
