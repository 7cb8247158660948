"""Certified attachment of a start or goal that lies outside the certified-free cells.

The map is conservative: a collision-free configuration close to an obstacle can
sit in a cell that is not certified free. Such an endpoint is joined to a nearby
certified-free cell by a straight motion certified with clearance bubbles: if the
exact clearance at q is δ, every q' with Σ_j |q'_j - q_j| R_j < δ is collision-free,
where R_j bounds how far any point of the robot can be from joint j's axis (1 for a
prismatic joint) — moving the joints one at a time, no point moves further than
that sum, and no gap of δ can close. The motion is walked bubble by bubble.

The candidate cells are the free cells near q, nearest first. A dense map's are read from its
grid at once (:func:`_dense_candidates`); a level tree's are visited nearest first and asked in
growing batches (:func:`_tree_candidates`), so only the rows near q are computed.
"""

from __future__ import annotations

import heapq
import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import islice

import numpy as np

from ..errors import PlanningError
from ..model.geometry import TWO_PI
from .ompl_adapter import finite_joint_values, is_lazy_map

log = logging.getLogger(__name__)

TREE_SCAN_CELLS = 1 << 16  # cells of a level tree's window visited at most, nearest first
_TREE_BATCH = (64, 4096)  # first and largest batch of cells a level tree is asked at once


def _margin(margin) -> float:
    try:
        m = math.nan if isinstance(margin, bool) else float(margin)
    except (TypeError, ValueError, OverflowError):
        m = math.nan
    if not (math.isfinite(m) and m >= 0.0):
        raise PlanningError("margin must be a finite distance >= 0 m, got %r" % (margin,))
    return m


def _levers(levers, names) -> np.ndarray:
    arr = finite_joint_values(levers, names, "joint levers")
    if np.any(arr < 0):
        raise PlanningError("joint levers must be >= 0, got %s" % arr.tolist())
    return arr


def segment_clear(exact, levers, q0, q1, *, margin=0.0, min_step=1e-6, max_checks=20000) -> bool:
    """True when the straight motion q0 → q1 is certified collision-free (with ``margin``)
    by clearance bubbles of the exact checker.

    q0, q1 : (n,) float, joint values of ``exact.chain``; levers : (n,) float >= 0 (joint_levers);
    a non-finite value or a wrong length is a PlanningError naming the joint."""
    names = tuple(exact.chain.joint_names)
    q0 = finite_joint_values(q0, names, "motion start")
    q1 = finite_joint_values(q1, names, "motion end")
    return _segment_clear(exact, _levers(levers, names), q0, q1, _margin(margin), min_step, max_checks)


def _segment_clear(exact, levers, q0, q1, margin, min_step, max_checks) -> bool:
    d = q1 - q0
    cost = float(np.dot(np.abs(d), levers))  # workspace motion bound of the whole segment
    if cost == 0.0:
        return exact.distance(q0) > margin
    t = 0.0
    for _ in range(max_checks):
        q = q0 + t * d
        gap = exact.distance(q) - margin
        if gap <= 0.0:
            return False
        step = 0.99 * gap / cost
        if step < min_step:
            return False
        if t + step >= 1.0:
            # the bubble at t covers the rest; check the end itself too
            return exact.distance(q1) > margin
        t += step
    return False


@dataclass
class Attachment:
    """An endpoint joined to a certified-free cell: ``q`` → ``to`` (a cell centre)."""

    q: np.ndarray
    to: np.ndarray
    cell: tuple


def attach(cmap, exact, levers, q, *, margin=0.0, window=10, tries=96) -> Attachment | None:
    """The nearest certified-free cell centre joined to ``q`` by a bubble-certified motion, or None.

    Candidates are the free cells within ``window`` cells of q's cell on every axis,
    nearest first in the workspace-motion metric Σ_j R_j |Δq_j|; the first ``tries`` of
    them are tried. On a level tree (a map that answers cell by cell) the window is visited
    nearest first, at most ``TREE_SCAN_CELLS`` cells of it. ``q`` must be finite
    (PlanningError naming the joint), of the map's joints, which must be the checker's.
    """
    names = tuple(cmap.joint_names)
    if tuple(exact.chain.joint_names) != names:
        raise PlanningError(
            "the exact checker's joints (%s) are not the map's (%s)"
            % (", ".join(exact.chain.joint_names), ", ".join(names))
        )
    q = finite_joint_values(q, names, "configuration to attach")
    levers = _levers(levers, names)
    margin = _margin(margin)
    for what, v, hi in (("window", window, 64), ("tries", tries, 10**6)):
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, np.integer))
            or not (what == "window" or v >= 1)
            or not 0 <= v <= hi
        ):
            raise PlanningError("attach: %s must be an integer in [%d, %d], got %r" % (what, what == "tries", hi, v))
    shape = np.asarray(cmap.shape)
    size = cmap.cell_size
    t = (q - cmap.lower) / size
    if cmap.wrap.any():
        t = np.where(cmap.wrap, np.mod(t, shape), t)
    base = np.clip(np.floor(t).astype(int), 0, shape - 1)
    find = _tree_candidates if is_lazy_map(cmap) else _dense_candidates
    for centre, cell in islice(find(cmap, q, levers, base, int(window)), int(tries)):
        if _segment_clear(exact, levers, q, centre, margin, 1e-6, 20000):
            return Attachment(q=q, to=centre, cell=cell)
    return None


def _centres(cmap, q, grid: np.ndarray) -> np.ndarray:
    """(m, n) float — the centres of the cells ``grid`` ((m, n) unwrapped indices: they may run
    past the seam of a continuous joint) in q's own unwrapped coordinates (on q's turn)."""
    centres = cmap.lower + (grid + 0.5) * cmap.cell_size
    if cmap.wrap.any():
        turns = np.floor((q - cmap.lower) / TWO_PI) * TWO_PI
        centres = centres + np.where(cmap.wrap, turns, 0.0)
    return centres


def _dense_candidates(cmap, q, levers, base, window) -> Iterator[tuple[np.ndarray, tuple]]:
    """``(centre, cell)`` of the free cells of a dense map within ``window`` cells of ``base`` on
    every axis, nearest first (Σ_j R_j |Δq_j|; equal costs in grid order): the centre
    (:func:`_centres`) and the wrapped index."""
    shape = np.asarray(cmap.shape)
    ranges = [np.arange(b - window, b + window + 1) for b in base]
    grid = np.array(np.meshgrid(*ranges, indexing="ij")).reshape(len(base), -1).T
    wrapped = np.where(cmap.wrap, np.mod(grid, shape), grid)
    ok = np.all((wrapped >= 0) & (wrapped < shape), axis=1)
    grid, wrapped = grid[ok], wrapped[ok]
    free = cmap.free[tuple(wrapped.T)]
    grid, wrapped = grid[free], wrapped[free]
    if len(grid) == 0:
        return
    centres = _centres(cmap, q, grid)
    cost = np.abs(centres - q) @ levers
    for i in np.argsort(cost, kind="stable"):
        yield centres[i], tuple(int(v) for v in wrapped[i])


def _tree_candidates(cmap, q, levers, base, window) -> Iterator[tuple[np.ndarray, tuple]]:
    """``(centre, cell)`` of the free cells of a level tree within ``window`` cells of ``base`` on
    every axis, nearest first in the metric of :func:`_dense_candidates` (equal costs in a
    fixed order), among the first ``TREE_SCAN_CELLS`` cells of the window in that order.

    The cost Σ_j R_j |Δq_j| is a sum of one term per axis, so the cells come in cost order from
    a best-first walk over the axes' offsets, each axis's sorted by its term (each cell reached
    once: from the cell one step back on its last axis stepped). They are asked in batches
    (``is_free_batch`` of their centres, which computes the rows a batch reaches together),
    the first small and each next one four times larger.
    """
    shape, wrap = np.asarray(cmap.shape), np.asarray(cmap.wrap, bool)
    n = len(base)
    ranges = [np.arange(b - window, b + window + 1) for b in base]
    axis_centres = _centres(cmap, q, np.array(ranges).T)  # (2 window + 1, n): every axis' centres
    costs, cells = [], []  # per axis: the terms in increasing order, and the unwrapped indices they go with
    for j in range(n):
        g, c = ranges[j], axis_centres[:, j]
        if not wrap[j]:
            keep = (g >= 0) & (g < shape[j])
            g, c = g[keep], c[keep]
        term = np.abs(c - q[j]) * levers[j]
        order = np.lexsort((g, term))
        costs.append(term[order].tolist())
        cells.append(g[order].tolist())

    def cost(idx):
        return sum(c[i] for c, i in zip(costs, idx))

    heap = [(cost((0,) * n), (0,) * n, 0)]
    batch, scanned = _TREE_BATCH[0], 0
    while heap and scanned < TREE_SCAN_CELLS:
        picked = []
        while heap and len(picked) < min(batch, TREE_SCAN_CELLS - scanned):
            _, idx, last = heapq.heappop(heap)
            picked.append([cells[j][i] for j, i in enumerate(idx)])
            for k in range(last, n):
                if idx[k] + 1 < len(costs[k]):
                    step = idx[:k] + (idx[k] + 1,) + idx[k + 1 :]
                    heapq.heappush(heap, (cost(step), step, k))
        scanned += len(picked)
        batch = min(4 * batch, _TREE_BATCH[1])
        grid = np.array(picked, dtype=np.int64).reshape(-1, n)
        wrapped = np.where(wrap, np.mod(grid, shape), grid)
        free = cmap.is_free_batch(cmap.cell_center(wrapped))  # a centre lies in its own cell
        for centre, w in zip(_centres(cmap, q, grid[free]), wrapped[free]):
            yield centre, tuple(int(v) for v in w)
