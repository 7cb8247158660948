"""Reading level-tree files back (format version 4, ``io.mapfile.tree_bytes``), and
``load_map``, which reads either kind of map file.

A tree file holds the dense levels and the rows computed so far; the rows a loaded tree has
not got are computed on demand, which needs the robot and the scene it was built for. So a
tree is loaded with its chain and scene: their content hashes must be the file's, and the
settings it records (resolution, margin, self-collision rules, engine options, dense levels)
rebuild the same deeper levels — bins, profiles, spectra — that computed the stored rows.
Before the stored rows are used, every row is checked against the level before (its prefix
cell must be free there), and a few rows per level, chosen by the file's content, are
recomputed and must match bit for bit: a file from another engine version,
or edited and resealed, is refused.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..errors import BuildError, CSpaceError, MapError
from ..io.mapfile import TREE_FORMAT_VERSION, file_version, read_tree_file
from .build import ENGINE_VERSION, MAX_JOINTS, TREE_METHOD, build_settings, make_tree
from .cmap import CSpaceMap, check_digests, check_grid, memory_budget
from .options import EngineOptions
from .tree import LevelTree

SPOT_CHECKS = 3  # rows per level recomputed when a tree file is loaded


def load_map(path: str | os.PathLike, *, chain=None, scene=None) -> CSpaceMap | LevelTree:
    """Read a map file of either kind: a dense map (``CSpaceMap.load``; ``chain`` and ``scene``
    optional, checked when given) or a level tree (:func:`load_tree`; ``chain`` and ``scene``
    required). MapError names the file."""
    if file_version(path) == TREE_FORMAT_VERSION:
        if chain is None or scene is None:
            raise MapError(
                "%s: a level-tree map computes its missing rows from the robot and the scene it was built "
                "for; load it with both (chain=..., scene=...)" % path
            )
        return load_tree(path, chain=chain, scene=scene)
    return CSpaceMap.load(path, chain=chain, scene=scene)


class TreeHeader:
    """A level-tree file's grid and build record, read and checked without the chain and scene
    (what the command line matches them against before it loads the rows, ``load_tree``)."""

    def __init__(self, path, header, grid):
        self.path = Path(path)
        self.joint_names, self.lower, self.upper, self.wrap, self.meta = grid
        self.shape = tuple(int(v) for v in header["shape"])
        self.dense = header.get("dense_levels")
        self.header = header

    def check_matches(self, *, chain=None, scene=None, where: str = "map") -> None:
        """As ``CSpaceMap.check_matches``: MapError unless built for this chain and scene."""
        check_digests(self.meta, self.joint_names, chain, scene, where)


def read_tree_header(path: str | os.PathLike) -> TreeHeader:
    """The :class:`TreeHeader` of the level-tree file at ``path`` (the file read whole and its
    checksum checked, as :func:`load_tree` does); MapError names the file."""
    header, _, _ = read_tree_file(Path(path), memory_budget())
    return TreeHeader(path, header, _grid(header, str(path)))


def _grid(header, where):
    grid = check_grid(
        header["joint_names"], header["lower"], header["upper"], header["shape"], header["wrap"],
        header.get("meta", {}), where=where, stored=False,
    )  # fmt: skip
    n = len(header["shape"])
    dense = header.get("dense_levels")
    if isinstance(dense, bool) or not isinstance(dense, int) or not 1 <= dense <= min(n, MAX_JOINTS):
        raise MapError("%s: corrupted tree header: dense_levels = %.40r" % (where, dense))
    return grid


def load_tree(path: str | os.PathLike, *, chain, scene, memory_limit: int | None = None, table_cache=None) -> LevelTree:
    """Read a tree written by ``LevelTree.save``, for the chain and scene it was built for
    (``table_cache``: the folder of its self-collision tables' files, as ``build_tree`` takes it).

    Raises
    ------
    MapError
        Naming the file: unreadable, not a regular file, larger than the memory budget, not a
        tree file, truncated, padded or corrupted (checksum), header values that do not make
        a valid grid or row table, built for another robot, joints or scene, by another
        engine version or with settings this engine cannot rebuild, or stored rows that
        disagree with their parents or with the rows recomputed from the inputs.
    """
    path = Path(path)
    where = str(path)
    header, body, start = read_tree_file(path, memory_budget())
    grid = _grid(header, where)
    meta, shape, dense = grid.meta, tuple(header["shape"]), header["dense_levels"]
    check_digests(meta, grid.joint_names, chain, scene, where)
    stats = meta.get("stats", {})
    if stats.get("engine_version") != ENGINE_VERSION:
        raise MapError(
            "%s: written by engine version %s, this is %s; rebuild the tree"
            % (where, stats.get("engine_version"), ENGINE_VERSION)
        )
    if stats.get("tree_method") != TREE_METHOD:
        raise MapError(
            "%s: its rows were computed by tree method %s, this is %s; rebuild the tree"
            % (where, stats.get("tree_method"), TREE_METHOD)
        )
    settings = _settings(chain, scene, meta, shape, dense, where, table_cache)
    limit = memory_budget() // 4 if memory_limit is None else memory_limit
    dense_free, levels = _payload(header, body, start, shape, dense, where)
    tree = make_tree(chain, scene, settings, dense_free, meta, limit)
    tree.meta["file"] = where
    for k, keys, rows in levels:
        _adopt_level(tree, k, keys, rows, where)
    _spot_check(tree, levels, bytes(body[-32:]) if len(body) >= 32 else bytes(body), where)
    tree.saved_rows = tree.row_count()
    return tree


def _settings(chain, scene, meta, shape, dense, where, tables=None):
    """The build settings the file records, checked by ``build.build_settings`` and against the
    recorded self-collision rules."""
    stats = meta.get("stats", {})
    try:
        options = EngineOptions(**stats.get("options", {}))
        settings = build_settings(
            chain, scene, list(shape), meta.get("margin", 0.0), bool(meta.get("self_collision", True)),
            [tuple(p) for p in meta.get("allowed_pairs", [])], None, None, options, dense, tables,
        )  # fmt: skip
    except (BuildError, TypeError, CSpaceError) as exc:
        raise MapError("%s: the tree's recorded settings cannot be rebuilt: %s" % (where, exc)) from None
    got = settings.rules.digest() if settings.rules is not None else None
    if got != meta.get("rules_digest"):
        raise MapError("%s: built with other self-collision rules; rebuild the tree" % where)
    return settings


def _payload(header, body, start, shape, dense, where):
    """The dense bits and, per deeper level, its (keys (m, k - 1) int, rows (m, N_k)
    bool), after checking every size the header gives against the grid and the file."""
    pay = header.get("payload")
    n = len(shape)
    if not isinstance(pay, dict) or not isinstance(pay.get("levels"), list):
        raise MapError("%s: corrupted tree header: payload = %.80r" % (where, pay))
    cells = math.prod(shape[:dense])
    if pay.get("dense_bits") != (cells + 7) // 8:
        raise MapError("%s: corrupted tree header (dense bits for %d cells)" % (where, cells))
    entries = pay["levels"]
    if [e.get("level") if isinstance(e, dict) else None for e in entries] != list(range(dense + 1, n + 1)):
        raise MapError("%s: corrupted tree header: levels %.80r" % (where, entries))
    data = body[start:]
    offset = (cells + 7) // 8
    if len(data) < offset:
        raise MapError("%s: truncated tree file" % where)
    dense_free = np.unpackbits(np.frombuffer(data, np.uint8, count=offset), count=cells).astype(bool)
    levels = []
    for e in entries:
        k, m = e["level"], e.get("rows")
        per = (shape[k - 1] + 7) // 8
        if isinstance(m, bool) or not isinstance(m, int) or m < 0 or e.get("keys") != m * (k - 1) * 4:
            raise MapError("%s: corrupted tree header: level %d = %.80r" % (where, k, e))
        if e.get("bits") != m * per or offset + e["keys"] + e["bits"] > len(data):
            raise MapError("%s: corrupted tree header: level %d = %.80r" % (where, k, e))
        keys = np.frombuffer(data, "<i4", count=m * (k - 1), offset=offset).reshape(m, k - 1).astype(np.int64)
        offset += e["keys"]
        raw = np.frombuffer(data, np.uint8, count=m * per, offset=offset).reshape(m, per)
        offset += e["bits"]
        rows = np.unpackbits(raw, axis=1, count=shape[k - 1]).astype(bool)
        if m and (keys.min() < 0 or np.any(keys >= np.asarray(shape[: k - 1]))):
            raise MapError("%s: corrupted tree file: level %d has a row outside the grid" % (where, k))
        if len({tuple(r) for r in keys.tolist()}) != m:
            raise MapError("%s: corrupted tree file: level %d lists a row twice" % (where, k))
        levels.append((k, keys, rows.reshape(m, shape[k - 1])))
    if offset != len(data):
        raise MapError("%s: corrupted tree file (%d bytes after the last level)" % (where, len(data) - offset))
    return dense_free.reshape(shape[:dense]), levels


def _adopt_level(tree: LevelTree, k, keys, rows, where) -> None:
    """Keep a level's stored rows after checking that each one's prefix is free through the
    level before (a row of a colliding prefix is not one the tree computes)."""
    for key, row in zip(keys.tolist(), rows):
        prefix = tuple(key)
        if not tree.prefix_free(k - 1, prefix):
            raise MapError(
                "%s: corrupted tree file: level %d row %s lies under a prefix cell that collides" % (where, k, prefix)
            )
        tree.adopt(k, prefix, row)


def _spot_check(tree: LevelTree, levels, seed_bytes: bytes, where) -> None:
    """Recompute SPOT_CHECKS stored rows per level (chosen by the file's last bytes) and
    compare them bit for bit."""
    rng = np.random.default_rng(int.from_bytes(seed_bytes[:8].ljust(8, b"\0"), "little"))
    for k, keys, rows in levels:
        if not len(keys):
            continue
        for i in rng.choice(len(keys), size=min(SPOT_CHECKS, len(keys)), replace=False):
            prefix = tuple(keys[i].tolist())
            again = tree.recompute(k, prefix)
            if not np.array_equal(again, rows[i]):
                raise MapError(
                    "%s: the stored row of level %d under %s differs from the row this engine computes for "
                    "the same inputs (an edited file, or another engine); rebuild the tree" % (where, k, prefix)
                )
