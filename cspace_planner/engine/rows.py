"""Row evaluation of one level: obstacle points → bins → FFT correlation with the link.

A row is one prefix cell (q_1 … q_{k-1}); its result is the colliding set over
every cell of q_k. Rows are grouped by their parent prefix (q_1 … q_{k-2}): the
parent fixes frame F_{k-2}, where the obstacle points (world obstacles and the
earlier non-adjacent bodies) are transformed once and culled to the region link
k can reach for any value of joint k-1 (the disk of interest; with parallel axes
a thin slab). Each row then only turns those points about, or slides them along,
axis k-1 into F_{k-1}, bins them, and the batch is correlated with the link's
spectra by FFT. The binning and the product-and-sum of the spectra run compiled
(``_rowbins``) when it is built and switched on (:mod:`cspace_planner.backend`), else in
numpy; both give the same map.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from enum import IntEnum
from typing import NamedTuple

import numpy as np
import scipy.fft

from .. import backend
from ..model.geometry import TWO_PI, Shape, invert
from ..model.kinematics import DHTable, dh_matrix, forward
from . import rasterise
from .levels import Level, cell_centres, cell_widths, motion_bound, shape_widths


class BinInt(IntEnum):
    """The entries of the int64 parameter array of the compiled ``bin_pairs`` (``_rowbins.c``)."""

    PRISMATIC = 0  # 1 for a prismatic level
    N_A = 1
    N_B = 2
    N_ZB = 3
    N_FFT = 4
    STRIDE = 5  # bins per (class, motion level) in the group table
    N_GROUPS = 6
    ROW_BASE = 7  # batch slot of the block's first row


def bin_ints(
    *, prismatic: bool, n_a: int, n_b: int, n_zb: int, n_fft: int, stride: int, n_groups: int, row_base: int = 0
) -> np.ndarray:
    """The int64 parameter array of the compiled ``bin_pairs``, laid out as :class:`BinInt`."""
    out = np.zeros(len(BinInt), dtype=np.int64)
    for key, value in (
        (BinInt.PRISMATIC, prismatic),
        (BinInt.N_A, n_a),
        (BinInt.N_B, n_b),
        (BinInt.N_ZB, n_zb),
        (BinInt.N_FFT, n_fft),
        (BinInt.STRIDE, stride),
        (BinInt.N_GROUPS, n_groups),
        (BinInt.ROW_BASE, row_base),
    ):
        out[key] = value
    return out


def bin_geometry(
    inv_const: np.ndarray, *, size: float, lo_a: float, lo_b: float, lo_z: float, pitch: float
) -> np.ndarray:
    """The (17,) float64 geometry array of the compiled ``bin_pairs``: the rotation (row-major)
    and translation of ``inv_const`` (4, 4; the constant part of the row's transform, inverted),
    then the bin size, the bins' origins ``lo_a``, ``lo_b``, ``lo_z`` and the pitch along the
    joint coordinate."""
    return np.concatenate([inv_const[:3, :3].reshape(-1), inv_const[:3, 3], [size, lo_a, lo_b, lo_z, pitch]])


class ClassSamples(NamedTuple):
    """The obstacle points of one class of a level (see ``build._samples``)."""

    points: np.ndarray  # (m, 3) float: world points, or points in the frame of the body carrying them
    owner: np.ndarray  # (m,) int: -1 for a world point, else the body carrying it


class Region(NamedTuple):
    """A region of revolution about the z axis of F_{k-2} (axis k-1): the points with
    ``rho_lo <= rho <= rho_hi`` and ``z_lo <= z <= z_hi`` (see :func:`cull_region`)."""

    rho_lo: float
    rho_hi: float
    z_lo: float
    z_hi: float


class Candidate(NamedTuple):
    """A (part, obstacle) pair where a connected part of body k could sit wholly inside the
    obstacle (see :func:`containment_candidates`)."""

    element: int  # the part's first element (index into body k's collision geometry)
    refs: np.ndarray  # (e, 3) the part's reference points in body k's frame F_k
    owner: int | None  # the body carrying the obstacle, None for a world obstacle
    shape: Shape  # the obstacle
    pose: np.ndarray  # (4, 4) its pose: world, or in body ``owner``'s frame
    radius: float  # its bounding radius about ``pose``'s origin, m


class Target(NamedTuple):
    """One obstacle's containment candidates, ready for every cell of joint k (see
    :meth:`LevelRows.contained_at`)."""

    owner: int | None  # the body carrying the obstacle, None for a world obstacle
    shape: Shape
    pose: np.ndarray  # (4, 4): world, or in body ``owner``'s frame
    radius: float  # bounding radius, m
    refs: np.ndarray  # (N_k * e, 3) the candidates' reference points in F_{k-1} at every cell centre, cell-major
    # (e, 2) rho and z of each reference point's circle about axis k; prismatic level: (e, 4) x, y
    # and the z range its segment along the axis sweeps
    rings: np.ndarray


class RowTurns(NamedTuple):
    """Per row, the motion of joint k-1 that takes a point of F_{k-2} to the row:
    ``x' = cos x + sin y, y' = cos y - sin x, z' = z - dz`` (then ``LevelRows.inv_const``)."""

    cos: np.ndarray  # (r,) float64
    sin: np.ndarray
    dz: np.ndarray


class RowWindows(NamedTuple):
    """Per obstacle point (of F_{k-2}), the interval ``[lo, hi]`` of joint k-1's DH variable
    over which it lies in the bounding ball of level k's bins (revolute: repeated every turn);
    ``always``: at every value, ``never``: at none."""

    lo: np.ndarray  # (m,) float
    hi: np.ndarray  # (m,) float
    always: np.ndarray  # (m,) bool
    never: np.ndarray  # (m,) bool


class PairBlock(NamedTuple):
    """A block of (point, row) pairs (see :meth:`LevelRows._pair_blocks`): point
    ``points[i]`` meets the ``counts[i]`` rows ``order[first[i]:first[i] + counts[i]]``."""

    points: np.ndarray  # (u,) int, indices into the parent's points
    counts: np.ndarray  # (u,) int
    first: np.ndarray  # (u,) int, first rank in ``order``
    order: np.ndarray  # (r,) int, the rows sorted by value


class _Block(NamedTuple):
    """One unit of a level's work: the parents ``ids`` (flat indices), and of each of their
    free rows every ``parts``-th from ``part``."""

    ids: np.ndarray
    part: int
    parts: int


@dataclass
class _Sweep:
    """What the blocks of one :meth:`LevelRows.evaluate` call share: the reduced grid, the
    result array each row writes its own part of, and the statistics and progress."""

    free_red: np.ndarray
    reps: tuple
    lower: np.ndarray
    widths: np.ndarray
    hit: np.ndarray
    stats: dict
    total_rows: int
    progress: Callable[[int, int, int], object] | None
    done: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)
    # the joint values of the parents at their cell centres, (P, k - 2), when the parents are a
    # list (:meth:`LevelRows.evaluate_parents`) rather than the whole reduced grid
    parent_q: np.ndarray | None = None

    def report(self, k: int, rows_evaluated: int, points: int) -> None:
        """Add a finished block's counts to the statistics and call ``progress``."""
        with self.lock:
            self.stats["rows_evaluated"] += rows_evaluated
            self.stats["points"] += points
            self.done += rows_evaluated
            if self.progress is not None:
                self.progress(k, self.done, self.total_rows)


def sub_table(dh: DHTable, m: int) -> DHTable:
    """The DH table of the first m joints."""
    return DHTable(
        a=dh.a[:m], alpha=dh.alpha[:m], d=dh.d[:m], theta=dh.theta[:m], sign=dh.sign[:m], prismatic=dh.prismatic[:m]
    )


class LevelRows:
    """Evaluates every free row of one level.

    chain : Chain; scene : Scene; level : Level (levels.plan_level, with bins and profiles)
    classes : obstacle point classes in the order the level's profiles were built, each with a
        ``key`` ("world" or "self:<mask>"), a ``mask`` of body k's geometries, a margin ``extra``
        and, for earlier bodies, their ``sources`` (body, shape, pose); see ``build._point_classes``
    samples : per class, its :class:`ClassSamples`

    The containment test is reached only through :meth:`contained`, :meth:`contained_at` and
    :meth:`near_targets`, always called on ``self``: a subclass or test may replace any of them.
    """

    def __init__(self, chain, scene, level: Level, classes, samples, options):
        self.chain, self.level, self.options = chain, level, options
        self.classes = classes
        # True: an earlier body's points are dilated only by the joints between it and body k
        # (those before it move both rigidly); the level tree's deeper levels set it
        self.relative_self = False
        self.rowbins = backend.active("rowbins")  # the compiled binning, or None: numpy
        self.grouped = by_owner(samples)
        self.point_index = PointIndex(self.grouped)
        self.k = level.k
        dh = chain.dh
        # one table (class, motion level, bin) → global group index, -1 where the link never reaches
        self.n_levels = len(level.motion_levels)
        table = np.full((len(classes), self.n_levels, max(1, level.n_bins)), -1, dtype=np.int64)
        for ci, cls in enumerate(classes):
            for li in range(self.n_levels):
                g = level.profiles.get((cls.key, li))
                if g is not None:
                    table[ci, li] = g
        self.table = table.reshape(-1)
        self.spectra32 = level.spectra.astype(np.complex64)
        rows = level.group_rows if level.group_rows is not None else np.zeros((0, 1))
        self.group_norms = np.sqrt(rows.sum(axis=1)).astype(np.float64)
        self.cands = containment_candidates(chain, scene, level, classes)
        self.cand_targets = _group_candidates(self.cands, chain, level)
        self._index_targets()
        # the numpy binning holds a dozen float64 temporaries per pair: half the block for it
        self.block_pairs = options.pair_budget if self.rowbins is not None else options.pair_budget // 2
        if self.k >= 2:
            jr = self.k - 2
            self.parent_table = sub_table(dh, jr)  # joints 1 … k-2: the parent's frames
            self.row_prismatic = bool(dh.prismatic[jr])
            # the part of T_{k-2,k-1} after the joint's own motion: Tz(d) Tx(a) Rx(alpha) for a
            # revolute joint, Tx(a) Rx(alpha) for a prismatic one (its d is the motion)
            t_const = dh_matrix(dh.a[jr], dh.alpha[jr], 0.0 if self.row_prismatic else dh.d[jr], 0.0)
            self.inv_const = invert(t_const)
            self.region = cull_region(chain, level)
            self._bin_geom = bin_geometry(
                self.inv_const, size=level.size, lo_a=level.lo_a, lo_b=level.lo_b, lo_z=level.lo_z, pitch=level.pitch
            )
            self._bin_ints = bin_ints(
                prismatic=level.prismatic,
                n_a=level.n_a,
                n_b=level.n_b,
                n_zb=level.n_zb,
                n_fft=level.n_fft,
                stride=max(1, level.n_bins),
                n_groups=level.n_groups,
            )
        else:
            self.parent_table, self.row_prismatic, self.inv_const, self.region = None, False, None, None

    def _index_targets(self):
        """Arrays of the containment targets for :meth:`near_targets`: each obstacle's centre
        (world, or in the frame of the body carrying it), its bounding radius, and the box that
        bounds its parts' reference circles about axis k (rho, z; x, y, z for a prismatic joint)."""
        targets = self.cand_targets
        n = len(targets)
        self._cand_centre = np.array([t.pose[:, 3] for t in targets]).reshape(n, 4)
        self._cand_radius = np.array([t.radius for t in targets], dtype=float)
        self._cand_box = np.zeros((n, 3, 2))
        attached: dict = {}
        for i, target in enumerate(targets):
            rings = target.rings
            if target.owner is not None:
                attached.setdefault(target.owner, []).append(i)
            if self.level.prismatic:  # rings: x, y, z_lo, z_hi
                self._cand_box[i] = [
                    [rings[:, 0].min(), rings[:, 0].max()],
                    [rings[:, 1].min(), rings[:, 1].max()],
                    [rings[:, 2].min(), rings[:, 3].max()],
                ]
            else:  # rings: rho, z
                self._cand_box[i, :2] = [[rings[:, 0].min(), rings[:, 0].max()], [rings[:, 1].min(), rings[:, 1].max()]]
        self._cand_attached = {j: np.array(idx) for j, idx in attached.items()}

    # -- the whole level --------------------------------------------------------
    def evaluate(self, free_red, reps, lower, res, progress=None):
        """The colliding cells of every free row of the level.

        Parameters
        ----------
        free_red : (reduced prefix...) bool
            The prefix cells still free after levels 1 … k-1, on the reduced grid (``()`` at
            level 1); only their rows are evaluated.
        reps : sequence of int arrays
            Per joint, the grid cells the build keeps (see :func:`reduced_centres`).
        lower : (n,) float
            The grid's lower limits.
        res : (n,) int
            Cells per joint.
        progress : callable, optional
            Called as ``progress(k, rows_done, rows_total)`` after each block of parents.

        Returns
        -------
        hit : (reduced prefix..., N_k) bool
            True where the cell of joint k collides in that row.
        stats : dict
            ``rows_evaluated``, ``points`` (obstacle point × row pairs binned) and
            ``containment_pairs``.
        """
        chain, level, k = self.chain, self.level, self.k
        hit = np.zeros(free_red.shape + (level.n_cells,), dtype=bool)
        stats = {"rows_evaluated": 0, "points": 0, "containment_pairs": len(self.cands)}
        if k == 1:
            return self._evaluate_base_row(hit, stats)
        sweep = _Sweep(
            free_red=free_red,
            reps=reps,
            lower=lower,
            widths=cell_widths(chain.lower, chain.upper, res),
            hit=hit,
            stats=stats,
            total_rows=int(free_red.sum()),
            progress=progress,
        )
        blocks = self._parent_blocks(free_parents(free_red))
        workers = max(1, int(self.options.threads))
        if workers == 1 or len(blocks) < 2:
            for block in blocks:
                self._run_block(sweep, block)
        else:  # numpy and scipy.fft release the GIL in the heavy loops: two cores, two threads
            with ThreadPoolExecutor(max_workers=workers) as pool:
                for f in [pool.submit(self._run_block, sweep, block) for block in blocks]:
                    f.result()
        return hit, stats

    def evaluate_parents(self, parent_q, rows_free, lower, res):
        """The colliding cells of chosen rows of the level, for parents given as a list.

        The rows of one parent are its cells of joint k - 1; the result is the same as
        :meth:`evaluate` gives for the same rows (the level's bins are fixed before either is
        called). The level tree (``engine.tree``) asks for the rows a query reaches.

        Parameters
        ----------
        parent_q : (P, k - 2) float
            The parents' joint values q_1 … q_{k-2} at their cell centres (k >= 2).
        rows_free : (P, N_{k-1}) bool
            Per parent, the cells of joint k - 1 whose rows are wanted.
        lower : (n,) float
            The grid's lower limits.
        res : (n,) int
            Cells per joint.

        Returns
        -------
        hit : (P, N_{k-1}, N_k) bool
            True where the cell of joint k collides in that row (False in rows not wanted).
        stats : dict
            As :meth:`evaluate`.
        """
        chain, level, k = self.chain, self.level, self.k
        if k < 2:
            raise ValueError("evaluate_parents needs a level k >= 2")
        parent_q = np.asarray(parent_q, dtype=float).reshape(len(rows_free), k - 2)
        rows_free = np.asarray(rows_free, dtype=bool)
        hit = np.zeros(rows_free.shape + (level.n_cells,), dtype=bool)
        stats = {"rows_evaluated": 0, "points": 0, "containment_pairs": len(self.cands)}
        reps = tuple(np.arange(int(r)) for r in res)
        sweep = _Sweep(
            free_red=rows_free,
            reps=reps,
            lower=lower,
            widths=cell_widths(chain.lower, chain.upper, res),
            hit=hit,
            stats=stats,
            total_rows=int(rows_free.sum()),
            progress=None,
            parent_q=parent_q,
        )
        for block in self._parent_blocks(np.flatnonzero(rows_free.any(axis=1))):
            self._run_block(sweep, block)
        return hit, stats

    def _evaluate_base_row(self, hit, stats):
        """Level 1: its one row, with the points in F_0."""
        chain = self.chain
        batch = _Batch(self)
        pts, cls = self._gather(chain.base[None], None)
        base = batch.register([()])
        batch.add(pts[:, 0], pts[:, 1], pts[:, 2], cls, np.full(len(pts), base, np.int64))
        batch.flush_into(hit)
        hit |= self.contained(chain.base[None], None, ~hit[None])[0]
        stats["rows_evaluated"], stats["points"] = 1, int(len(pts))
        return hit, stats

    def _parent_blocks(self, parent_ids) -> list[_Block]:
        """The work of a level in blocks: 64 parents each, or, with fewer parents than two per
        worker thread (level 2), every parent's rows split into two parts per worker."""
        workers = max(1, int(self.options.threads))
        if len(parent_ids) < 2 * workers:
            return [_Block(parent_ids, p, 2 * workers) for p in range(2 * workers)]
        return [_Block(parent_ids[i : i + 64], 0, 1) for i in range(0, len(parent_ids), 64)]

    def _run_block(self, sweep: _Sweep, block: _Block) -> None:
        """The rows of one block of parents; each row writes its own part of ``sweep.hit``.
        Containment is tested last, on the cells the FFT left free."""
        batch = _Batch(self)
        rows_evaluated = points = 0
        later = []
        for pidx, frames, rows, value in self._parent_rows(sweep, block):
            if self.cands:
                later.append((pidx, frames, rows, value))
            rows_evaluated += len(rows)
            points += self._bin_rows(batch, sweep.hit, pidx, frames, rows, value)
        batch.flush_into(sweep.hit)
        for pidx, frames, rows, value in later:
            view = sweep.hit[pidx]
            still = ~view[rows]
            if still.any():
                view[rows] |= self.contained(frames, value, still)
        sweep.report(self.k, rows_evaluated, points)

    def _parent_rows(self, sweep: _Sweep, block: _Block):
        """Yield ``(parent index, frames F_0 … F_{k-2} (k - 1, 4, 4), rows (r,), values (r,))``
        for each parent of the block with free rows in its part: the rows' reduced cells of
        joint k - 1 and the DH variable at their centres."""
        dh, jr = self.chain.dh, self.k - 2
        if sweep.parent_q is not None:  # a list of parents: index the result by position
            idx, qp = block.ids[:, None], sweep.parent_q[block.ids]
        else:
            idx, qp = parent_cells(block.ids, sweep.free_red.shape[:-1], sweep.reps, sweep.lower, sweep.widths)
        frames = forward(self.chain.base, self.parent_table, qp)  # (b, k - 1, 4, 4): F_0 … F_{k-2}
        for b in range(len(block.ids)):
            pidx = tuple(int(i) for i in idx[b])
            rows = np.flatnonzero(sweep.free_red[pidx])[block.part :: block.parts]
            if len(rows) == 0:
                continue
            value = dh.sign[jr] * reduced_centres(jr, rows, sweep.reps, sweep.lower, sweep.widths) + (
                dh.d[jr] if self.row_prismatic else dh.theta[jr]
            )
            yield pidx, frames[b], rows, value

    def _bin_rows(self, batch, hit, pidx, frames, rows, value) -> int:
        """Bin the obstacle points of one parent into its rows, flushing ``batch`` into ``hit``
        whenever it is full; returns the number of (point, row) pairs binned. Only the pairs
        where the point can reach the row's bins are made (:meth:`_pair_blocks`)."""
        pts, cls = self._gather(frames, self.region)
        if len(pts) == 0:
            return 0
        indices = [pidx + (int(r),) for r in rows]
        base = batch.register(indices)
        turn = self._row_turns(value)
        points = 0
        for block in self._pair_blocks(pts, value, self.block_pairs):
            if base is None:  # the batch was flushed part-way through this parent
                base = batch.register(indices)
            points += self._bin_block(batch, pts, cls, block, turn, base)
            if batch.pairs >= self.options.pair_budget or batch.n_rows >= self.options.flush_rows:
                batch.flush_into(hit)
                base = None
        return points

    # -- pieces -------------------------------------------------------------------
    def _gather(self, frames, region):
        """All obstacle points in the parent frame F_{k-2} (= frames[-1]), culled to ``region``;
        at level 1 the points are returned in F_0.

        Returns (points (m, 3), class id (m,)): class index * motion levels + the level of the
        prefix motion each point needs covered (levels.motion_bound).
        """
        pts, ci, owner = gather_points(self.grouped, frames, region, owners=True, index=self.point_index)
        cls = ci * self.n_levels
        if self.n_levels > 1 and len(pts):
            first = np.maximum(owner, 0) if self.relative_self else None
            cls += self._motion_level(pts, frames, invert(frames[-1]), first)
        # C-contiguous float64 / int64, as the compiled binning reads them
        return np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(cls, dtype=np.int64)

    def _motion_level(self, pts, frames, inv, first=None):
        """(m,) int — the motion level each point (in F_{k-2}) needs: distances to the prefix
        axes are the same in every row of the parent (the rows turn about axis k-1). ``first``
        (m,) int: the first prefix stage (0-based joint) that moves each point relative to
        body k (see :func:`levels.motion_bound`); None: every stage."""
        axes = []
        for jj in range(self.k - 1):
            t = inv @ frames[jj]  # F_jj in F_{k-2}
            axes.append((t[:3, :3] @ self.chain.axis_points[jj] + t[:3, 3], t[:3, 2]))
        m = motion_bound(self.level, pts, axes, first)
        return np.minimum(np.searchsorted(self.level.motion_levels, m, side="left"), self.n_levels - 1)

    def _windows(self, pts) -> RowWindows:
        """Per point, the interval of the row joint's DH variable over which the point lies in
        the bounding ball of level k's bins."""
        lv, dh, jr = self.level, self.chain.dh, self.k - 2
        if lv.prismatic:
            lo_c = np.array([lv.lo_a, lv.lo_b, lv.lo_z])
            hi_c = np.array([lv.lo_a + lv.n_a * lv.size, lv.lo_b + lv.n_b * lv.size, lv.lo_z + lv.n_zb * lv.pitch])
            centre, radius = (lo_c + hi_c) / 2, float(np.linalg.norm(hi_c - lo_c)) / 2
        else:
            z0, z1 = lv.lo_b, lv.lo_b + lv.n_b * lv.size
            centre = np.array([0.0, 0.0, (z0 + z1) / 2])
            radius = float(np.hypot(lv.n_a * lv.size, (z1 - z0) / 2))
        radius += 1e-9
        if self.row_prismatic:
            t = dh_matrix(dh.a[jr], dh.alpha[jr], 0.0, dh.theta[jr])
            c = t[:3, :3] @ centre + t[:3, 3]
            dxy2 = (pts[:, 0] - c[0]) ** 2 + (pts[:, 1] - c[1]) ** 2
            never = dxy2 > radius**2
            h = np.sqrt(np.maximum(radius**2 - dxy2, 0.0))
            mid = pts[:, 2] - c[2]
            return RowWindows(mid - h, mid + h, np.zeros(len(pts), bool), never)
        t = dh_matrix(dh.a[jr], dh.alpha[jr], dh.d[jr], 0.0)
        c = t[:3, :3] @ centre + t[:3, 3]
        rho_c, phi_c = float(np.hypot(c[0], c[1])), float(np.arctan2(c[1], c[0]))
        rho_p = np.hypot(pts[:, 0], pts[:, 1])
        phi_p = np.arctan2(pts[:, 1], pts[:, 0])
        base = rho_c**2 + rho_p**2 + (c[2] - pts[:, 2]) ** 2 - radius**2
        den = 2.0 * rho_c * rho_p
        with np.errstate(divide="ignore", invalid="ignore"):
            kk = np.where(den > 1e-12, base / np.where(den > 1e-12, den, 1.0), np.where(base <= 0, -2.0, 2.0))
        never = kk > 1.0
        always = kk <= -1.0
        half = np.arccos(np.clip(kk, -1.0, 1.0))
        mid = phi_p - phi_c
        return RowWindows(mid - half, mid + half, always, never)

    def _pair_blocks(self, pts, values, budget):
        """Yield :class:`PairBlock` s of about ``budget`` pairs: the (point, row) pairs whose point
        lies in the bounding ball of the row's bins at the row's centre (the disk of interest,
        along the row joint)."""
        lo, hi, always, never = self._windows(pts)
        n_rows = len(values)
        order = np.argsort(values, kind="stable")
        v = values[order]
        pids, starts, counts = [], [], []
        keep = ~never & ~always
        idx = np.flatnonzero(keep)
        if self.row_prismatic:
            shifts = [0.0]
        else:  # windows repeat every turn: every turn that can meet the rows' values
            span_lo = v[0] - float(hi[idx].max(initial=0.0))
            span_hi = v[-1] - float(lo[idx].min(initial=0.0))
            shifts = [
                TWO_PI * i for i in range(int(np.floor(span_lo / TWO_PI)) - 1, int(np.ceil(span_hi / TWO_PI)) + 2)
            ]
        for sh in shifts:
            a = np.searchsorted(v, lo[idx] + sh, side="left")
            b = np.searchsorted(v, hi[idx] + sh, side="right")
            ok = b > a
            pids.append(idx[ok])
            starts.append(a[ok])
            counts.append((b - a)[ok])
        full = np.flatnonzero(always)
        pids.append(full)
        starts.append(np.zeros(len(full), np.int64))
        counts.append(np.full(len(full), n_rows, np.int64))
        pid = np.concatenate(pids)
        start = np.concatenate(starts)
        count = np.concatenate(counts)
        o = np.argsort(pid, kind="stable")  # group pairs by point
        pid, start, count = pid[o], start[o], count[o]
        ends = np.cumsum(count)
        first = 0
        while first < len(pid):
            last = int(np.searchsorted(ends, ends[first] - count[first] + budget, side="right"))
            last = max(last, first + 1)
            c = count[first:last]
            if c.any():
                yield PairBlock(pid[first:last], c, start[first:last], order)
            first = last

    def _row_turns(self, values) -> RowTurns:
        """The :class:`RowTurns` of rows whose joint k-1 is at DH variable ``values`` (r,)."""
        if self.row_prismatic:
            th = self.chain.dh.theta[self.k - 2]
            n = len(values)
            return RowTurns(
                np.full(n, np.cos(th)), np.full(n, np.sin(th)), np.ascontiguousarray(values, dtype=np.float64)
            )
        return RowTurns(np.cos(values), np.sin(values), np.zeros(len(values)))

    def _bin_block(self, batch, pts, cls, block: PairBlock, turn: RowTurns, base) -> int:
        """Bin one block of (point, row) pairs into ``batch``; returns the number of pairs.
        Compiled (``_rowbins``, double precision) when it is built, else numpy."""
        pid, count, start, order = block
        total = int(count.sum())
        if self.rowbins is not None:
            ints = self._bin_ints.copy()
            ints[BinInt.ROW_BASE] = base
            out_bin = np.empty(total, np.int64)
            out_slot = np.empty(total, np.int64)
            kept = self.rowbins.bin_pairs(
                pts,
                cls,
                pid,
                count,
                start,
                order,
                turn.cos,
                turn.sin,
                turn.dz,
                self._bin_geom,
                ints,
                self.table,
                out_bin,
                out_slot,
            )
            batch.extend(out_bin[:kept], out_slot[:kept], total)
            return total
        within = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
        r_idx = order[np.repeat(start, count) + within]
        x, y, z = self._pair_frames(pts, pid, count, turn, r_idx)
        batch.add(x, y, z, np.repeat(cls[pid], count), r_idx + base)
        return total

    def _pair_frames(self, pts, pid, count, turn, r_idx):
        """x, y, z (pairs,) float64 — each pair's point (of F_{k-2}) in the F_{k-1} of its row
        (the numpy twin of the compiled ``bin_pairs``: the same operations in the same order)."""
        g = self._bin_geom
        p = pts[pid]
        x, y, z = (np.repeat(p[:, i], count) for i in range(3))
        c, s, dz = (a[r_idx] for a in turn)
        x1, y1, z1 = c * x + s * y, c * y - s * x, z - dz
        return tuple(g[3 * i] * x1 + g[3 * i + 1] * y1 + g[3 * i + 2] * z1 + g[9 + i] for i in range(3))

    # -- containment: the seam the tests replace (each method is called through ``self``) ----
    def contained(self, frames, row_values, still):
        """The cells of some rows where a part of body k is wholly inside an obstacle.

        Along a row, a run of consecutive cells where ``still`` holds is a connected set of
        configurations on which no part meets a surface, so each part is inside an obstacle
        on the whole run or nowhere on it: the first cell of each run is tested
        (:meth:`contained_at`) and the run takes its answer.

        Parameters
        ----------
        frames : (k - 1, 4, 4) float
            F_0 … F_{k-2} in the world at the rows' parent (level 1: ``chain.base[None]``).
        row_values : (r,) float or None
            The DH variable of joint k-1 at each row's centre (None at level 1: one row).
        still : (r, N_k) bool
            The cells to decide: those where no surface was touched (the FFT found them free).

        Returns
        -------
        (r, N_k) bool
            True where a part is inside an obstacle; False wherever ``still`` is False.
        """
        first = still.copy()
        first[:, 1:] &= ~still[:, :-1]  # the first cell of every run
        verdict = self.contained_at(frames, row_values, first)[first]  # one per run, in order
        run = np.cumsum(first) - 1  # each cell's run, numbered over all rows (C order)
        out = np.zeros_like(still)
        out[still] = verdict[run.reshape(still.shape)[still]]
        return out

    def contained_at(self, frames, row_values, still):
        """(r, N_k) bool — the cells (of those where ``still``) whose centre puts a reference point
        of a part of body k inside an obstacle it is a containment candidate of (arguments as
        :meth:`contained`). Only the targets and rows :meth:`near_targets` keeps are tested."""
        level, dh, k = self.level, self.chain.dh, self.k
        n_rows = 1 if row_values is None else len(row_values)
        out = np.zeros((n_rows, level.n_cells), dtype=bool)
        live = still.any(axis=1)
        if not self.cand_targets or not live.any():
            return out
        g_inv = invert(frames[-1])
        to_row = np.eye(4)[None] if row_values is None else dh.joint_transform(k - 2, row_values)
        targets, rows_of = self.near_targets(frames, g_inv, to_row, live)
        for ti, rows in zip(targets, rows_of):
            target = self.cand_targets[ti]
            j, shape, pose, radius, refs, rings = (
                target.owner,
                target.shape,
                target.pose,
                target.radius,
                target.refs,
                target.rings,
            )
            n_e = refs.shape[0] // level.n_cells
            refs_by_cell = refs.reshape(level.n_cells, n_e, 3)
            t_obj = g_inv @ (pose if j is None else frames[j] @ pose)
            to_obj = invert(t_obj) @ to_row[rows]  # F_{k-1} of each such row → the obstacle's frame
            # the obstacle's centre in each row's F_{k-1}; a reference point can only be inside
            # when its circle about axis k (its segment along it, prismatic) meets the bounding ball
            c = -np.einsum("rji,rj->ri", to_obj[:, :3, :3], to_obj[:, :3, 3])
            if level.prismatic:
                dxy = np.hypot(c[:, None, 0] - rings[None, :, 0], c[:, None, 1] - rings[None, :, 1])
                dz = np.maximum(0.0, np.maximum(rings[None, :, 2] - c[:, None, 2], c[:, None, 2] - rings[None, :, 3]))
                gap = np.hypot(dxy, dz)
            else:
                gap = np.hypot(
                    np.hypot(c[:, 0], c[:, 1])[:, None] - rings[None, :, 0], c[:, None, 2] - rings[None, :, 1]
                )
            close = np.flatnonzero((gap <= radius).any(axis=1))  # of ``rows``
            if len(close) == 0:
                continue
            near = rows[close]
            # the cells to decide in the near rows, and their reference points inside the bounding ball
            rows_c, cells_c = np.nonzero(still[near])
            diff = refs_by_cell[cells_c] - c[close[rows_c]][:, None, :]  # (pairs, e, 3)
            pair, elem = np.nonzero(np.einsum("pei,pei->pe", diff, diff) <= radius * radius)
            if len(pair) == 0:
                continue
            rr, pp = rows_c[pair], cells_c[pair] * n_e + elem
            m = to_obj[close, :3, :].reshape(len(close), 12)[rr]  # each pair's row: R | t
            q = refs[pp]
            local = np.empty_like(q)
            for i in range(3):
                local[:, i] = (
                    m[:, 4 * i] * q[:, 0] + m[:, 4 * i + 1] * q[:, 1] + m[:, 4 * i + 2] * q[:, 2] + m[:, 4 * i + 3]
                )
            inside = rasterise.contains(shape, None, local)
            out[near[rr[inside]], pp[inside] // n_e] = True
        return out

    def near_targets(self, frames, g_inv, to_row, live):
        """The containment targets worth testing in some rows, and in which.

        All targets at once, by the distance from each obstacle's centre (in each row's
        F_{k-1}) to the box (rho, z about axis k; x, y, z prismatic) that bounds its parts'
        reference circles (segments): a lower bound of the distance to every one of them. A
        (target, row) pair is kept unless that bound exceeds the target's bounding radius.

        Parameters
        ----------
        frames : (k - 1, 4, 4) float
            F_0 … F_{k-2} in the world at the rows' parent.
        g_inv : (4, 4) float
            The inverse of ``frames[-1]``: world → F_{k-2}.
        to_row : (r, 4, 4) float
            Each row's F_{k-1} in F_{k-2}.
        live : (r,) bool
            The rows with cells to decide.

        Returns
        -------
        targets : (t,) int
            Indices into ``cand_targets``, ascending.
        rows : list of t int arrays
            For each target, the (ascending) indices of the live rows to test it in.
        """
        origins = self._cand_centre.copy()
        for j, idx in self._cand_attached.items():  # obstacles carried by a robot body
            origins[idx] = origins[idx] @ frames[j].T
        o = origins[:, :3] @ g_inv[:3, :3].T + g_inv[:3, 3]  # (T, 3) in F_{k-2}
        rows = np.flatnonzero(live)
        rot, pos = to_row[rows, :3, :3], to_row[rows, :3, 3]
        c = np.einsum("rji,trj->tri", rot, o[:, None, :] - pos[None])  # (T, r, 3) in each row's F_{k-1}
        lo, hi = self._cand_box[:, None, :, 0], self._cand_box[:, None, :, 1]  # (T, 1, 3)
        if self.level.prismatic:
            gap = np.maximum(0.0, np.maximum(lo - c, c - hi))
        else:
            rz = np.stack([np.hypot(c[..., 0], c[..., 1]), c[..., 2]], axis=-1)
            gap = np.maximum(0.0, np.maximum(lo[..., :2] - rz, rz - hi[..., :2]))
        reach = np.einsum("tri,tri->tr", gap, gap)
        slack = self._cand_radius * (1.0 + 1e-9) + 1e-12  # the exact test follows: err towards keeping
        hit = reach <= (slack * slack)[:, None]
        targets = np.flatnonzero(hit.any(axis=1))
        return targets, [rows[hit[t]] for t in targets]


class _Batch:
    """Rows waiting for one FFT batch: each binned pair as its (row, group) slot
    (batch row * groups + group) and its phi bin."""

    def __init__(self, rows: LevelRows):
        self.rows = rows
        self.index, self.phi_bins, self.row_groups = [], [], []
        self.pairs = 0
        self._registered = set()  # row index tuples of this batch: each at most once

    @property
    def n_rows(self) -> int:
        return len(self.index)

    def register(self, indices) -> int:
        """Add rows (their index tuples) to the batch; returns the batch index of the first."""
        base = len(self.index)
        if not self._registered.isdisjoint(indices):  # flush_into ORs rows by fancy indexing
            raise RuntimeError("a row was registered twice in one FFT batch")
        self._registered.update(indices)
        self.index.extend(indices)
        return base

    def add(self, x, y, z, cls, row) -> None:
        """Bin pairs: x, y, z (p,) point coordinates in F_{k-1} of their row, cls (p,) class id,
        row (p,) batch index of each pair's row (see register)."""
        lv = self.rows.level
        inv = 1.0 / lv.size
        if lv.prismatic:
            ia = np.floor((x - lv.lo_a) * inv)
            ib = np.floor((y - lv.lo_b) * inv)
            m = np.floor((z - lv.lo_z) / lv.pitch)
            ok = (ia >= 0) & (ia < lv.n_a) & (ib >= 0) & (ib < lv.n_b) & (m >= 0) & (m < lv.n_zb)
            sel = np.flatnonzero(ok)
            ia, ib, m = ia[sel].astype(np.int64), ib[sel].astype(np.int64), m[sel].astype(np.int64)
        else:
            ib = np.floor((z - lv.lo_b) * inv)
            rho2 = x * x + y * y
            ok = (rho2 < (lv.n_a * lv.size) ** 2) & (ib >= 0) & (ib < lv.n_b)
            sel = np.flatnonzero(ok)
            xs, ys = x[sel], y[sel]
            ia = np.minimum(np.sqrt(rho2[sel]) * inv, lv.n_a - 1).astype(np.int64)
            ib = ib[sel].astype(np.int64)
            phi = np.arctan2(ys, xs)
            phi[phi < 0] += TWO_PI
            m = np.minimum((phi * (1.0 / lv.pitch)).astype(np.int64), lv.n_fft - 1)
        g = self.rows.table[cls[sel] * max(1, lv.n_bins) + ia * lv.n_b + ib]  # cls = class * levels + level
        good = np.flatnonzero(g >= 0)
        self.phi_bins.append(m[good])
        self.row_groups.append(row[sel[good]] * lv.n_groups + g[good])
        self.pairs += len(x)

    def extend(self, phi_bin, slot, pairs) -> None:
        """Add pairs binned elsewhere (the compiled ``bin_pairs``): their phi bins, (row, group)
        slots, and the number of pairs they came from."""
        self.phi_bins.append(phi_bin)
        self.row_groups.append(slot)
        self.pairs += pairs

    def flush_into(self, hit) -> None:
        """Flush the batch: OR each accumulated row's colliding cells into ``hit`` (the level's
        (prefix..., N_k) bool array; the batch's row index tuples index its leading axes)."""
        index, colliding = self.flush()
        if colliding is None:
            return
        if hit.ndim == 1:  # level 1: the one row, index ()
            hit |= colliding.any(axis=0)
            return
        idx = tuple(np.array(index, dtype=np.intp).reshape(len(index), hit.ndim - 1).T)
        hit[idx] |= colliding  # rows are distinct within a batch (register)

    def flush(self):
        """``(row index tuples, (rows, N_k) bool colliding)`` of the accumulated rows, and
        the batch emptied; ``([], None)`` when it holds no rows.

        Only the (row, group) pairs that hold obstacle points are transformed: a group's
        obstacle occupancy is binary, its spectrum is multiplied by the group's conjugate
        link spectrum, the products are summed per row, and one inverse FFT per row gives
        the correlation at every shift of q_k.
        """
        rows_obj = self.rows
        lv = rows_obj.level
        if not self.index:
            return [], None
        n_rows = len(self.index)
        G, P = lv.n_groups, lv.n_fft
        colliding = np.zeros((n_rows, lv.n_cells), dtype=bool)
        phi_bin = np.concatenate(self.phi_bins) if self.phi_bins else np.zeros(0, np.int64)
        if len(phi_bin):
            rg = np.concatenate(self.row_groups)
            present = np.zeros(n_rows * G, dtype=bool)
            present[rg] = True
            pair_ids = np.flatnonzero(present)
            slot = np.cumsum(present) - 1
            occ = np.zeros((len(pair_ids), P), dtype=np.float32)
            occ.reshape(-1)[slot[rg] * P + phi_bin] = 1.0
            groups = pair_ids % G
            prow = pair_ids // G
            starts = np.flatnonzero(np.r_[True, prow[1:] != prow[:-1]])
            spec = scipy.fft.rfft(occ, axis=1)
            if rows_obj.rowbins is not None:  # compiled: no gathered (slots, P/2 + 1) temporary
                acc = np.empty((len(starts), spec.shape[1]), np.complex64)
                rows_obj.rowbins.accumulate_spectra(spec, rows_obj.spectra32, groups, starts, acc)
            else:
                spec *= rows_obj.spectra32[groups]
                acc = np.add.reduceat(spec, starts, axis=0)
            corr = scipy.fft.irfft(acc, n=P, axis=1)
            if _fft_error_bound(occ, rows_obj.group_norms[groups], starts, P) >= 0.25:
                # float32 round-off could blur the threshold: redo in float64
                spec = scipy.fft.rfft(occ.astype(np.float64), axis=1) * lv.spectra[groups]
                corr = scipy.fft.irfft(np.add.reduceat(spec, starts, axis=0), n=P, axis=1)
            colliding[prow[starts]] = corr[:, lv.shifts] > 0.5
        index = self.index
        self.index, self.phi_bins, self.row_groups, self.pairs = [], [], [], 0
        self._registered = set()
        return index, colliding


def _fft_error_bound(occ, norms, starts, n_fft) -> float:
    """An upper bound of the float32 FFT correlation's round-off for binary inputs:
    c * eps * (log2(P) + s) * sum_g ||B_g|| ||L_g|| per row, with a generous constant; the
    transforms contribute log2(P), the sum over a row's s group products (in sequence) s."""
    eps = float(np.finfo(np.float32).eps)
    if not len(starts):
        return 0.0
    per_row = np.add.reduceat(np.sqrt(occ.sum(axis=1)) * norms, starts)
    terms = int(np.diff(np.r_[starts, len(occ)]).max())
    return float(8.0 * eps * (np.log2(max(2, n_fft)) + terms) * per_row.max())


def cull_region(chain, level: Level) -> Region:
    """The :class:`Region` about axis k-1 (z of F_{k-2}) that holds every point that can fall
    in level k's bins for any value of joint k - 1."""
    k = level.k
    j = k - 2
    dh = chain.dh
    if level.prismatic:
        xs = level.lo_a + np.array([0.0, level.n_a * level.size])
        ys = level.lo_b + np.array([0.0, level.n_b * level.size])
        zs = level.lo_z + np.array([0.0, level.n_zb * level.pitch])
        seg = np.array(np.meshgrid(xs, ys, zs, indexing="ij")).reshape(3, -1).T
        radius = 0.0
    else:
        zs = level.lo_b + np.array([0.0, level.n_b * level.size])
        seg = np.array([[0.0, 0.0, zs[0]], [0.0, 0.0, zs[1]]])
        radius = level.n_a * level.size
    if dh.prismatic[j]:
        ds = dh.sign[j] * np.array([chain.lower[j], chain.upper[j]]) + dh.d[j]
        t = dh_matrix(dh.a[j], dh.alpha[j], 0.0, dh.theta[j])
    else:
        ds = np.array([dh.d[j], dh.d[j]])
        t = dh_matrix(dh.a[j], dh.alpha[j], 0.0, 0.0)
    p = seg @ t[:3, :3].T + t[:3, 3]
    axis = t[:3, 2]
    spread = radius * np.sqrt(max(0.0, 1.0 - axis[2] ** 2))
    z_lo = p[:, 2].min() - spread + ds.min()
    z_hi = p[:, 2].max() + spread + ds.max()
    rho_hi = float(np.hypot(p[:, 0], p[:, 1]).max()) + radius
    if dh.prismatic[j] or level.prismatic:
        return Region(0.0, rho_hi, z_lo, z_hi)  # keep the whole disc: no revolution to exploit
    a, b = p[0, :2], p[1, :2]
    ab = b - a
    denom = float(np.dot(ab, ab))
    tt = 0.0 if denom == 0 else float(np.clip(-np.dot(a, ab) / denom, 0.0, 1.0))
    rho_lo = max(0.0, float(np.linalg.norm(a + tt * ab)) - radius)
    return Region(rho_lo, rho_hi, z_lo, z_hi)


def _components(geoms, idx) -> list:
    """Connected parts of body k's geometry: the elements ``idx`` grouped by overlap (exact FCL
    test in the body frame). Meshes, which may hold several parts, stay on their own."""
    from ..collision.exact import fcl_geometry, import_fcl

    fcl = import_fcl()
    prims = [i for i in idx if geoms[i].shape.kind.value != "mesh"]
    objs = {
        i: fcl.CollisionObject(fcl_geometry(geoms[i].shape), fcl.Transform(geoms[i].pose[:3, :3], geoms[i].pose[:3, 3]))
        for i in prims
    }
    parent = {i: i for i in idx}

    def root(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for a in range(len(prims)):
        for b in range(a + 1, len(prims)):
            i, j = prims[a], prims[b]
            if root(i) != root(j) and fcl.collide(objs[i], objs[j], fcl.CollisionRequest(), fcl.CollisionResult()):
                parent[root(j)] = root(i)
    groups: dict = {}
    for i in idx:
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def containment_candidates(chain, scene, level: Level, classes) -> list[Candidate]:
    """(part, obstacle) pairs where a connected part of body k could sit wholly inside the obstacle.

    The FFT rows see obstacle surfaces only. If the part meets no surface anywhere in a
    cell, it is inside the obstacle for the whole cell or for none of it (it is connected,
    and so is the cell), so one reference point of it at the cell centre decides. Parts are
    the connected unions of body k's elements checked against that obstacle (a part partly
    outside would cross the surface, which the rows see). Only pairs whose sizes allow it
    are kept: the part's widest element's smallest width and the part's diameter must not
    exceed the obstacle's.
    """
    geoms = chain.bodies[level.k].collisions
    refs_of = [(g.pose[:3, :3] @ rasterise.reference_points(g.shape).T + g.pose[:3, 3:4]).T for g in geoms]
    targets = [((None, ob.shape, ob.pose), np.ones(len(geoms), bool)) for ob in scene.obstacles]
    for cls in classes:
        if cls.key != "world":
            targets.extend((src, cls.mask) for src in cls.sources)
    parts_of: dict = {}
    out = []
    for (j, shape, pose), mask in targets:
        if not rasterise.can_enclose(shape):
            continue
        key = tuple(np.flatnonzero(mask))
        if key not in parts_of:
            parts_of[key] = _components(geoms, list(key))
        o_width, o_radius = shape_widths(shape).min_upper, shape.bounding_radius()
        for part in parts_of[key]:
            refs = np.concatenate([refs_of[i] for i in part])
            width = max(shape_widths(geoms[i].shape).min_lower for i in part)
            span = max(
                max(shape_widths(geoms[i].shape).diameter for i in part),
                float(np.max(np.linalg.norm(refs[:, None] - refs[None], axis=2))),
            )
            if width <= o_width + 1e-12 and span <= 2.0 * o_radius + 1e-12:
                single = refs if any(geoms[i].shape.kind.value == "mesh" for i in part) else refs[:1]
                out.append(Candidate(element=part[0], refs=single, owner=j, shape=shape, pose=pose, radius=o_radius))
    return out


def by_owner(samples) -> list:
    """The samples of every class split by owner, once: per class, a list of (owner, points)."""
    out = []
    for pts, owner in samples:
        if len(pts) == 0:
            out.append([])
            continue
        order = np.argsort(owner, kind="stable")
        owners, starts = np.unique(owner[order], return_index=True)
        ends = np.r_[starts[1:], len(order)]
        out.append([(int(j), np.ascontiguousarray(pts[order[a:b]])) for j, a, b in zip(owners, starts, ends)])
    return out


def gather_points(grouped, frames, region, owners=False, index=None):
    """Obstacle points of every class in the frame ``frames[-1]`` (F_{k-2}), culled to ``region``.

    grouped : per class, a list of (owner, points (m, 3)) (see :func:`by_owner`): world points
        (owner -1) or points in body ``owner``'s frame, placed with ``frames[owner]``
    region : Region about the frame's z axis (:func:`cull_region`), or None
    index : optional :class:`PointIndex` of ``grouped``: with a region, only the world points
        within a ball holding the region are moved into the frame (the same points, in the same
        order, as without it)
    returns (points (p, 3), class index (p,)), and with ``owners`` the owner of each point (p,)
    """
    inv = invert(frames[-1])
    if region is not None:
        rho_lo, rho_hi, z_lo, z_hi = region
        if index is not None:
            z_mid = 0.5 * (z_lo + z_hi)
            centre = (frames[-1] @ np.array([0.0, 0.0, z_mid, 1.0]))[:3]
            reach = math.hypot(rho_hi, 0.5 * (z_hi - z_lo)) * (1.0 + 1e-9) + 1e-9
    out, cls_ids, own = [], [], []
    for ci, parts in enumerate(grouped):
        for pi, (j, pts) in enumerate(parts):
            t = inv if j < 0 else inv @ frames[j]
            if region is not None and index is not None and j < 0:
                pts = index.near(ci, pi, centre, reach)
            local = pts @ t[:3, :3].T + t[:3, 3]
            if region is not None:
                rho2 = local[:, 0] ** 2 + local[:, 1] ** 2
                keep = (local[:, 2] >= z_lo) & (local[:, 2] <= z_hi) & (rho2 <= rho_hi**2) & (rho2 >= rho_lo**2)
                local = local[keep]
            out.append(local)
            cls_ids.append(np.full(len(local), ci, dtype=np.int64))
            own.append(np.full(len(local), j, dtype=np.int64))
    if not out:
        return (np.zeros((0, 3)), np.zeros(0, np.int64)) + ((np.zeros(0, np.int64),) if owners else ())
    found = np.concatenate(out), np.concatenate(cls_ids)
    return found + (np.concatenate(own),) if owners else found


class PointIndex:
    """k-d trees of the world points of :func:`by_owner`'s groups (made on first use), for
    :func:`gather_points`: ``near(class, part, centre, radius)`` is the part's points within
    ``radius`` of ``centre``, in their order."""

    MIN_POINTS = 4096  # smaller parts are moved whole (the search costs more than moving them)

    def __init__(self, grouped) -> None:
        self._grouped = grouped
        self._trees: dict = {}

    def near(self, ci: int, pi: int, centre, radius: float) -> np.ndarray:
        pts = self._grouped[ci][pi][1]
        if len(pts) < self.MIN_POINTS:
            return pts
        tree = self._trees.get((ci, pi))
        if tree is None:
            from scipy.spatial import cKDTree

            tree = self._trees[(ci, pi)] = cKDTree(pts)
        idx = np.asarray(tree.query_ball_point(centre, radius), dtype=np.int64)
        idx.sort()
        return pts[idx]


def reduced_centres(j: int, cells, reps, lower, widths) -> np.ndarray:
    """Joint j's values at the centres of its reduced cells ``cells`` (indices into
    ``reps[j]``, the grid cells the build keeps for joint j; ``lower``, ``widths``: the grid's
    lower limits and cell widths per joint; :func:`levels.cell_centres`)."""
    return cell_centres(lower[j], widths[j], reps[j][cells])


def free_parents(free_red) -> np.ndarray:
    """The flat indices (into ``free_red.shape[:-1]``) of the parents with at least one free row,
    for ``free_red`` the (reduced prefix...) free cells of levels 1 … k-1 (k >= 2)."""
    return np.flatnonzero(free_red.reshape(-1, free_red.shape[-1]).any(axis=1))


def parent_cells(ids, parents_shape, reps, lower, widths) -> tuple[np.ndarray, np.ndarray]:
    """The parents of a level's rows: reduced cells of joints 1 … k - 2 given by their flat
    indices ``ids`` into ``parents_shape``. Returns their (b, k - 2) int cell indices and the
    (b, k - 2) float joint values at the cells' centres (:func:`reduced_centres`)."""
    m = len(parents_shape)
    if m:
        idx = np.array(np.unravel_index(ids, parents_shape)).reshape(m, -1).T
    else:
        idx = np.zeros((len(ids), 0), dtype=np.int64)
    qp = (
        np.column_stack([reduced_centres(j, idx[:, j], reps, lower, widths) for j in range(m)])
        if m
        else np.zeros((len(ids), 0))
    )
    return idx, qp


def estimate_row_points(chain, level: Level, samples, free_red, reps, lower, res, *, n_parents: int = 8) -> float:
    """Mean number of obstacle points a row of this level sees after culling, from a few
    parents spread over the free ones (an upper bound: binning drops more)."""
    if level.k == 1:
        return float(len(gather_points(by_owner(samples), chain.base[None], None)[0]))
    ids = free_parents(free_red)
    if len(ids) == 0:
        return 0.0
    ids = ids[np.linspace(0, len(ids) - 1, min(n_parents, len(ids))).astype(int)]
    _, qp = parent_cells(ids, free_red.shape[:-1], reps, lower, cell_widths(chain.lower, chain.upper, res))
    return row_points(chain, level, samples, qp)


def row_points(chain, level: Level, samples, parent_q) -> float:
    """Mean number of obstacle points a row of level k >= 2 sees after culling, over parents
    given by their (b, k - 2) joint values ``parent_q``."""
    grouped = by_owner(samples)
    region = cull_region(chain, level)
    frames = forward(chain.base, sub_table(chain.dh, level.k - 2), np.asarray(parent_q, dtype=float))
    return float(np.mean([len(gather_points(grouped, frames[b], region)[0]) for b in range(len(frames))]))


def _group_candidates(cands: list[Candidate], chain, level: Level) -> list[Target]:
    """Containment candidates grouped by obstacle, one :class:`Target` each, in the order of
    their obstacles' first candidates."""
    if not cands:
        return []
    tk = chain.dh.joint_transform(level.k - 1, level.variable)
    groups: dict = {}
    for cand in cands:
        key = (cand.owner, id(cand.shape), id(cand.pose))
        groups.setdefault(key, (cand.owner, cand.shape, cand.pose, cand.radius, []))[4].append(cand.refs)
    out = []
    for j, shape, pose, radius, refs in groups.values():
        r = np.concatenate(refs)
        pk = np.einsum("nij,rj->nri", tk[:, :3, :3], r) + tk[:, None, :3, 3]  # (N_k, e, 3)
        if level.prismatic:  # x, y and the z range each reference point sweeps
            rings = np.stack([pk[0, :, 0], pk[0, :, 1], pk[:, :, 2].min(0), pk[:, :, 2].max(0)], axis=1)
        else:  # radius and height of each reference point's circle about axis k
            rings = np.stack([np.hypot(pk[0, :, 0], pk[0, :, 1]), pk[0, :, 2]], axis=1)
        out.append(Target(owner=j, shape=shape, pose=pose, radius=radius, refs=pk.reshape(-1, 3), rings=rings))
    return out
