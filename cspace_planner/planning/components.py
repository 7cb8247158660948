"""Connectivity of a map's free cells: face-connected components, seams of continuous joints
joined, and the lifts of a goal reachable in the cover unrolled a few turns.

``plan`` uses them to answer "no certified path" before any planner runs, and to pick the
turns of the continuous joints a path may take. They need a dense grid (``cmap.free``); on a
level tree ``plan`` plans without them.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from typing import NamedTuple

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from ..errors import PlanningError
from .ompl_adapter import is_lazy_map, map_cached

MAX_COVER_TURNS = 3


class Seam(NamedTuple):
    """Where the components touch across the seam of one continuous joint."""

    axis: int  # the joint
    pairs: np.ndarray  # (p, 2) int: label pairs (the cell at index N-1, the cell at index 0) that touch


class CoverLifts(NamedTuple):
    """What :func:`cover_lifts` finds: the turns of the cover and the goal's reachable lifts."""

    turns: int  # K: the cover unrolls every continuous joint K turns each way (0: no lift found)
    lifts: list  # of winding vectors (n_wrap ints in -K..K), one per reachable lift of the goal


@dataclass
class Components:
    """Face-connected components of the free cells.

    labels : (N_1, ..., N_n) int32 — 0 for blocked cells, else the component of the
        grid cut open at the seams of the continuous joints (``ndimage.label``)
    count : int — number of those labels
    seams : list of :class:`Seam` — per continuous joint, the label pairs (at index N-1,
        at index 0) that touch across its seam
    merged : (count + 1,) int — the component of each label once seams are joined
    """

    labels: np.ndarray
    count: int
    seams: list[Seam]
    merged: np.ndarray


def free_components(cmap) -> Components:
    """Components of the free cells under face connectivity, seams of continuous joints joined.

    Two cells are neighbours when they share a face: a certified straight motion
    between them exists through that face. Motions through an edge or a corner need
    the surrounding cells too (the motion validator treats such ties conservatively),
    so face connectivity is the honest notion. Cached per map content.

    The labels need the whole grid: a level tree (a map that answers cell by cell,
    ``ompl_adapter.is_lazy_map``) has none, and is refused with a PlanningError.
    """
    if is_lazy_map(cmap):
        raise PlanningError(
            "connected components need the dense grid of free cells; a level tree computes its "
            "cells on demand and has none (plan() skips this check on a tree)"
        )
    return map_cached(cmap, "components", lambda: _components(cmap))


def _components(cmap) -> Components:
    free = np.asarray(cmap.free, dtype=bool)
    n = free.ndim
    labels, count = ndimage.label(free, structure=ndimage.generate_binary_structure(n, 1))
    labels = labels.astype(np.int32, copy=False)
    seams = []
    for k in np.flatnonzero(np.asarray(cmap.wrap, dtype=bool)):
        top = labels.take(free.shape[k] - 1, axis=k).reshape(-1)
        bottom = labels.take(0, axis=k).reshape(-1)
        both = (top > 0) & (bottom > 0)
        pairs = np.unique(np.stack([top[both], bottom[both]], axis=1), axis=0) if both.any() else np.zeros((0, 2), int)
        seams.append(Seam(int(k), pairs))
    merged = np.arange(count + 1)
    if seams and any(len(p) for _, p in seams):
        allp = np.vstack([p for _, p in seams])
        g = sparse.coo_matrix((np.ones(len(allp)), (allp[:, 0], allp[:, 1])), shape=(count + 1, count + 1))
        _, merged = csgraph.connected_components(g, directed=False)
    return Components(labels, int(count), seams, np.asarray(merged))


def cover_lifts(comp: Components, ls: int, lg: int, n_wrap: int) -> CoverLifts:
    """The smallest K <= MAX_COVER_TURNS for which the goal's component ``lg`` has lifts
    (winding vectors) reachable from the start's ``ls`` in the cover unrolled K turns each
    way, and those lifts; ``(0, [])`` when there are none."""
    relevant = np.unique(np.concatenate([[ls, lg]] + [p.reshape(-1) for _, p in comp.seams]))
    index = {int(v): i for i, v in enumerate(relevant.tolist())}
    L = len(relevant)
    for K in range(1, MAX_COVER_TURNS + 1):
        copies = list(product(range(-K, K + 1), repeat=n_wrap))
        cid = {w: i for i, w in enumerate(copies)}
        src, dst = [], []
        for j, (_, pairs) in enumerate(comp.seams):
            if not len(pairs):
                continue
            a = np.array([index[int(v)] for v in pairs[:, 0]])
            b = np.array([index[int(v)] for v in pairs[:, 1]])
            for w in copies:
                if w[j] == K:
                    continue
                up = w[:j] + (w[j] + 1,) + w[j + 1 :]
                src.append(a + L * cid[w])
                dst.append(b + L * cid[up])
        src = np.concatenate(src) if src else np.zeros(0, dtype=np.int64)
        dst = np.concatenate(dst) if dst else np.zeros(0, dtype=np.int64)
        g = sparse.coo_matrix((np.ones(len(src)), (src, dst)), shape=(L * len(copies),) * 2)
        _, cc = csgraph.connected_components(g, directed=False)
        root = cc[index[ls] + L * cid[(0,) * n_wrap]]
        lifts = [w for w in copies if cc[index[lg] + L * cid[w]] == root]
        if lifts:
            return CoverLifts(K, lifts)
    return CoverLifts(0, [])
