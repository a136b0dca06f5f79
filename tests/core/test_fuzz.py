"""Fuzzing the loaders: random and mutated files only ever give the clear SwellInputError, never a crash.

``make test`` runs a short seeded pass; ``make fuzz`` sets SWELL_FUZZ_EXAMPLES for a long one.
"""

import io
import json
import os
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from swell_addon.errors import SwellInputError
from swell_addon.heightfield import load_heights, save_exr_sequence
from swell_addon.target import columns_from_strokes, load_target_json

EXAMPLES = int(os.environ.get("SWELL_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _valid_npz() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, heights=np.random.default_rng(0).normal(size=(2, 9, 9)).astype(np.float32))
    return buf.getvalue()


def _valid_npy() -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.zeros((2, 9, 9), np.float32))
    return buf.getvalue()


def _valid_exr(tmp) -> bytes:
    save_exr_sequence(tmp, np.ones((1, 9, 9), np.float32))
    return next(tmp.glob("*.exr")).read_bytes()


def mutate(data: bytes, edits) -> bytes:
    b = bytearray(data)
    for pos, val, cut in edits:
        if not b:
            break
        if cut:
            del b[pos % len(b):]
        else:
            b[pos % len(b)] = val
    return bytes(b)


EDITS = st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255), st.booleans()), max_size=8)


def _load_or_clear_error(path):
    try:
        seq = load_heights(path)
    except SwellInputError as e:
        assert str(e) and "\n" not in str(e)
        return
    assert np.isfinite(seq.heights).all() and seq.heights.ndim == 3


def _mutated_file(tmp_path_factory, suffix: str, good: bytes, edits):
    p = tmp_path_factory.mktemp(suffix.strip(".")) / f"h{suffix}"
    p.write_bytes(mutate(good, edits))
    _load_or_clear_error(p)


@seed(1)
@FUZZ
@given(edits=EDITS)
def test_mutated_npz(tmp_path_factory, edits):
    _mutated_file(tmp_path_factory, ".npz", _valid_npz(), edits)


@seed(2)
@FUZZ
@given(edits=EDITS)
def test_mutated_npy(tmp_path_factory, edits):
    _mutated_file(tmp_path_factory, ".npy", _valid_npy(), edits)


@seed(3)
@FUZZ
@given(edits=EDITS)
def test_mutated_exr(tmp_path_factory, edits):
    d = tmp_path_factory.mktemp("exr")
    good = _valid_exr(d)
    (d / "height_0002.exr").write_bytes(mutate(good, edits))
    _load_or_clear_error(d)


@seed(4)
@FUZZ
@given(data=st.binary(max_size=400), suffix=st.sampled_from([".npz", ".npy"]))
def test_random_bytes(tmp_path_factory, data, suffix):
    p = tmp_path_factory.mktemp("rnd") / f"h{suffix}"
    p.write_bytes(data)
    _load_or_clear_error(p)


@seed(5)
@FUZZ
@given(data=st.binary(max_size=300))
def test_random_png(tmp_path_factory, data):
    d = tmp_path_factory.mktemp("png")
    (d / "f_0001.png").write_bytes(b"\x89PNG\r\n\x1a\n" + data)
    _load_or_clear_error(d)


JSONISH = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=5),
                       lambda c: st.lists(c, max_size=5) | st.dictionaries(st.sampled_from(["points", "strokes", "x"]),
                                                                           c, max_size=3), max_leaves=30)


@seed(6)
@FUZZ
@given(doc=JSONISH)
def test_random_target_json(tmp_path_factory, doc):
    p = tmp_path_factory.mktemp("tgt") / "t.json"
    p.write_text(json.dumps(doc))
    try:
        strokes = load_target_json(p)
        columns_from_strokes(strokes, (40, 50))
    except SwellInputError as e:
        assert str(e)


def test_zip_that_is_not_npz_is_refused(tmp_path):
    p = tmp_path / "h.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("heights.npy", b"garbage")
    with pytest.raises(SwellInputError):
        load_heights(p)
