"""The map grid and file format: lookups against a direct reference, save/load, bad files."""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import struct
import tracemalloc
import zlib
from pathlib import Path

import numpy as np
import pytest

import cspace_planner.io.mapfile as mapfile_mod
from cspace_planner import MapError
from cspace_planner.engine.cmap import LIMIT_MAX, CSpaceMap
from cspace_planner.io.mapfile import FORMAT_VERSION, MAGIC


def make_map(rng, shape=(16, 12, 10), wrap=(False, True, False)):
    free = rng.random(shape) > 0.4
    lower = np.array([-1.0, -np.pi, 0.0])[: len(shape)]
    upper = np.array([2.0, np.pi, 0.3])[: len(shape)]
    level = np.where(free, 0, rng.integers(1, 4, size=shape)).astype(np.uint8)
    levels = [
        {"level": 1, "joint": "a", "rows_total": 1, "rows_evaluated": 1, "rows_pruned": 0, "points": 9, "time_s": 0.1}
    ]
    meta = {"robot_digest": "r" * 64, "scene_digest": "s" * 64, "stats": {"levels": levels}}
    return CSpaceMap(free, ["a", "b", "c"][: len(shape)], lower, upper, wrap=wrap[: len(shape)], level=level, meta=meta)


def reference_free(cmap, q):
    """Cell lookup written directly from the definition (closed cells, wrap on continuous joints)."""
    q = np.array(q, dtype=float)
    for j in range(cmap.ndim):
        if cmap.wrap[j]:
            q[j] = cmap.lower[j] + (q[j] - cmap.lower[j]) % (2 * np.pi)
        if not (cmap.lower[j] <= q[j] <= cmap.upper[j]):
            return False
    idx = []
    for j in range(cmap.ndim):
        w = (cmap.upper[j] - cmap.lower[j]) / cmap.shape[j]
        i = int((q[j] - cmap.lower[j]) // w)
        idx.append(min(i, cmap.shape[j] - 1))
    return bool(cmap.free[tuple(idx)])


def test_lookups_match_the_definition(rng):
    cmap = make_map(rng)
    Q = rng.uniform([-1.5, -9.0, -0.1], [2.5, 9.0, 0.4], size=(20000, 3))
    # states on cell boundaries and exactly at the limits
    edges = np.array([[-1.0, -np.pi, 0.0], [2.0, np.pi, 0.3], [2.0, 0.0, 0.3], [0.5, 3 * np.pi, 0.15]])
    Q = np.vstack([Q, edges, [[np.nan, 0, 0.1], [0.0, np.inf, 0.1]]])
    ref = np.array([reference_free(cmap, q) if np.all(np.isfinite(q)) else False for q in Q])
    assert np.array_equal(cmap.is_free_batch(Q), ref)
    assert [cmap.is_free(q) for q in Q[:2000]] == ref[:2000].tolist()


def test_a_map_is_a_read_only_snapshot(rng, monkeypatch):
    """The map copies the caller's array and never changes: its lookups, compiled tables and
    component labels are computed once per map (plan() on the same map reuses them)."""
    import cspace_planner.planning.components as pl

    free = rng.random((16, 12, 10)) > 0.4
    cmap = CSpaceMap(free, ["a", "b", "c"], [-1.0, -1.0, 0.0], [2.0, 1.0, 0.3])
    q = cmap.cell_center((3, 4, 5))
    before = cmap.is_free(q)
    free[3, 4, 5] = not free[3, 4, 5]  # the caller's array changes; the map does not
    assert cmap.free[3, 4, 5] == before == cmap.is_free(q) != free[3, 4, 5]
    with pytest.raises(ValueError):
        cmap.free[3, 4, 5] = True
    with pytest.raises(AttributeError):
        cmap.free = free
    # an array handed over read-only and owned is adopted without a copy
    owned = np.ones((4, 4), bool)
    owned.flags.writeable = False
    assert CSpaceMap(owned, ["a", "b"], [0, 0], [1, 1]).free is owned
    # labels computed once for the map (the same object on every call), not once per call
    first = pl.free_components(cmap)
    assert pl.free_components(cmap) is first
    other = CSpaceMap(free, ["a", "b", "c"], [-1.0, -1.0, 0.0], [2.0, 1.0, 0.3])
    assert pl.free_components(other) is not first  # another map: its own labels


def test_cell_helpers(rng):
    cmap = make_map(rng)
    idx = (3, 5, 9)
    lo, hi = cmap.cell_bounds(idx)
    assert cmap.cell_of(cmap.cell_center(idx)) == idx
    assert cmap.cell_of(lo + 1e-12) == idx and cmap.cell_of(hi - 1e-12) == idx
    assert cmap.cell_of([2.0, 0.0, 0.3])[0] == cmap.shape[0] - 1  # the upper limit is in the last cell
    assert cmap.cell_of([2.0001, 0.0, 0.1]) is None


def test_save_load_round_trip(rng, tmp_path):
    cmap = make_map(rng)
    path = cmap.save(tmp_path / "m.cspace")
    back = CSpaceMap.load(path)
    assert np.array_equal(back.free, cmap.free) and np.array_equal(back.level, cmap.level)
    assert back.joint_names == cmap.joint_names and back.wrap.tolist() == cmap.wrap.tolist()
    np.testing.assert_array_equal(back.lower, cmap.lower)
    assert back.meta["stats"] == cmap.meta["stats"]
    assert path.stat().st_size < cmap.free.size // 8 + cmap.free.size + 4096  # bits are packed


class _Digest:
    def __init__(self, d, names=("a", "b", "c")):
        self._d, self.joint_names = d, names

    def digest(self):
        return self._d


def test_bad_files_raise_map_error(rng, tmp_path):
    cmap = make_map(rng)
    good = cmap.save(tmp_path / "good.cspace").read_bytes()
    cases = {
        "missing": None,
        "not_a_map": b"hello world, not a map at all",
        "truncated": good[: len(good) // 2],
        "truncated_header": good[: len(MAGIC) + 20],
        "corrupted_bit": good[:-40] + bytes([good[-40] ^ 0x10]) + good[-39:],
        "other_version": MAGIC + (FORMAT_VERSION + 1).to_bytes(4, "little") + good[len(MAGIC) + 4 :],
        "padded": good + b"\0",
    }
    for name, data in cases.items():
        path = tmp_path / (name + ".cspace")
        if data is not None:
            path.write_bytes(data)
        with pytest.raises(MapError) as info:
            CSpaceMap.load(path)
        assert str(path) in str(info.value), name
    with pytest.raises(MapError, match="version"):
        CSpaceMap.load(tmp_path / "other_version.cspace")
    path = tmp_path / "good.cspace"
    CSpaceMap.load(path, chain=_Digest("r" * 64), scene=_Digest("s" * 64))
    with pytest.raises(MapError, match="another robot"):
        CSpaceMap.load(path, chain=_Digest("x" * 64))
    with pytest.raises(MapError, match="another scene"):
        CSpaceMap.load(path, scene=_Digest("x" * 64))


def test_save_is_atomic(rng, tmp_path, monkeypatch):
    cmap = make_map(rng)
    path = cmap.save(tmp_path / "m.cspace")
    before = path.read_bytes()
    import cspace_planner.io.atomic as mod

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(mod.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        make_map(np.random.default_rng(9)).save(path)
    assert path.read_bytes() == before  # the old file is intact
    assert [p.name for p in tmp_path.iterdir()] == ["m.cspace"]  # no temporary left behind


# -- integrity of the whole file ---------------------------------------------------------------

FIXED = len(MAGIC) + 12  # magic, uint32 version, uint64 header length


def split_file(data: bytes):
    """(header dict, payload bytes) of a version-2 file, read by hand from the documented layout."""
    head_len = struct.unpack("<Q", data[len(MAGIC) + 4 : FIXED])[0]
    return json.loads(data[FIXED : FIXED + head_len]), data[FIXED + head_len : -32]


def seal(header: dict, payload: bytes, version: int = 2) -> bytes:
    """A file in the documented version-2 layout with a correct trailing SHA-256 (what a forger
    or a buggy writer could produce): the header values must then be caught on their own."""
    head = json.dumps(header).encode()
    body = MAGIC + struct.pack("<IQ", version, len(head)) + head + payload
    return body + hashlib.sha256(body).digest()


def version_1_file(cmap) -> bytes:
    """The layout of format version 1: payload SHA-256 in the header, nothing over the header."""
    bits = np.packbits(cmap.free.reshape(-1)).tobytes()
    labels = zlib.compress(cmap.level.tobytes())
    payload = bits + labels
    header = {
        "joint_names": list(cmap.joint_names),
        "lower": cmap.lower.tolist(),
        "upper": cmap.upper.tolist(),
        "shape": list(cmap.shape),
        "wrap": cmap.wrap.tolist(),
        "meta": {},
        "payload": {"bits": len(bits), "labels": len(labels), "sha256": hashlib.sha256(payload).hexdigest()},
    }
    head = json.dumps(header, sort_keys=True).encode()
    return MAGIC + struct.pack("<IQ", 1, len(head)) + head + payload


def load_error(tmp_path, data: bytes, name="bad.cspace") -> str:
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(MapError) as info:
        CSpaceMap.load(path)
    assert str(path) in str(info.value)
    return str(info.value)


def test_the_file_ends_with_a_sha256_of_everything_before_it(rng, tmp_path):
    data = make_map(rng).save(tmp_path / "m.cspace").read_bytes()
    assert FORMAT_VERSION == 2 and struct.unpack("<I", data[len(MAGIC) : len(MAGIC) + 4])[0] == 2
    assert hashlib.sha256(data[:-32]).digest() == data[-32:]
    header, payload = split_file(data)
    assert len(payload) == header["payload"]["bits"] + header["payload"]["labels"]


def test_every_changed_byte_of_header_and_payload_is_refused(rng, tmp_path):
    cmap = make_map(rng, shape=(6, 5, 4))
    data = cmap.save(tmp_path / "m.cspace").read_bytes()
    head_end = FIXED + struct.unpack("<Q", data[len(MAGIC) + 4 : FIXED])[0]
    path = tmp_path / "flipped.cspace"
    for pos in range(len(data)):
        for bit in (0x01, 0x80):
            path.write_bytes(data[:pos] + bytes([data[pos] ^ bit]) + data[pos + 1 :])
            with pytest.raises(MapError) as info:
                CSpaceMap.load(path)
            assert str(path) in str(info.value), (pos, bit)
    assert head_end > FIXED + 200 and len(data) > head_end + 10  # both parts were flipped


def test_header_edits_from_the_issue_are_refused(rng, tmp_path):
    """Each edit the issue found accepted: one digit of a limit, a shape of the same cell count,
    NaN and +-1e308 limits, a zero-size or negative shape, a flipped wrap flag."""
    free = rng.random((128, 128)) > 0.3
    cmap = CSpaceMap(free, ["a", "b"], [-2.5, -2.9], [2.5, 2.9], meta={"margin": 0.0})
    data = cmap.save(tmp_path / "m.cspace").read_bytes()
    text = data.decode("latin-1")
    edits = {
        "limit_digit": ("2.9", "2.8"),
        "same_cells": ('"shape": [128, 128]', '"shape": [64, 256]'),
        "nan": ("-2.5", "NaN "),
        "huge": ("-2.5", "-1e308"),
        "huge_up": ("2.9]", "1e308]"),
        "zero": ('"shape": [128, 128]', '"shape": [128,   0]'),
        "negative": ('"shape": [128, 128]', '"shape": [-128, 128]'),
        "wrap": ('"wrap": [false, false]', '"wrap": [true, false] '),
    }
    for name, (old, new) in edits.items():
        assert old in text, name
        edited = text.replace(old, new, 1).encode("latin-1")
        if name == "zero":  # a shape that is no grid bounds no file: refused before the rest is read
            assert "shape [128, 0]" in load_error(tmp_path, edited, name + ".cspace")
        elif len(edited) == len(data):  # the stated header length still fits
            assert "checksum" in load_error(tmp_path, edited, name + ".cspace"), name
        else:
            load_error(tmp_path, edited, name + ".cspace")


def resealed_error(tmp_path, data, change, name) -> str:
    header, payload = split_file(data)
    change(header)
    return load_error(tmp_path, seal(header, payload), name + ".cspace")


def test_resealed_headers_with_bad_values_are_refused(rng, tmp_path):
    """A file with a correct checksum over wrong values (a forger, a buggy writer): the values
    themselves are validated, with the file and the field or joint in the message."""
    data = make_map(rng).save(tmp_path / "m.cspace").read_bytes()

    def setter(key, value, index=None):
        def change(h):
            if index is None:
                h[key] = value
            else:
                h[key][index] = value

        return change

    cases = {
        "nan_lower": (setter("lower", float("nan"), 0), "joint 'a'"),
        "inf_upper": (setter("upper", float("inf"), 2), "joint 'c'"),
        "huge_lower": (setter("lower", -1e308, 0), "joint 'a'"),
        "huge_upper": (setter("upper", 1e308, 2), "joint 'c'"),
        "beyond_max": (setter("upper", LIMIT_MAX * 2, 0), "joint 'a'"),
        "reversed": (setter("lower", 2.5, 0), "joint 'a'"),
        "equal": (setter("lower", 0.3, 2), "joint 'c'"),
        "zero_shape": (setter("shape", 0, 1), "shape"),
        "negative_shape": (setter("shape", -16, 0), "shape"),
        "float_shape": (setter("shape", 16.0, 0), "shape"),
        "bool_shape": (setter("shape", True, 2), "shape"),
        "absurd_shape": (setter("shape", [2**40, 2**40, 2**40]), "cannot fit"),
        "same_cells_other_bits": (setter("shape", [16, 12, 5]), "bits"),
        "short_shape": (setter("shape", [16, 12]), "a map of 16 x 12 cells"),  # fewer cells: file too large
        "wrap_flip": (setter("wrap", True, 0), "joint 'a'"),  # [-1, 2] is not one turn
        "wrap_unwrapped": (setter("lower", -3.0, 1), "joint 'b'"),  # a continuous joint of 6.14 rad
        "wrap_count": (setter("wrap", [False, True]), "wrap"),
        "wrap_int": (setter("wrap", 1, 1), "wrap"),
        "string_limit": (setter("lower", "-1.0", 0), "lower"),
        "bool_limit": (setter("upper", True, 0), "upper"),
        "duplicate_name": (setter("joint_names", "a", 1), "twice"),
        "empty_name": (setter("joint_names", "", 1), "name"),
        "number_name": (setter("joint_names", 7, 1), "name"),
        "margin_negative": (lambda h: h["meta"].update(margin=-0.1), "margin"),
        "margin_nan": (lambda h: h["meta"].update(margin=float("nan")), "margin"),
        "margin_string": (lambda h: h["meta"].update(margin="0.1"), "margin"),
        "self_collision": (lambda h: h["meta"].update(self_collision="yes"), "self_collision"),
        "locked_nan": (lambda h: h["meta"].update(locked={"j4": float("inf")}), "locked"),
        "meta_list": (setter("meta", [1, 2]), "meta"),
        "pairs": (lambda h: h["meta"].update(allowed_pairs=[["a"]]), "allowed_pairs"),
        "stats_level": (lambda h: h["meta"]["stats"]["levels"][0].update(level="1"), "levels[0].level"),
        "stats_missing": (lambda h: h["meta"]["stats"]["levels"][0].pop("points"), "levels[0].points"),
        "stats_levels": (lambda h: h["meta"]["stats"].update(levels={}), "levels"),
        "stats_budget": (lambda h: h["meta"]["stats"].update(options={"pairs_per_cell": "6"}), "pairs_per_cell"),
        "stats_warnings": (lambda h: h["meta"]["stats"].update(warnings=[1]), "warnings"),
        "stats_base": (lambda h: h["meta"]["stats"].update(base_in_collision=[[1]]), "base_in_collision"),
        "stats_time": (lambda h: h["meta"]["stats"].update(time_s=None), "time_s"),
        "labels_size": (lambda h: h["payload"].update(labels=h["payload"]["labels"] - 1), "payload"),
        "bits_size": (lambda h: h["payload"].update(bits=-1), "payload"),
        "no_payload": (lambda h: h.pop("payload"), "payload"),
        "no_shape": (lambda h: h.pop("shape"), "shape"),
    }
    for name, (change, needle) in cases.items():
        msg = resealed_error(tmp_path, data, change, name)
        assert needle in msg, (name, msg)
    # not JSON, deeply nested JSON
    header, payload = split_file(data)
    assert "header" in load_error(tmp_path, seal(header, payload)[:FIXED] + b"\xff" * 8, "x.cspace")
    nested = b"[" * 100_000 + b"]" * 100_000
    body = MAGIC + struct.pack("<IQ", 2, len(nested)) + nested + payload
    assert "header" in load_error(tmp_path, body + hashlib.sha256(body).digest(), "nested.cspace")


def test_a_resealed_label_stream_must_match_the_grid(rng, tmp_path):
    data = make_map(rng).save(tmp_path / "m.cspace").read_bytes()
    header, payload = split_file(data)
    bits = payload[: header["payload"]["bits"]]
    cells = 16 * 12 * 10
    for name, labels in {
        "short": zlib.compress(bytes(cells - 1)),
        "long": zlib.compress(bytes(cells + 1)),
        "garbage": b"\x78\x9c" + bytes(40),
        "trailing": zlib.compress(bytes(cells)) + b"x",
    }.items():
        header["payload"]["labels"] = len(labels)
        assert "labels" in load_error(tmp_path, seal(header, bits + labels), name + ".cspace"), name


def test_truncated_and_padded_files_are_refused(rng, tmp_path):
    data = make_map(rng, shape=(6, 5, 4)).save(tmp_path / "m.cspace").read_bytes()
    path = tmp_path / "cut.cspace"
    for n in range(len(data)):
        path.write_bytes(data[:n])
        with pytest.raises(MapError) as info:
            CSpaceMap.load(path)
        assert str(path) in str(info.value), n
    for pad in (b"\0", bytes(32), data[-32:]):
        load_error(tmp_path, data + pad)


def test_a_version_1_file_asks_for_a_rebuild(rng, tmp_path):
    msg = load_error(tmp_path, version_1_file(make_map(rng)), "old.cspace")
    assert "older cspace-planner" in msg and "header protection" in msg and "rebuild" in msg


def zlib_bomb(n_bytes: int) -> bytes:
    """A valid zlib stream of ``n_bytes`` zero bytes (a multiple of 1 MiB), built without
    inflating it: one compressed 1 MiB block repeated (full flushes make the blocks
    identical), and the Adler-32 of n zeros, ((n mod 65521) << 16) | 1, as the trailer."""
    mib = 1 << 20
    c = zlib.compressobj(9)
    first = c.compress(bytes(mib)) + c.flush(zlib.Z_FULL_FLUSH)
    block = c.compress(bytes(mib)) + c.flush(zlib.Z_FULL_FLUSH)
    end = c.flush()[:-4]  # the final empty block, without the trailer of the 2 MiB really given
    return first + block * (n_bytes // mib - 1) + end + (((n_bytes % 65521) << 16) | 1).to_bytes(4, "big")


def test_zlib_bomb_helper_makes_the_stream_it_claims():
    assert zlib.decompress(zlib_bomb(5 << 20)) == bytes(5 << 20)


def bomb_file(tmp_path, shape, inflated: int, name: str):
    """A sealed map file of ``shape`` whose labels stream inflates to ``inflated`` bytes."""
    cmap = CSpaceMap(np.ones(shape, bool), ["a", "b"], [0.0, 0.0], [1.0, 1.0], level=np.zeros(shape, np.uint8))
    header, payload = split_file(cmap.save(tmp_path / "m.cspace").read_bytes())
    bomb = zlib_bomb(inflated)
    header["payload"]["labels"] = len(bomb)
    path = tmp_path / name
    path.write_bytes(seal(header, payload[: header["payload"]["bits"]] + bomb))
    return path, len(bomb)


def load_traced(path, match):
    """(MapError message, peak traced bytes) of loading ``path``."""
    tracemalloc.start()
    try:
        with pytest.raises(MapError, match=match) as info:
            CSpaceMap.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert str(path) in str(info.value)
    return str(info.value), peak


def test_labels_that_inflate_to_gigabytes_fail_fast_in_bounded_memory(tmp_path):
    """A 4 MB file whose labels would inflate to 4 GiB for a grid of 64 x 64 cells is larger than
    such a grid's file can be: refused unread. A 0.5 MB stream that would inflate to 512 MiB
    fits the size of a 1024 x 1024 grid's file: inflated only up to the grid's cells."""
    path, size = bomb_file(tmp_path, (64, 64), 4 << 30, "bomb.cspace")
    assert size < 5 << 20
    msg, peak = load_traced(path, "has at most")
    assert peak < 1 << 20  # not even the file was read
    path, size = bomb_file(tmp_path, (1024, 1024), 512 << 20, "bomb2.cspace")
    assert size < 1 << 20  # within the largest labels stream of 2^20 cells
    msg, peak = load_traced(path, "inflate beyond")
    assert peak < path.stat().st_size + (1 << 20) + (4 << 20)  # the file read once, at most the grid's labels


def test_the_constructor_refuses_bad_grids():
    ok = dict(
        free=np.ones((4, 6), bool),
        joint_names=["a", "b"],
        lower=[-1.0, -np.pi],
        upper=[1.0, np.pi],
        wrap=[False, True],
        level=None,
        meta={"margin": 0.01},
    )

    def build(**change):
        kw = {**ok, **change}
        return CSpaceMap(kw.pop("free"), kw.pop("joint_names"), kw.pop("lower"), kw.pop("upper"), **kw)

    assert build().wrap.tolist() == [False, True]
    bad = {
        "nan": dict(lower=[np.nan, -np.pi]),
        "inf": dict(upper=[np.inf, np.pi]),
        "huge": dict(lower=[-1e308, -np.pi]),
        "reversed": dict(lower=[1.0, -np.pi], upper=[-1.0, np.pi]),
        "equal": dict(lower=[1.0, -np.pi]),
        "tiny_cells": dict(lower=[0.0, -np.pi], upper=[1e-12, np.pi]),
        "zero_axis": dict(free=np.ones((0, 6), bool)),
        "zero_d": dict(free=np.ones((), bool), joint_names=[], lower=[], upper=[], wrap=[]),
        "limit_count": dict(lower=[-1.0]),
        "limit_strings": dict(lower=["-1", "-3"]),
        "limit_objects": dict(lower=[None, 0.0]),
        "limit_ragged": dict(lower=[[1.0, 2.0], 3.0]),
        "wrap_count": dict(wrap=[True]),
        "wrap_strings": dict(wrap=["no", "yes"]),
        "wrap_span": dict(upper=[1.0, 3.0]),  # continuous but 6.14 rad
        "wrap_span_large": dict(lower=[-1.0, -2 * np.pi], upper=[1.0, 2 * np.pi]),  # two turns
        "names_str": dict(joint_names="ab"),
        "names_count": dict(joint_names=["a"]),
        "names_twice": dict(joint_names=["a", "a"]),
        "names_empty": dict(joint_names=["a", ""]),
        "names_numbers": dict(joint_names=[1, 2]),
        "free_nan": dict(free=np.full((4, 6), np.nan)),
        "free_strings": dict(free=np.full((4, 6), "x")),
        "free_twos": dict(free=np.full((4, 6), 2)),
        "level_shape": dict(level=np.zeros((6, 4), np.uint8)),
        "level_range": dict(level=np.full((4, 6), 300)),
        "level_negative": dict(level=np.full((4, 6), -1)),
        "level_float": dict(level=np.full((4, 6), 1.5)),
        "margin_negative": dict(meta={"margin": -1.0}),
        "margin_nan": dict(meta={"margin": float("nan")}),
        "margin_inf": dict(meta={"margin": float("inf")}),
        "margin_bool": dict(meta={"margin": True}),
        "meta_type": dict(meta=[("margin", 0.0)]),
        "locked_axis": dict(meta={"locked": {"a": 0.0}}),
        "locked_nan": dict(meta={"locked": {"c": float("nan")}}),
        "digest_type": dict(meta={"robot_digest": 12}),
        "padded_too_big": dict(
            free=np.ones((1,) * 24, bool),
            joint_names=list("abcdefghijklmnopqrstuvwx"),
            lower=[0.0] * 24,
            upper=[1.0] * 24,
            wrap=None,
        ),
    }
    for change in bad.values():
        with pytest.raises(MapError):
            build(**change)
    # accepted forms: 0/1 numbers, integer labels in range, a turn from 0, an old-style meta
    m = build(
        free=np.ones((4, 6)),
        level=np.ones((4, 6), np.int64),
        lower=[-1.0, 0.0],
        upper=[1.0, 2 * np.pi],
        meta={"margin": 0, "self_collision": False, "locked": {"c": 0.5}, "stats": {}},
    )
    assert m.free.dtype == bool and m.level.dtype == np.uint8 and m.meta["locked"] == {"c": 0.5}
    assert math.isclose(float(m.upper[1] - m.lower[1]), 2 * np.pi)


def test_every_map_built_from_a_loaded_file_is_validated(rng, tmp_path, monkeypatch):
    """load goes through check_grid before allocating, and through the constructor itself."""
    calls = []
    import cspace_planner.engine.cmap as cmap_mod

    real = cmap_mod.check_grid
    monkeypatch.setattr(cmap_mod, "check_grid", lambda *a, **k: calls.append(k.get("where")) or real(*a, **k))
    path = make_map(rng).save(tmp_path / "m.cspace")
    CSpaceMap.load(path)
    assert calls == [None, str(path), None]  # save's map, load's header, load's constructor


def test_a_map_file_is_read_in_memory_bounded_by_its_header(rng, tmp_path):
    """Only a regular file is read; its fixed part and header are read first, and a file larger
    than its header's grid allows is refused before the rest is read: memory stays about the
    size of a real map file, not of the file given."""
    good = make_map(rng).save(tmp_path / "m.cspace")
    cells = 16 * 12 * 10
    before_payload = len(good.read_bytes()) - 32 - len(split_file(good.read_bytes())[1])  # fixed part, header
    largest = before_payload + cells // 8 + cells + cells // 1000 + 64 + 32  # bits, zlib's worst case, digest
    cases = {}
    for name, size in (("huge", 256 << 20), ("just_over", largest + 1)):
        path = tmp_path / (name + ".cspace")
        path.write_bytes(good.read_bytes())
        os.truncate(path, size)  # sparse: costs no disk
        cases[name] = path
    at_most = tmp_path / "at_most.cspace"  # a file exactly at the bound is read (then its checksum fails)
    at_most.write_bytes(good.read_bytes())
    os.truncate(at_most, largest)
    for path in cases.values():
        msg, peak = load_traced(path, "has at most %d" % largest)
        assert peak < 1 << 20, (path, peak)
    assert "checksum" in load_error(tmp_path, at_most.read_bytes(), "at_most2.cspace")
    # a header length beyond MAX_HEADER is refused unread
    data = good.read_bytes()
    long_head = data[: len(MAGIC) + 4] + struct.pack("<Q", mapfile_mod.MAX_HEADER + 1) + data[FIXED:]
    assert "header of %d bytes" % (mapfile_mod.MAX_HEADER + 1) in load_error(tmp_path, long_head, "long.cspace")


@pytest.mark.parametrize("kind", ["folder", "fifo", "/dev/null", "/dev/zero", "symlink to /dev/zero"])
def test_only_a_regular_file_is_read_as_a_map(tmp_path, kind):
    path = tmp_path / "x.cspace"
    if kind == "folder":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind.startswith("symlink"):
        path.symlink_to("/dev/zero")
    else:
        path = Path(kind)

    def stuck(*_):
        raise AssertionError("load waited on %s" % path)

    old = signal.signal(signal.SIGALRM, stuck)
    signal.alarm(10)  # a FIFO with no writer must not be waited on
    try:
        with pytest.raises(MapError, match="not a regular file") as info:
            CSpaceMap.load(path)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    assert str(path) in str(info.value)


def build_record_map(rng):
    """A map whose meta records its build as build_cspace writes it (resolution twice, levels)."""
    cmap = make_map(rng)
    meta = dict(cmap.meta, resolution=[16, 12, 10])
    levels = [dict(meta["stats"]["levels"][0], level=k + 1, joint=j) for k, j in enumerate("abc")]
    meta["stats"] = {"levels": levels, "resolution": [16, 12, 10]}
    return CSpaceMap(cmap.free, cmap.joint_names, cmap.lower, cmap.upper, wrap=cmap.wrap, level=cmap.level, meta=meta)


def test_a_resealed_header_must_agree_with_the_build_record(rng, tmp_path):
    """A forger can recompute the unkeyed SHA-256: a grid shape of the same cell count, or joints
    in another order, must still disagree with the resolution and joints the meta records."""
    data = build_record_map(rng).save(tmp_path / "m.cspace").read_bytes()
    assert CSpaceMap.load(tmp_path / "m.cspace").shape == (16, 12, 10)

    def reshape(h):
        h["shape"] = [16, 6, 20]  # 1920 cells, the same bits

    def drop(key):
        def change(h):
            reshape(h)
            h["meta"].pop(key) if key != "stats.resolution" else h["meta"]["stats"].pop("resolution")

        return change

    msg = resealed_error(tmp_path, data, reshape, "reshaped")
    assert "grid shape [16, 6, 20] is not the resolution [16, 12, 10]" in msg
    assert "stats.resolution" in resealed_error(tmp_path, data, drop("resolution"), "reshaped2")
    assert "(meta field resolution)" in resealed_error(tmp_path, data, drop("stats.resolution"), "reshaped3")

    def swap(h):
        h["joint_names"][:2] = ["b", "a"]  # the same limits and wrap flags, other names

    msg = resealed_error(tmp_path, data, swap, "swapped")
    assert "level 1 was built for joint 'a', the grid's axis 1 is joint 'b'" in msg
    msg = resealed_error(tmp_path, data, lambda h: h["meta"]["stats"]["levels"][2].update(level=4), "level4")
    assert "levels[2].level = 4" in msg
    msg = resealed_error(tmp_path, data, lambda h: h["meta"].update(resolution=[16, "12", 10]), "res_type")
    assert "meta field resolution must be one cell count per joint" in msg
    # the constructor applies the same rule to what it is given
    good = build_record_map(rng)
    with pytest.raises(MapError, match=r"grid shape \[16, 12, 10\] is not the resolution \[12, 16, 10\]"):
        CSpaceMap(
            good.free,
            good.joint_names,
            good.lower,
            good.upper,
            wrap=good.wrap,
            meta=dict(good.meta, resolution=[12, 16, 10]),
        )
    with pytest.raises(MapError, match="axis 2 is joint 'c'"):
        CSpaceMap(good.free, ["a", "c", "b"], good.lower, good.upper, wrap=good.wrap, meta=good.meta)
    # a meta without a record of the build is not compared
    assert CSpaceMap(good.free, ["x", "y", "z"], good.lower, good.upper, wrap=good.wrap, meta={}).shape == good.shape


def test_meta_must_be_json_data(rng, tmp_path):
    """Construction refuses meta that a file cannot hold, naming the field; so does to_bytes
    for values put into meta afterwards. No TypeError, no RecursionError."""
    grid = dict(free=np.ones((4, 4), bool), joint_names=["a", "b"], lower=[0.0, 0.0], upper=[1.0, 1.0])
    loop = {"k": 1}
    loop["self"] = loop
    chain_list = []
    chain_list.append(chain_list)
    bad = {
        "object": ({"x": object()}, "field x holds a object"),
        "nested object": ({"stats": {"extra": [1, {"y": {1, 2}}]}}, "field stats.extra[1].y holds a set"),
        "self dict": ({"loop": loop}, "field loop.self.self"),
        "self list": ({"l": chain_list}, "field l[0][0]"),
        "nan": ({"stats": {"q": float("nan")}}, "field stats.q = nan must be a finite number"),
        "numpy inf": ({"v": np.float32(np.inf)}, "field v = inf"),
        "array nan": ({"a": np.array([1.0, np.nan])}, "field a[1] = nan"),
        "int key": ({"d": {1: "x"}}, "field d has a key 1"),
        "bytes": ({"b": b"x"}, "field b holds a bytes"),
        "huge int": ({"n": 10**5000}, "field n: an integer of 16610 bits"),
        "string array": ({"s": np.array(["x"])}, "field s is an array"),
    }
    for name, (meta, needle) in bad.items():
        with pytest.raises(MapError) as info:
            CSpaceMap(**grid, meta=meta)
        assert needle in str(info.value) and str(info.value).startswith("CSpaceMap: meta field"), (name, info.value)
    # accepted: numpy scalars and arrays, tuples, nesting as build_cspace writes it; it round-trips
    meta = {
        "stats": {
            "levels": [],
            "n": np.int64(3),
            "t": np.float32(0.5),
            "v": np.arange(3),
            "f": np.bool_(True),
            "pair": ("a", "b"),
            "deep": [[[{"x": None}]]],
        }
    }
    m = CSpaceMap(**grid, meta=meta)
    back = CSpaceMap.load(m.save(tmp_path / "ok.cspace")).meta["stats"]
    assert back == {
        "levels": [],
        "n": 3,
        "t": 0.5,
        "v": [0, 1, 2],
        "f": True,
        "pair": ["a", "b"],
        "deep": [[[{"x": None}]]],
    }
    # a value put into meta after construction: to_bytes names it
    m.meta["later"] = {"z": object()}
    with pytest.raises(MapError, match="CSpaceMap.to_bytes: meta field later.z holds a object"):
        m.to_bytes()
    m.meta["later"] = loop
    with pytest.raises(MapError, match="nests more than"):
        m.save(tmp_path / "loop.cspace")
    assert not (tmp_path / "loop.cspace").exists()


# -- is_free of one configuration: the compiled and the Python lookup ----------------------------------


def _lookup_cases(rng):
    """Maps with continuous and bounded joints, and configurations that probe every edge: uniform,
    exactly on cell boundaries and the limits, a hair either side of them, many turns out on the
    continuous joints, outside the limits, NaN and inf."""
    maps = [
        CSpaceMap(rng.random((7, 5)) < 0.5, ["a", "b"], [-1.0, 0.0], [2.0, 0.5]),
        CSpaceMap(
            rng.random((6, 4, 5)) < 0.5,
            ["a", "b", "c"],
            [-np.pi, -1.0, 0.0],
            [np.pi, 1.0, 3.0],
            wrap=[True, False, False],
        ),
        CSpaceMap(
            rng.random((3, 4, 5, 6)) < 0.5,
            ["a", "b", "c", "d"],
            [-1.0, -np.pi, 0.0, -0.3],
            [1.0, np.pi, 0.2, 0.3],
            wrap=[False, True, False, False],
        ),
    ]
    for cmap in maps:
        n, lo, hi, w = cmap.ndim, cmap.lower, cmap.upper, cmap.cell_size
        Q = [rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (400, n))]
        on = lo + rng.integers(0, np.asarray(cmap.shape) + 1, (400, n)) * w  # boundaries, both limits
        Q += [on, np.nextafter(on, np.inf), np.nextafter(on, -np.inf)]
        turns = rng.uniform(lo, hi, (100, n))
        turns[:, cmap.wrap] += rng.integers(-50, 50, (100, int(cmap.wrap.sum()))) * 2 * np.pi
        Q.append(turns)
        bad = rng.uniform(lo, hi, (30, n))
        bad[np.arange(30), rng.integers(0, n, 30)] = rng.choice([np.nan, np.inf, -np.inf], 30)
        Q.append(bad)
        yield cmap, np.vstack(Q)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_is_free_answers_as_the_cell_of_the_configuration(compiled, rng):
    """is_free(q) is free[cell_of(q)] (False where cell_of is None), whichever lookup runs; and
    strictly inside a cell it reads that cell, found independently with exact rationals."""
    from fractions import Fraction

    from cspace_planner import backend

    if compiled and backend.extension("gridcheck") is None:
        pytest.skip("the compiled extension is not built")
    with backend.compiled(compiled, "gridcheck"):
        for cmap, Q in _lookup_cases(rng):
            expected = [(idx is not None and bool(cmap.free[idx])) for idx in map(cmap.cell_of, Q)]
            got = [cmap.is_free(q) for q in Q]
            for k in np.flatnonzero(np.array(got) != np.array(expected)):
                # a continuous joint within an ulp of its seam (lower ≡ upper): the point is in the
                # first cell and in the last, and the compiled lookup may read either
                idx = list(cmap.cell_of(Q[k]))
                seam = [
                    j
                    for j in np.flatnonzero(cmap.wrap)
                    if abs(np.mod(Q[k][j] - cmap.lower[j] + 1e-12, 2 * np.pi)) < 1e-11
                ]
                assert compiled and seam, (Q[k], idx, got[k], expected[k])
                for j in seam:
                    idx[j] = cmap.shape[j] - 1 - idx[j]
                assert got[k] == bool(cmap.free[tuple(idx)])
                expected[k] = got[k]
            assert got == expected
            assert [cmap.is_free(q.tolist()) for q in Q] == expected
            assert [cmap.is_free(tuple(q)) for q in Q] == expected
            # the batch lookup puts an exact cell boundary in the lower cell (its scale is
            # shortened by 2^-50): both cells hold the boundary, so only off-boundary states compare
            assert cmap.is_free_batch(Q[:400]).tolist() == expected[:400]
            inside = [q for q in Q[:400] if np.all((q >= cmap.lower) & (q <= cmap.upper))]
            for q in inside:
                t = [
                    (Fraction(float(x)) - Fraction(float(lo))) * n / (Fraction(float(hi)) - Fraction(float(lo)))
                    for x, lo, hi, n in zip(q, cmap.lower, cmap.upper, cmap.shape)
                ]
                if all(abs(v - round(v)) > Fraction(1, 10**6) for v in t):  # clear of every boundary
                    assert cmap.is_free(q) == bool(cmap.free[tuple(int(v) for v in t)])


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_is_free_refuses_what_is_not_n_numbers(compiled):
    from cspace_planner import backend

    if compiled and backend.extension("gridcheck") is None:
        pytest.skip("the compiled extension is not built")
    cmap = CSpaceMap(np.ones((4, 4), bool), ["a", "b"], [0.0, 0.0], [1.0, 1.0])
    with backend.compiled(compiled, "gridcheck"):
        for bad in ([0.5], [0.5, 0.5, 0.5], (), np.zeros(3)):
            with pytest.raises(ValueError):
                cmap.is_free(bad)
        with pytest.raises(ValueError):
            cmap.is_free(["x", 0.5])
        assert cmap.is_free(np.array([[0.5, 0.5]]))  # one row of two values, as before
        assert cmap.is_free([np.float32(0.5), 1])
