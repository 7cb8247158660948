"""Checks of level trees (``engine.tree.LevelTree``) against the exact reference, for
tests/engine/test_tree.py: samples on the C-obstacle boundary (bisection between an exact-free
and an exact-colliding configuration), samples pressed against the faces of tree-free cells,
the level of the tree that refused each sample, and collision-only copies of the MotionBenchMaker
URDFs (their visual meshes are not in tests/data)."""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cspace_planner.collision.exact import ExactChecker

MBM = Path(__file__).resolve().parents[1] / "data" / "mbm"
BISECT_TOL = 1e-4  # rad (m for prismatic joints): the boundary pairs end this close


# -- the MotionBenchMaker robots ------------------------------------------------------------


def collision_only_urdf(urdf: Path, dest: Path) -> Path:
    """A copy of ``urdf`` in the folder ``dest`` without its ``<visual>`` elements, every mesh URI
    (``package://meshes/...`` or relative) replaced by the absolute path of the file next to
    ``urdf``. load_robot needs every visual mesh to exist; tests/data/mbm holds only the
    collision meshes. Asserts that every mesh the copy names exists."""
    tree = ET.parse(urdf)
    for link in tree.getroot().iter("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    for mesh in tree.getroot().iter("mesh"):
        uri = mesh.get("filename")
        rel = uri[len("package://") :] if uri.startswith("package://") else uri
        path = (urdf.parent / rel).resolve()
        assert path.is_file(), "%s: collision mesh %s is not in %s" % (urdf.name, uri, urdf.parent)
        mesh.set("filename", str(path))
    out = Path(dest) / urdf.name
    tree.write(out, encoding="unicode")
    return out


# -- samples ----------------------------------------------------------------------------------


def bisect_pairs(exact, q_free, q_col, tol=BISECT_TOL):
    """Bisect each segment from an exact-free ``q_free`` to an exact-colliding ``q_col`` (both
    (m, n)) until the ends are within ``tol`` on every joint: ``(free_end, colliding_end)``,
    each (m, n), on either side of a C-obstacle boundary."""
    lo, hi = np.array(q_free, dtype=float), np.array(q_col, dtype=float)
    if len(lo) == 0:
        return lo, hi
    steps = int(np.ceil(np.log2(max(np.abs(hi - lo).max(), tol) / tol)))
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        col = exact.in_collision_batch(mid)
        hi[col] = mid[col]
        lo[~col] = mid[~col]
    assert np.abs(hi - lo).max() <= tol
    return lo, hi


def local_pairs(chain, exact, anchors, rng, steps=(0.01, 0.03, 0.1, 0.3, 1.0)):
    """For exact-free ``anchors`` (m, n): ``(anchor, q)`` pairs with q exact-colliding, the nearest of
    a few points along a random direction from the anchor (at ``steps``, rad or m along the joint
    that moves most, clipped to the limits); anchors with no colliding point on their ray are left
    out."""
    if len(anchors) == 0:
        return anchors, anchors
    d = rng.normal(size=anchors.shape)
    d /= np.abs(d).max(axis=1, keepdims=True)
    cand = np.clip(anchors[:, None, :] + np.asarray(steps)[None, :, None] * d[:, None, :], chain.lower, chain.upper)
    col = exact.in_collision_batch(cand.reshape(-1, chain.n)).reshape(len(anchors), len(steps))
    has = col.any(axis=1)
    first = np.argmax(col, axis=1)
    return anchors[has], cand[np.flatnonzero(has), first[has]]


def boundary_samples(chain, exact, rng, m, *, anchors=None, q_free=None, q_col=None):
    """About ``m`` boundary pairs ``(free_end, colliding_end)`` (bisected to BISECT_TOL): half of
    them from random segments between ``q_free`` and ``q_col`` (exact-free and exact-colliding
    configurations, e.g. the classified uniform samples), half from short segments starting at
    ``anchors`` (configurations the tree calls free: the boundary next to its free cells)."""
    parts_free, parts_col = [], []
    n_global = m if anchors is None or len(anchors) == 0 else m // 2
    if q_free is not None and len(q_free) and len(q_col) and n_global:
        a = q_free[rng.integers(0, len(q_free), n_global)]
        b = q_col[rng.integers(0, len(q_col), n_global)]
        parts_free.append(a)
        parts_col.append(b)
    if anchors is not None and len(anchors):
        need = m - n_global
        got = 0
        for _ in range(20):  # rays that meet no obstacle are dropped: draw until enough
            a, b = local_pairs(chain, exact, anchors[rng.integers(0, len(anchors), need)], rng)
            parts_free.append(a[: need - got])
            parts_col.append(b[: need - got])
            got += len(parts_free[-1])
            if got >= need:
                break
    if not parts_free:
        return np.zeros((0, chain.n)), np.zeros((0, chain.n))
    return bisect_pairs(exact, np.vstack(parts_free), np.vstack(parts_col))


# -- which level refused ------------------------------------------------------------------


def refusing_levels(tree, cells) -> np.ndarray:
    """(m,) int — per cell, 0 when the tree calls it free (every level consulted said free), else
    the level that refused it (``LevelTree.refusing_level``: at the dense levels the first level
    the cell collides at, from the build's labels)."""
    out = np.zeros(len(cells), dtype=np.int64)
    for i, c in enumerate(np.asarray(cells, dtype=np.int64).tolist()):
        level = tree.refusing_level(c)
        out[i] = 0 if level is None else level
    return out


# -- certification ------------------------------------------------------------------------------


@dataclass
class Outcome:
    """What one certification run found (for the summary line and the assertions)."""

    name: str
    counts: dict = field(default_factory=dict)  # sample kind -> number
    tree_free: dict = field(default_factory=dict)  # sample kind -> fraction the tree calls free
    exact_free: dict = field(default_factory=dict)  # sample kind -> fraction exact-free
    refused: dict = field(default_factory=dict)  # level (0: free) -> samples
    by_kind: dict = field(default_factory=dict)  # sample kind -> {level (0: free) -> samples}
    reached: dict = field(default_factory=dict)  # level -> samples whose path consulted it
    missed: list = field(default_factory=list)  # (kind, q) tree-free and exact-colliding
    seconds: dict = field(default_factory=dict)

    def line(self) -> str:
        def levels(counts):
            return " ".join(("free:%d" if k == 0 else "L%d:%%d" % k) % v for k, v in sorted(counts.items()))

        kinds = ", ".join(
            "%s %d (tree %.3f / exact %.3f free; %s)"
            % (k, self.counts[k], self.tree_free[k], self.exact_free[k], levels(self.by_kind[k]))
            for k in self.counts
        )
        reach = " ".join("L%d:%d" % (k, v) for k, v in sorted(self.reached.items()))
        secs = " ".join("%s %.1fs" % kv for kv in self.seconds.items())
        return "%s: %s; all samples: %s; level consulted by %s; missed %d; %s" % (
            self.name,
            kinds,
            levels(self.refused),
            reach,
            len(self.missed),
            secs,
        )


class Colliding:
    """The exact reference: colliding for any of ``checkers`` (ExactChecker instances)."""

    def __init__(self, *checkers: ExactChecker):
        self.checkers = checkers

    def in_collision_batch(self, Q) -> np.ndarray:
        Q = np.asarray(Q, dtype=float)
        out = np.zeros(len(Q), dtype=bool)
        for c in self.checkers:
            todo = np.flatnonzero(~out)
            if len(todo):
                out[todo] = c.in_collision_batch(Q[todo])
        return out


def tight_cells(tree, exact, cells, count, rng, probes=16):
    """The ``count`` cells of ``cells`` nearest the C-obstacle: most exact collisions among
    ``probes`` configurations drawn in each cell's box grown by one cell width on every side
    (clipped to the limits)."""
    if len(cells) == 0:
        return cells
    lo = tree.lower + (cells - 1.0) * tree.cell_size
    P = lo[:, None, :] + rng.random((len(cells), probes, tree.ndim)) * 3.0 * tree.cell_size
    P = np.clip(P, tree.lower, tree.upper).reshape(-1, tree.ndim)
    hits = exact.in_collision_batch(P).reshape(len(cells), probes).sum(axis=1)
    return cells[np.argsort(-hits, kind="stable")[:count]]


def box_corners_and_more(tree, cells, rng, extra=16):
    """(m, n) configurations in the closed boxes of ``cells``: every corner of each box, and
    ``extra`` more per box with each coordinate on a face or uniform inside; and the cell of each."""
    n = tree.ndim
    corners = np.array(np.meshgrid(*([[0.0, 1.0]] * n), indexing="ij")).reshape(n, -1).T
    out, of = [], []
    for c in cells:
        u = rng.random((extra, n))
        face = rng.random((extra, n)) < 0.5
        u[face] = rng.integers(0, 2, int(face.sum()))
        lo = tree.lower + c * tree.cell_size
        out.append(np.minimum(lo + np.vstack([corners, u]) * tree.cell_size, tree.upper))
        of.append(np.repeat(c[None], len(corners) + extra, axis=0))
    return np.vstack(out), np.vstack(of)


def samples_in_free_cells(tree, cells, m, rng):
    """(m, n) configurations in the closed boxes of ``cells`` (tree-free cells), and the cell each
    was drawn in: half uniform inside, half with some coordinates on a face (0 or 1 of the cell, or
    within 1e-9 of it). A point on an upper face belongs to the next cell for ``is_free``; the
    claim is that it is free as part of the closed box of the free cell it was drawn in."""
    pick = cells[rng.integers(0, len(cells), size=m)]
    u = rng.random((m, tree.ndim))
    half = m // 2
    snap = rng.random((half, tree.ndim)) < 0.5
    u[:half][snap] = rng.choice([0.0, 1.0, 1e-9, 1 - 1e-9], size=int(snap.sum()))
    lo = tree.lower + pick * tree.cell_size
    return np.minimum(lo + u * tree.cell_size, tree.upper), pick


def certify(name, tree, chain, exact, rng, *, n_uniform, n_boundary, n_faces=0, n_tight=20, sampler=None):
    """Sample, classify and compare: ``n_uniform`` uniform samples, ``n_boundary`` boundary pairs
    (both ends; half of the pairs start from configurations the tree calls free), ``n_faces``
    samples in the closed boxes of the tree-free cells the uniform samples found (pressed against
    faces and corners), and every corner (and a few face points) of the ``n_tight`` of those cells,
    among ten times as many picked at random, nearest the C-obstacle (:func:`tight_cells`). Returns an
    :class:`Outcome`; its ``missed`` lists every sample the tree calls free (the faces and tight
    samples: whose cell it calls free) and ``exact`` calls colliding. ``sampler(m, rng)``, when
    given, draws the first kind of samples (labelled "drawn") instead of ``chain.sample``."""
    out = Outcome(name)
    t0 = time.perf_counter()
    Q = chain.sample(n_uniform, rng) if sampler is None else sampler(n_uniform, rng)
    col = exact.in_collision_batch(Q)
    free = tree.is_free_batch(Q)
    cells, inside = tree.cells_of(Q)
    assert inside.all()
    first = "uniform" if sampler is None else "drawn"
    kinds = [(first, Q, cells, free, col)]
    out.seconds[first] = time.perf_counter() - t0

    anchors = Q[free]
    free_cells = np.unique(cells[free], axis=0)
    if len(free_cells) and n_faces > 0:
        t0 = time.perf_counter()
        F, fcells = samples_in_free_cells(tree, free_cells, n_faces, rng)
        assert all(tree.cell_free(c) for c in free_cells)
        fcol = exact.in_collision_batch(F)
        kinds.append(("faces", F, fcells, np.ones(len(F), dtype=bool), fcol))
        anchors = np.vstack([anchors, F[~fcol]])
        out.seconds["faces"] = time.perf_counter() - t0

    if len(free_cells) and n_tight > 0:
        t0 = time.perf_counter()
        pool = free_cells[rng.permutation(len(free_cells))[: 10 * n_tight]]
        T, tcells = box_corners_and_more(tree, tight_cells(tree, exact, pool, n_tight, rng), rng)
        assert all(tree.cell_free(c) for c in np.unique(tcells, axis=0))
        kinds.append(("tight", T, tcells, np.ones(len(T), dtype=bool), exact.in_collision_batch(T)))
        out.seconds["tight"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    lo, hi = boundary_samples(chain, exact, rng, n_boundary, anchors=anchors, q_free=Q[~col], q_col=Q[col])
    B = np.vstack([lo, hi])
    bcol = np.concatenate([np.zeros(len(lo), bool), np.ones(len(hi), bool)])
    bfree = tree.is_free_batch(B)
    bcells, inside = tree.cells_of(B)
    assert inside.all()
    kinds.append(("boundary", B, bcells, bfree, bcol))
    out.seconds["boundary"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    for kind, X, c, tfree, xcol in kinds:
        out.counts[kind] = len(X)
        out.tree_free[kind] = float(tfree.mean()) if len(X) else 0.0
        out.exact_free[kind] = float((~xcol).mean()) if len(X) else 0.0
        out.missed.extend((kind, q) for q in X[tfree & xcol])
        levels = refusing_levels(tree, c)
        assert np.array_equal(levels == 0, tfree), "%s: the tree's path and is_free_batch disagree" % kind
        out.by_kind[kind] = {}
        for k, v in zip(*np.unique(levels, return_counts=True)):
            out.refused[int(k)] = out.refused.get(int(k), 0) + int(v)
            out.by_kind[kind][int(k)] = int(v)
        for k in range(1, tree.ndim + 1):  # level k consulted: free through level k - 1
            out.reached[k] = out.reached.get(k, 0) + int(((levels == 0) | (levels >= k)).sum())
    out.seconds["levels"] = time.perf_counter() - t0
    return out
