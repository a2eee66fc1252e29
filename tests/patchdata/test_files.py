"""The one atomic writer and the one JSON-ready copy (patchdata/files.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from patchdata.files import atomic_write, jsonable


def test_atomic_write_takes_bytes_text_or_a_writer(tmp_path):
    assert atomic_write(tmp_path / "a" / "b.txt", "héllo").read_text() == "héllo"
    assert atomic_write(tmp_path / "c.bin", b"\x00\x01").read_bytes() == b"\x00\x01"
    path = atomic_write(tmp_path / "d.npz", lambda f: np.savez(f, x=np.arange(3)), temp=tmp_path / ".d.tmp")
    assert path == tmp_path / "d.npz" and np.load(path)["x"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "c.bin", "d.npz"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = atomic_write(tmp_path / "m.json", "old")

    def fails(f):
        f.write(b"half")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(path, fails)
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["m.json"]


def test_jsonable_the_episode_log_form():
    value = {1: (np.float32(0.1234567891), np.int64(3), np.bool_(True), float("nan")), "a": np.array([[1.23456789, 2]])}
    out = jsonable(value, digits=6, non_finite="keep")
    assert out["1"][:3] == [0.123457, 3, True] and math.isnan(out["1"][3]) and out["a"] == [[1.234568, 2.0]]
    assert type(out["1"][1]) is int and type(out["1"][2]) is bool


def test_jsonable_non_finite_forms():
    values = [float("nan"), np.float64("inf"), -math.inf]
    assert jsonable(values) == [None, "inf", "-inf"]
    assert jsonable(values, non_finite="null")[0] is None and jsonable(values, non_finite="null")[1:] == [math.inf, -math.inf]
    assert json.dumps(jsonable({"p": Path("x/y"), "t": (1, "s", None)})) == '{"p": "x/y", "t": [1, "s", null]}'
    with pytest.raises(ValueError, match="non_finite must be one of"):
        jsonable(1.0, non_finite="drop")


def test_strict_refuses_what_json_cannot_hold():
    with pytest.raises(TypeError, match="cannot write object as JSON"):
        jsonable({"x": [object()]}, strict=True)
    assert jsonable({"x": object}, strict=False)["x"] is object
