"""Certified attachment of a start or goal that lies outside the certified-free cells.

The map is conservative: a collision-free configuration close to an obstacle can
sit in a cell that is not certified free. Such an endpoint is joined to a nearby
certified-free cell by a straight motion certified with clearance bubbles, one per body
pair: if the exact distance of body b from the world (or from an earlier body c) at q is
δ, it stays positive for every q' with Σ_j |q'_j - q_j| R[j, b] < δ, the sum over the joints
that move b against the world (or against c: joints c+1 … b, those before move both
rigidly), where R[j, b] bounds how far body b can be from joint j's axis (1 for a prismatic
joint; ``kinematics.body_levers``) — moving the joints one at a time, no point of b moves
further than that sum relative to the other side, and no gap of δ can close. The motion is
walked bubble by bubble, each step as long as every pair allows. A pair that sits close by
design (a gripper's part beside its wrist) limits only the joints between the two, not the
whole arm's motion.

The candidate cells are the free cells near q, nearest first. A dense map's are read from its
grid at once (:func:`_dense_candidates`); a level tree's are visited nearest first and asked one
at a time as they are tried (:func:`_tree_candidates`), so only the rows of the cells visited
before a candidate connects are computed.

A deadline (a ``time.perf_counter()`` value) bounds the search: it is read before each cell is
asked and before each bubble, so the search ends past it by at most one cell's missing rows (one
per deeper level of a tree) or one exact distance.
"""

from __future__ import annotations

import heapq
import logging
import math
import time
import weakref
from collections.abc import Iterator
from dataclasses import dataclass
from itertools import islice

import numpy as np

from ..errors import PlanningError
from ..model.geometry import TWO_PI
from ..model.kinematics import body_levers
from .ompl_adapter import cell_is_free, finite_joint_values, is_lazy_map

log = logging.getLogger(__name__)

TREE_SCAN_CELLS = 1 << 16  # cells of a level tree's window visited at most, nearest first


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


def segment_clear(
    exact, levers, q0, q1, *, margin=0.0, min_step=1e-6, max_checks=20000, deadline: float | None = None
) -> bool:
    """True when the straight motion q0 → q1 is certified collision-free (with ``margin``)
    by clearance bubbles of the exact checker's body pairs (``ExactChecker.body_gaps``).

    q0, q1 : (n,) float, joint values of ``exact.chain``; levers : (n,) float >= 0 (joint_levers),
    a cap on every body's lever R[j, b] (``body_levers``);
    a non-finite value or a wrong length is a PlanningError naming the joint. ``deadline``: a
    ``time.perf_counter()`` value; past it no further bubble is checked and the motion is not
    certified (False)."""
    names = tuple(exact.chain.joint_names)
    q0 = finite_joint_values(q0, names, "motion start")
    q1 = finite_joint_values(q1, names, "motion end")
    return _segment_clear(exact, _levers(levers, names), q0, q1, _margin(margin), min_step, max_checks, deadline)


def _segment_clear(exact, levers, q0, q1, margin, min_step, max_checks, deadline=None) -> bool:
    if deadline is not None and time.perf_counter() >= deadline:
        return False
    d = q1 - q0
    rates = _rates(exact, levers) @ np.abs(d)  # (E,) how fast each body pair can close, m per unit of t
    gaps = exact.body_gaps(q0, _caps(rates, 1.0, margin)) - margin
    if np.all(rates == 0.0):
        return bool(np.all(gaps > 0.0))
    t = 0.0
    clock = time.perf_counter
    for _ in range(max_checks):
        if np.any(gaps <= 0.0):
            return False
        moving = rates > 0.0
        step = 0.99 * float(np.min(gaps[moving] / rates[moving]))
        if step < min_step:
            return False
        if t + step >= 1.0:
            # the bubble at t covers the rest; check the end itself too
            end = exact.body_gaps(q1, _caps(rates, 0.0, margin)) - margin
            return bool(np.all(end > 0.0))
        t += step
        if deadline is not None and clock() >= deadline:
            return False
        gaps = exact.body_gaps(q0 + t * d, _caps(rates, 1.0 - t, margin)) - margin
    return False


def _caps(rates, rest, margin) -> np.ndarray:
    """Distances past which a body pair cannot bind the bubble walk over the ``rest`` of the
    segment: it closes by at most ``rates * rest``; twice that is measured, so a pair that is
    not measured further still allows a step of half the rest."""
    return margin + 2.0 * rates * rest + 1e-9


_RATES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _rates(exact, levers) -> np.ndarray:
    """(E, n) float — row e bounds how far body pair ``exact.gap_pairs[e]`` = (b, c) can close
    per unit of each joint's motion: R[j, b] (``body_levers``, capped by ``levers[j]``) for the
    joints c <= j < b (0-based) that move body b against body c, or against the world (c = 0)."""
    key = levers.tobytes()
    held = _RATES.get(exact)
    if held is None or held[0] != key:
        pairs = exact.gap_pairs
        R = np.minimum(body_levers(exact.chain), levers[:, None])
        j = np.arange(exact.chain.n)
        rows = np.zeros((len(pairs), exact.chain.n))
        for e, (b, c) in enumerate(pairs.tolist()):
            sel = (j >= c) & (j < b)
            rows[e, sel] = R[sel, b]
        held = _RATES[exact] = (key, rows)
    return held[1]


@dataclass
class Attachment:
    """An endpoint joined to a certified-free cell: ``q`` → ``to`` (a cell centre)."""

    q: np.ndarray
    to: np.ndarray
    cell: tuple


def attach(
    cmap, exact, levers, q, *, margin=0.0, window=10, tries=96, deadline: float | None = None
) -> Attachment | None:
    """The nearest certified-free cell centre joined to ``q`` by a bubble-certified motion, or None.

    Candidates are the free cells within ``window`` cells of q's cell on every axis,
    nearest first in the workspace-motion metric Σ_j R_j |Δq_j|; the first ``tries`` of
    them are tried. On a level tree (a map that answers cell by cell) the window is visited
    nearest first, at most ``TREE_SCAN_CELLS`` cells of it, each cell asked when the search
    reaches it. ``q`` must be finite (PlanningError naming the joint), of the map's joints,
    which must be the checker's.

    ``deadline`` (a ``time.perf_counter()`` value, optional) stops the search: past it no
    further cell is asked and no further bubble checked, and the result is None, as when no
    candidate connects; a caller tells the two apart by the clock (a search that ran out of
    candidates returns before the deadline). It ends past the deadline by at most one cell's
    missing rows (one per deeper level of a tree) or one exact distance.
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
    if is_lazy_map(cmap):
        found = _tree_candidates(cmap, q, levers, base, int(window), deadline)
    else:
        found = _dense_candidates(cmap, q, levers, base, int(window))
    for centre, cell in islice(found, int(tries)):
        if _segment_clear(exact, levers, q, centre, margin, 1e-6, 20000, deadline):
            return Attachment(q=q, to=centre, cell=cell)
        if deadline is not None and time.perf_counter() >= deadline:
            break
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


def _tree_candidates(cmap, q, levers, base, window, deadline=None) -> Iterator[tuple[np.ndarray, tuple]]:
    """``(centre, cell)`` of the free cells of a level tree within ``window`` cells of ``base`` on
    every axis, nearest first in the metric of :func:`_dense_candidates` (equal costs in a
    fixed order), among the first ``TREE_SCAN_CELLS`` cells of the window in that order; it
    ends when ``deadline`` (a ``time.perf_counter()`` value, optional) has passed.

    The cost Σ_j R_j |Δq_j| is a sum of one term per axis, so the cells come in cost order from
    a best-first walk over the axes' offsets, each axis's sorted by its term (each cell reached
    once: from the cell one step back on its last axis stepped). Each cell is asked of the tree
    (``cell_free``, which computes the rows it reaches) when the walk reaches it, so the rows
    computed are those of the cells visited before the caller stops asking, and the clock is
    read between two cells.
    """
    shape, wrap = np.asarray(cmap.shape), np.asarray(cmap.wrap, bool)
    n = len(base)
    ranges = [np.arange(b - window, b + window + 1) for b in base]
    axis_centres = _centres(cmap, q, np.array(ranges).T)  # (2 window + 1, n): every axis' centres
    costs, cells, centres = [], [], []  # per axis, in increasing order of the term: the terms, indices, centres
    for j in range(n):
        g, c = ranges[j], axis_centres[:, j]
        if not wrap[j]:
            keep = (g >= 0) & (g < shape[j])
            g, c = g[keep], c[keep]
        term = np.abs(c - q[j]) * levers[j]
        order = np.lexsort((g, term))
        costs.append(term[order].tolist())
        cells.append(g[order].tolist())
        centres.append(c[order].tolist())
    sizes = shape.tolist()

    def cost(idx):
        return sum(c[i] for c, i in zip(costs, idx))

    heap = [(cost((0,) * n), (0,) * n, 0)]
    clock = time.perf_counter
    for _ in range(TREE_SCAN_CELLS):
        if not heap or (deadline is not None and clock() >= deadline):
            return
        _, idx, last = heapq.heappop(heap)
        for k in range(last, n):
            if idx[k] + 1 < len(costs[k]):
                step = idx[:k] + (idx[k] + 1,) + idx[k + 1 :]
                heapq.heappush(heap, (cost(step), step, k))
        cell = tuple(cells[j][i] % sizes[j] if wrap[j] else cells[j][i] for j, i in enumerate(idx))
        if cell_is_free(cmap, cell):
            yield np.array([centres[j][i] for j, i in enumerate(idx)]), cell
