"""The map grid and file format: lookups against a direct reference, save/load, bad files."""

from __future__ import annotations

import numpy as np
import pytest

from cspace_planner import MapError
from cspace_planner.cmap import FORMAT_VERSION, MAGIC, CSpaceMap


def make_map(rng, shape=(16, 12, 10), wrap=(False, True, False)):
    free = rng.random(shape) > 0.4
    lower = np.array([-1.0, -np.pi, 0.0])[:len(shape)]
    upper = np.array([2.0, np.pi, 0.3])[:len(shape)]
    level = np.where(free, 0, rng.integers(1, 4, size=shape)).astype(np.uint8)
    meta = {"robot_digest": "r" * 64, "scene_digest": "s" * 64, "stats": {"levels": [{"time_s": 0.1}]}}
    return CSpaceMap(free, ["a", "b", "c"][:len(shape)], lower, upper, wrap=wrap[:len(shape)], level=level, meta=meta)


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
    import cspace_planner.planning as pl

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
    # labels computed once for the map, not once per call
    calls = []
    real = pl._components
    monkeypatch.setattr(pl, "_components", lambda m: calls.append(1) or real(m))
    first = pl.free_components(cmap)
    assert pl.free_components(cmap) is first and len(calls) == 1
    other = CSpaceMap(free, ["a", "b", "c"], [-1.0, -1.0, 0.0], [2.0, 1.0, 0.3])
    assert pl.free_components(other) is not first and len(calls) == 2  # another map: its own labels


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
        "other_version": MAGIC + (FORMAT_VERSION + 1).to_bytes(4, "little") + good[len(MAGIC) + 4:],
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
    import cspace_planner.cmap as mod

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(mod.os, "replace", boom)
    with pytest.raises(KeyboardInterrupt):
        make_map(np.random.default_rng(9)).save(path)
    assert path.read_bytes() == before  # the old file is intact
    assert [p.name for p in tmp_path.iterdir()] == ["m.cspace"]  # no temporary left behind
