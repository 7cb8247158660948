"""The map cache: built maps kept under the user cache folder, keyed by content.

The key is a hash of everything the map depends on: the robot model (DH chain and
every body's geometry, meshes included), the scene's obstacles, the build options
(resolution, margin, self-collision rules) and the engine and file-format
versions. A stale or corrupt entry is rebuilt, never used; writes are atomic, and the
temporary files of writes that never finished (a killed process) are removed once they
are older than ``STALE_TEMP_AGE``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import stat
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import BuildError, MapError
from ..io.atomic import TEMP_SUFFIX
from ..io.mapfile import FORMAT_VERSION, TREE_FORMAT_VERSION
from .cmap import CSpaceMap
from .selftable import TABLE_SUFFIX, save_tables

log = logging.getLogger(__name__)

STALE_TEMP_AGE = 3600.0  # s: a live write renews its temporary's mtime within seconds
_ENTRY_TEMP = re.compile(r"\.[0-9a-f]{32}\.cspace\.\w+%s\Z" % re.escape(TEMP_SUFFIX))
_TABLE_TEMP = re.compile(r"\.[0-9a-f]{32}%s\.\w+%s\Z" % (re.escape(TABLE_SUFFIX), re.escape(TEMP_SUFFIX)))


TABLES_FOLDER = "selftables"  # beside the entries: the level trees' self-collision tables, shared by every scene


def cache_dir() -> Path:
    """``$XDG_CACHE_HOME/cspace-planner``, default ``~/.cache/cspace-planner``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base).expanduser() / "cspace-planner"


def remove_stale_temporaries(folder, *, max_age: float = STALE_TEMP_AGE, pattern=_ENTRY_TEMP) -> list[Path]:
    """Remove the temporaries of cache writes that never finished (``.KEY.cspace.XXXX.tmp``, or
    what ``pattern`` matches, left by a process killed while writing) from ``folder``; returns
    the removed paths.

    Only regular files named like a cache entry's temporary that were last modified more
    than ``max_age`` seconds ago are removed: a concurrent writer's live temporary is younger
    (it is written in one go right after it is created, then renamed). Errors (a file already gone, a read-only
    folder) are ignored: the cache works without the cleanup.
    """
    removed = []
    now = time.time()
    try:
        names = os.listdir(folder)
    except OSError:
        return removed
    for name in names:
        if not pattern.match(name):
            continue
        path = Path(folder) / name
        try:
            st = path.lstat()
            if stat.S_ISREG(st.st_mode) and now - st.st_mtime > max_age:
                path.unlink()
                removed.append(path)
        except OSError:
            continue
    if removed:
        log.info("removed %d stale temporary file(s) from the map cache %s", len(removed), folder)
    return removed


def _is_entry_file(path) -> bool:
    """True when ``path`` is a regular file itself (not a symlink, not a device or folder)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _make_room(path) -> None:
    """Remove whatever is at ``path`` unless it is a regular file, so that the entry is written
    as a regular file of the cache's own: cache entries are the cache's files, and a symlink
    there (to /dev/null, to a file elsewhere) or a FIFO would swallow the map or write it
    outside the cache. An empty folder is removed too; a folder with files in it is an
    OSError (the entry is then not written, with a warning)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if stat.S_ISREG(st.st_mode):
        return
    log.warning("%s: the cache entry is not a regular file; replacing it", path)
    if stat.S_ISDIR(st.st_mode):
        os.rmdir(path)
    else:
        os.unlink(path)


def build_key(chain, scene, *, resolution, margin, self_collision, rules_digest, options=None, dense=None) -> str:
    """Content hash naming the map these inputs build (``options``: EngineOptions, None = defaults;
    ``dense``: the dense levels of a level tree, None for a dense map)."""
    from .build import ENGINE_VERSION, TREE_METHOD
    from .options import EngineOptions

    tree = {}
    if dense is not None:
        tree = {"kind": "level_tree", "dense_levels": int(dense), "format": TREE_FORMAT_VERSION, "method": TREE_METHOD}
    spec = {
        "robot": chain.digest(),
        "scene": scene.digest(),
        "resolution": [int(r) for r in resolution],
        "margin": float(margin),
        "self_collision": bool(self_collision),
        "rules": rules_digest,
        "engine": ENGINE_VERSION,
        "format": FORMAT_VERSION,
        "options": (options or EngineOptions()).map_settings(),
        **tree,
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


class CachedMap(NamedTuple):
    """What :func:`cached_map` returns."""

    cmap: CSpaceMap
    reused: bool  # True: read from the cache; False: built now
    path: Path | None  # the cache file (None when the map was not cached)


def cached_map(
    chain,
    scene,
    *,
    resolution=64,
    margin=0.0,
    self_collision=True,
    allowed_pairs=(),
    srdf=None,
    use_cache=True,
    progress=None,
    folder=None,
    options=None,
) -> CachedMap:
    """The map of these inputs: from the cache when a valid entry exists, else built (and cached).
    ``resolution`` as build_cspace takes it ("auto" too); ``options``: the engine's EngineOptions
    (None: the defaults, or the auto map's); they are part of the cache key.

    Returns a :class:`CachedMap` ``(cmap, reused, path)``; ``path`` is the cache file (None with
    ``use_cache=False``, or when the cache cannot be written).
    """
    from ..collision.selfcollision import SelfCollisionRules
    from .auto import resolve
    from .build import DEFAULT_DENSE_LEVELS, MAX_JOINTS, build_cspace, margin_of, resolution_of

    dense = min(chain.n, DEFAULT_DENSE_LEVELS) if chain.n > MAX_JOINTS else None  # a level tree
    resolution, options = resolve(chain, resolution, options, dense=dense)
    res = resolution_of(chain, resolution)
    margin = margin_of(margin)  # checked before it enters the key
    if not isinstance(self_collision, (bool, np.bool_)):
        raise BuildError("self_collision must be True or False, got %r" % (self_collision,))
    self_collision = bool(self_collision)
    rules = SelfCollisionRules(chain, allowed_pairs=allowed_pairs, srdf=srdf) if self_collision else None
    key = build_key(
        chain,
        scene,
        resolution=res,
        margin=margin,
        self_collision=self_collision,
        rules_digest=rules.digest() if rules is not None else None,
        options=options,
        dense=dense,
    )
    path = Path(folder or cache_dir()) / ("%s.cspace" % key[:32])
    tables = path.parent / TABLES_FOLDER if use_cache and dense is not None else None
    if tables is not None and os.path.lexists(tables) and not tables.is_dir():
        log.warning("%s is not a folder: the self-collision tables are not kept across scenes", tables)
        tables = None
    if use_cache:
        remove_stale_temporaries(path.parent)
        if tables is not None:
            remove_stale_temporaries(tables, pattern=_TABLE_TEMP)
    if use_cache and _is_entry_file(path):
        try:
            cmap = _load_entry(path, chain, scene, tables)
            if cmap.meta.get("cache_key") != key:
                log.warning("%s: cache entry does not match its key; rebuilding", path)
            elif list(cmap.shape) != [int(r) for r in res]:
                log.warning(
                    "%s: cache entry has a grid of %s cells, the cache was asked for %s; rebuilding",
                    path,
                    " x ".join(map(str, cmap.shape)),
                    " x ".join(str(int(r)) for r in res),
                )
            else:
                return CachedMap(cmap, True, path)
        except MapError as exc:
            log.warning("%s; rebuilding", exc)
    cmap = build_cspace(
        chain,
        scene,
        resolution=res,
        margin=margin,
        self_collision=self_collision,
        allowed_pairs=allowed_pairs,
        srdf=srdf,
        progress=progress,
        options=options,
        tree=dense is not None,
        table_cache=tables,
    )
    cmap.meta["cache_key"] = key
    if not use_cache:
        return CachedMap(cmap, False, None)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _make_room(path)
        cmap.save(path)
    except OSError as exc:  # a read-only cache is not an error: the map is still good
        log.warning("cannot write the map cache %s: %s", path, exc)
        return CachedMap(cmap, False, None)
    if tables is not None:
        save_tables()  # the dense levels' tables, for the next scene of this robot
    return CachedMap(cmap, False, path)


def _load_entry(path, chain, scene, tables):
    """A cache entry read back: a dense map (``tables`` None), or a level tree for this chain
    and scene whose self-collision tables' files are in the folder ``tables``."""
    if tables is not None:
        from .treefile import load_tree

        return load_tree(path, chain=chain, scene=scene, table_cache=tables)
    return CSpaceMap.load(path, chain=chain, scene=scene)


def store_grown(cached: CachedMap) -> bool:
    """Write a cached level tree back after use, when it holds rows its cache file lacks: the
    file's own rows (another process may have grown it meanwhile) are merged in first, and
    the file is replaced atomically, so a concurrent reader or writer never sees a mixture
    (of two writers, the later one's rows win; the other's are computed again when needed).
    Returns True when the file was written; a cache that cannot be read or written is logged
    and left as it is. Dense maps never change: nothing to do."""
    from .tree import LevelTree
    from .treefile import load_tree

    tree, path = cached.cmap, cached.path
    if not isinstance(tree, LevelTree) or path is None:
        return False
    save_tables()  # the rows of its self-collision tables, for the next scene of this robot
    if tree.row_count() == tree.saved_rows:
        return False
    try:
        if _is_entry_file(path):
            try:
                other = load_tree(path, chain=tree.chain, scene=tree.scene, memory_limit=0)
                for k in range(tree.dense + 1, tree.ndim + 1):
                    mine = tree.rows(k)
                    for prefix, row in other.rows(k).items():
                        if prefix not in mine and tree.memory + tree.row_bytes(k) <= tree.memory_limit:
                            tree.adopt(k, prefix, row)
            except MapError as exc:
                log.warning("%s; replacing it", exc)
        _make_room(path)
        tree.save(path)
    except OSError as exc:
        log.warning("cannot write the map cache %s: %s", path, exc)
        return False
    return True
