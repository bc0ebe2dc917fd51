"""The MCAP writer's fast path against mcap's own ``add_message``, for the installed mcap.

``FastWriter.put`` relies on private state of mcap's Writer (the mcap version is pinned in
pyproject.toml); these tests fail when an mcap release changes what it relies on, instead of
the recorder silently slowing down or writing a different file.
"""

from __future__ import annotations

import inspect
import io

import numpy as np

from companion.recording.api import LogRecorder
from companion.recording.process import ProcessRecorder
from companion.recording.recorder import Recorder
from companion.recording.writer import FastWriter, compression_type


def _write(use_put: bool, compression: str) -> bytes:
    rng = np.random.default_rng(5)
    out = io.BytesIO()
    w = FastWriter(out, chunk_size=4096, compression=compression_type(compression))
    w.start(profile="", library="test")
    sid = w.register_schema("s", "jsonschema", b"{}")
    channels = [w.register_channel(f"/t{i}", "json", sid) for i in range(3)]
    t = 1_700_000_000_000_000_000
    for i in range(3000):
        t += int(rng.integers(-1000, 1_000_000))  # out-of-order times too
        cid = channels[int(rng.integers(0, 3))]
        data = bytes(rng.integers(0, 256, int(rng.integers(0, 200)), dtype=np.uint8))
        if use_put:
            w.put(cid, t, data)
        else:
            w.add_message(cid, t, data, t)
        if i == 1500:
            w.flush()
    w.finish()
    return out.getvalue()


def test_fast_path_is_active_with_the_installed_mcap():
    w = FastWriter(io.BytesIO())
    assert w.fast, "mcap's Writer internals changed: FastWriter.put fell back to add_message"


def test_fast_path_writes_the_same_bytes_as_add_message():
    for compression in ("none", "zstd"):
        assert _write(True, compression) == _write(False, compression), compression


def test_both_recorders_have_the_protocols_signatures():
    members = [n for n, v in vars(LogRecorder).items() if callable(v) and not n.startswith("_")]
    assert {"record_frame", "record_planner", "close", "now"} <= set(members)
    for cls in (Recorder, ProcessRecorder):
        for name in members:
            expected = inspect.signature(getattr(LogRecorder, name))
            got = inspect.signature(getattr(cls, name))
            assert [(p.name, p.kind, p.default) for p in got.parameters.values()] == \
                [(p.name, p.kind, p.default) for p in expected.parameters.values()], f"{cls.__name__}.{name}"
        assert isinstance(cls.closed, property), cls.__name__
