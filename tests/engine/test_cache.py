"""The map cache: corrupt entries are rebuilt with one warning, stale write temporaries removed."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import stat
import struct
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest
from conftest import ROBOTS, SCENES

from cspace_planner import BuildError, load_robot, load_scene
from cspace_planner.engine.cache import STALE_TEMP_AGE, cached_map, remove_stale_temporaries
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.io.mapfile import MAGIC

RES = 24


@pytest.fixture(scope="module")
def robot():
    return load_robot(ROBOTS / "planar_2r.urdf"), load_scene(SCENES / "planar_maze.yaml")


def warnings_of(caplog):
    return [r for r in caplog.records if r.levelno >= logging.WARNING]


def entries(folder):
    return sorted(p.name for p in folder.iterdir())


def test_a_header_flipped_entry_is_rebuilt_with_one_warning(robot, tmp_path, caplog):
    chain, scene = robot
    first, reused, path = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    assert not reused and path.is_file()
    data = path.read_bytes()
    head_len = struct.unpack("<Q", data[len(MAGIC) + 4 : len(MAGIC) + 12])[0]
    text = data[len(MAGIC) + 12 : len(MAGIC) + 12 + head_len]
    pos = len(MAGIC) + 12 + text.index(b'"upper": [') + len(b'"upper": [')  # first digit of a limit
    assert data[pos : pos + 1].isdigit()
    flipped = data[:pos] + (b"1" if data[pos : pos + 1] != b"1" else b"2") + data[pos + 1 :]
    path.write_bytes(flipped)
    caplog.set_level(logging.WARNING)
    again, reused, path2 = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    warned = warnings_of(caplog)
    assert not reused and path2 == path and len(warned) == 1
    assert str(path) in warned[0].getMessage() and "rebuilding" in warned[0].getMessage()
    assert np.array_equal(again.free, first.free) and path.read_bytes() != flipped
    caplog.clear()
    third, reused, _ = cached_map(chain, scene, resolution=RES, folder=tmp_path)  # the rebuilt entry is good
    assert reused and not warnings_of(caplog) and np.array_equal(third.free, first.free)
    np.testing.assert_array_equal(third.upper, chain.upper)


def test_a_version_1_entry_is_rebuilt_with_one_warning(robot, tmp_path, caplog):
    chain, scene = robot
    first, _, path = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    # the same map in the layout of format 1 (no checksum over the header), at the entry's name
    bits = np.packbits(first.free.reshape(-1)).tobytes()
    labels = zlib.compress(first.level.tobytes())
    header = {
        "joint_names": list(first.joint_names),
        "lower": first.lower.tolist(),
        "upper": first.upper.tolist(),
        "shape": list(first.shape),
        "wrap": first.wrap.tolist(),
        "meta": json.loads(json.dumps({k: v for k, v in first.meta.items() if k != "file"})),
        "payload": {"bits": len(bits), "labels": len(labels), "sha256": hashlib.sha256(bits + labels).hexdigest()},
    }
    head = json.dumps(header, sort_keys=True).encode()
    path.write_bytes(MAGIC + struct.pack("<IQ", 1, len(head)) + head + bits + labels)
    caplog.set_level(logging.WARNING)
    again, reused, _ = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    warned = warnings_of(caplog)
    assert not reused and len(warned) == 1 and "older cspace-planner" in warned[0].getMessage()
    assert np.array_equal(again.free, first.free) and CSpaceMap.load(path).shape == first.shape


def age(path, seconds):
    t = time.time() - seconds
    os.utime(path, (t, t), follow_symlinks=False)


def test_stale_temporaries_of_the_cache_are_removed_fresh_ones_kept(robot, tmp_path):
    chain, scene = robot
    key = "0123456789abcdef" * 2
    stale = tmp_path / (".%s.cspace.1a2b3c4d.tmp" % key)
    stale_mkstemp = tmp_path / (".%s.cspace.k_9xq2ab.tmp" % key)  # the names of earlier versions
    fresh = tmp_path / (".%s.cspace.5e6f7a8b.tmp" % key)
    other = tmp_path / ".notes.tmp"  # not a cache temporary: never touched
    foreign = tmp_path / ".report.cspace.1a2b3c4d.tmp"  # not named by a cache key
    for p in (stale, stale_mkstemp, fresh, other, foreign):
        p.write_bytes(b"partial")
    for p in (stale, stale_mkstemp, other, foreign):
        age(p, STALE_TEMP_AGE + 60)
    age(fresh, STALE_TEMP_AGE - 60)  # a concurrent writer's, younger than the safe age
    link = tmp_path / (".%s.cspace.0000ffff.tmp" % key)  # a symlink is not removed (nor its target)
    link.symlink_to(other)
    age(link, STALE_TEMP_AGE + 60)
    _, _, path = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    assert entries(tmp_path) == sorted([fresh.name, other.name, foreign.name, link.name, path.name])
    assert remove_stale_temporaries(tmp_path) == [] and other.read_bytes() == b"partial"
    assert remove_stale_temporaries(tmp_path / "missing") == []


def test_the_temporary_of_a_killed_cache_write_is_cleaned(robot, tmp_path):
    """A process killed between writing its temporary and renaming it leaves the temporary;
    once it is older than the safe age the next cache use removes it."""
    chain, scene = robot
    code = """if True:
        import os, sys
        import numpy as np
        import cspace_planner.engine.cmap as cm
        cm.os.replace = lambda src, dst: os.kill(os.getpid(), 9)  # killed just before the rename
        m = cm.CSpaceMap(np.ones((8, 8), bool), ["a", "b"], [0, 0], [1, 1])
        m.save(os.path.join(sys.argv[1], "%s.cspace" % ("ab" * 16)))
    """
    run = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, timeout=120)
    assert run.returncode == -9, run.stderr
    (left,) = tmp_path.iterdir()
    assert left.name.startswith("." + "ab" * 16 + ".cspace.") and left.name.endswith(".tmp")
    _, _, path = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    assert left.exists()  # fresh: it could be a live write
    age(left, STALE_TEMP_AGE + 1)
    cached_map(chain, scene, resolution=RES, folder=tmp_path)
    assert entries(tmp_path) == [path.name]


def test_no_cleanup_without_the_cache(robot, tmp_path):
    chain, scene = robot
    stale = tmp_path / (".%s.cspace.1a2b3c4d.tmp" % ("f" * 32))
    stale.write_bytes(b"x")
    age(stale, STALE_TEMP_AGE * 2)
    _, _, path = cached_map(chain, scene, resolution=RES, folder=tmp_path, use_cache=False)
    assert path is None and stale.exists()


@pytest.mark.parametrize("margin", ["abc", float("nan"), None, -0.1, [0.1]])
def test_cached_map_checks_its_margin_before_the_key(margin, tmp_path):
    chain = load_robot(ROBOTS / "planar_2r.urdf")
    scene = load_scene(SCENES / "planar_maze.yaml")
    with pytest.raises(BuildError, match="margin must be a finite non-negative distance"):
        cached_map(chain, scene, margin=margin, resolution=16, folder=tmp_path)
    with pytest.raises(BuildError, match="self_collision must be True or False"):
        cached_map(chain, scene, self_collision="no", resolution=16, folder=tmp_path)
    assert list(tmp_path.iterdir()) == []


def reseal(path, change):
    """Rewrite the entry at ``path`` with ``change`` applied to its header and a correct SHA-256
    (the checksum is unkeyed: anyone who can write the file can recompute it)."""
    data = path.read_bytes()
    fixed = len(MAGIC) + 12
    head_len = struct.unpack("<Q", data[len(MAGIC) + 4 : fixed])[0]
    header = json.loads(data[fixed : fixed + head_len])
    change(header)
    head = json.dumps(header).encode()
    body = MAGIC + struct.pack("<IQ", 2, len(head)) + head + data[fixed + head_len : -32]
    path.write_bytes(body + hashlib.sha256(body).digest())


def test_an_entry_of_another_grid_shape_is_rebuilt_with_one_warning(robot, tmp_path, caplog):
    """An entry whose grid (and recorded resolution) is not the one the cache was asked for,
    under the right key, is rebuilt like a corrupt one."""
    chain, scene = robot
    first, _, path = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    assert first.shape == (RES, RES)

    def reshape(h):  # the same number of cells, so the same bits and labels
        h["shape"] = h["meta"]["resolution"] = h["meta"]["stats"]["resolution"] = [RES // 2, RES * 2]

    reseal(path, reshape)
    assert CSpaceMap.load(path).shape == (RES // 2, RES * 2)  # a consistent file in itself
    caplog.set_level(logging.WARNING)
    again, reused, _ = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    warned = warnings_of(caplog)
    assert not reused and again.shape == (RES, RES) and np.array_equal(again.free, first.free)
    assert len(warned) == 1 and "12 x 48 cells, the cache was asked for 24 x 24; rebuilding" in warned[0].getMessage()
    assert CSpaceMap.load(path).shape == (RES, RES)


@pytest.mark.parametrize(
    "kind", ["symlink to /dev/null", "symlink to a file elsewhere", "dangling symlink", "empty folder"]
)
def test_an_entry_that_is_not_a_regular_file_is_replaced_by_one(robot, tmp_path, caplog, kind):
    """Cache entries are the cache's own regular files: a symlink (or an empty folder) at an
    entry's path is removed and the entry written there as a regular file, with one warning;
    the link's target is left alone."""
    chain, scene = robot
    folder = tmp_path / "cache"
    first, _, path = cached_map(chain, scene, resolution=RES, folder=folder)
    path.unlink()
    elsewhere = tmp_path / "mine.txt"
    elsewhere.write_bytes(b"keep me")
    if kind == "empty folder":
        path.mkdir()
    else:
        path.symlink_to(
            {
                "symlink to /dev/null": "/dev/null",
                "symlink to a file elsewhere": str(elsewhere),
                "dangling symlink": str(tmp_path / "missing" / "x"),
            }[kind]
        )
    caplog.set_level(logging.WARNING)
    cmap, reused, out = cached_map(chain, scene, resolution=RES, folder=folder)
    warned = warnings_of(caplog)
    assert out == path and not reused and len(warned) == 1 and "not a regular file" in warned[0].getMessage()
    st = os.lstat(path)
    assert stat.S_ISREG(st.st_mode) and CSpaceMap.load(path).meta["cache_key"] == cmap.meta["cache_key"]
    assert np.array_equal(CSpaceMap.load(path).free, first.free)
    assert elsewhere.read_bytes() == b"keep me" and not (tmp_path / "missing").exists()
    caplog.clear()
    _, reused, _ = cached_map(chain, scene, resolution=RES, folder=folder)
    assert reused and not warnings_of(caplog)


def test_an_entry_path_that_cannot_be_cleared_is_skipped_with_a_warning(robot, tmp_path, caplog):
    chain, scene = robot
    _, _, path = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    path.unlink()
    path.mkdir()
    (path / "user-file").write_bytes(b"x")  # a folder with something in it is not removed
    caplog.set_level(logging.WARNING)
    cmap, reused, out = cached_map(chain, scene, resolution=RES, folder=tmp_path)
    assert out is None and not reused and cmap.shape == (RES, RES)
    assert any("cannot write the map cache" in r.getMessage() for r in warnings_of(caplog))
    assert (path / "user-file").read_bytes() == b"x"


def test_a_level_trees_self_collision_tables_are_kept_beside_the_entries(tmp_path):
    """cached_map of a level tree writes its self-collision tables to ``selftables/`` beside the
    entries; a new process (an empty registry) building the same robot in another scene reads
    them instead of computing them, and store_grown writes the rows its queries added."""
    from cspace_planner.engine import selftable
    from cspace_planner.engine.cache import TABLES_FOLDER, store_grown
    from cspace_planner.model.scene import Scene

    new_process = selftable.forget_tables
    new_process()
    chain = load_robot(ROBOTS / "arm6.urdf")
    res = (96, 48, 48, 32, 20, 40)  # fine enough that half the configurations are free at level 6
    first = cached_map(chain, Scene(), resolution=res, folder=tmp_path)
    folder = tmp_path / TABLES_FOLDER
    written = sorted(folder.iterdir())
    assert written and all(p.suffix == selftable.TABLE_SUFFIX for p in written)  # the dense levels' tables
    Q = np.random.default_rng(5).uniform(chain.lower, chain.upper, (100, 6))
    want = first.cmap.is_free_batch(Q)
    assert store_grown(first)
    rows = {p.name: len(np.load(p)["keys"]) for p in folder.iterdir()}
    assert len(rows) > len(written)  # the deeper levels' tables too
    new_process()
    again = cached_map(chain, Scene(), resolution=res, folder=tmp_path)
    assert again.reused
    assert np.array_equal(again.cmap.is_free_batch(Q), want) and 0.2 < want.mean() < 0.9
    tables = selftable.live_tables()
    # the deeper levels' tables read back (the dense levels come from the entry: their tables are not needed)
    assert tables and all(t.stored == rows[t.path.name] > 0 for t in tables)
    assert all(
        t.tests <= selftable.TABLE_SPOT_CHECKS * selftable.REFINE_TESTS * t.n_k for t in tables
    )  # read, not computed
    new_process()  # no table of this folder left for later tests
