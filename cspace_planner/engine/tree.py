"""The level tree: certified C-space maps of chains with more joints than a dense grid holds.

Level k of the method (docs/design.md, "The level tree") is a table over the prefix cells
(i_1 … i_k); a colliding prefix has no children. The first ``dense`` levels are one dense
bit grid, built eagerly exactly as a dense map's levels are (``build.run_levels``). Each
deeper level k is planned once (``build.deep_level``: bins, profiles, spectra) and its rows
are computed when a query first reaches them, by the same FFT row machinery, and memoised.

The unit of work and storage is a *row*: a prefix (i_1 … i_{k-1}) free through level k - 1
and its N_k bits "free through level k" of the cells (i_1 … i_{k-1}, i_k), computed when a query
first reaches it (rows missing together are evaluated in one batch, grouped by their parent
i_1 … i_{k-2}). A configuration is free when its cell is free at the dense levels and in the row
of every deeper level on its path; every bit is certified as a dense map's is (the prefix motion
of all k - 1 earlier joints within their cells is covered at level k), so a free cell is free
throughout.

Memory: rows are memoised up to ``memory_limit`` bytes (each counted with ROW_OVERHEAD for its
Python objects); past it, a row that is computed answers the query that asked for it and is not
kept (``stats`` counts these). ``deepen`` computes every row down to a given level at once (the
eager mode).

Compiled lookups: with the ``gridcheck`` extension built, the tree's dense bits and memoised rows
are also held in C (``_gridcheck.TreeRows``, :meth:`LevelTree.compiled_rows`), and ``is_free`` and
the OMPL checkers descend the tree there (:meth:`LevelTree.compiled_lookup`): a lookup whose rows
are memoised runs without a Python frame; a missing row is asked of the tree (``_row``), which
computes it, counts the miss and memoises it. ``_rows`` stays the source of truth (files, stats,
the memory limit): every row enters through one method (``_keep``), which puts it in both, so a
row the memory limit drops is held by neither. The lookups answered in C are counted there and
added into ``stats`` when it is read. Without the extension, or with it switched off
(:mod:`cspace_planner.backend`), the same lookups run in Python with the same answers.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike

from .. import backend
from ..errors import BuildError
from ..io.atomic import atomic_write
from ..io.mapfile import jsonable, tree_bytes
from ..model.geometry import TWO_PI
from .cmap import COMPILED_MAX_JOINTS, cell_of_values

NODE_BATCH = 2048  # parents (i_1 … i_{k-2}) evaluated in one call when many rows are missing
ROW_OVERHEAD = 200  # bytes counted per memoised row beyond its bits: its key, array and dict entry
_CHUNK = 8192  # configurations per block of is_free_batch
_KEY_SPACE = 1 << 62  # the compiled rows key a prefix by its linear index: prefix grids up to this many cells


class LevelTree:
    """A certified C-space map stored as a tree of levels, deepened lazily (:func:`build_tree`).

    It answers the questions a :class:`CSpaceMap` answers — ``is_free``, ``is_free_batch``,
    ``cell_of``, ``cell_center``, ``cell_bounds``, ``shape``, ``joint_names``, ``lower``,
    ``upper`` — and computes the rows a query reaches on first use. Build it with
    :func:`build_tree` (or ``build_cspace`` on a chain of more than MAX_JOINTS joints); it
    keeps the chain and scene it was built for, which its lazy rows are computed from.
    """

    def __init__(
        self, chain, scene, settings, dense_free, meta, memory_limit, plan_level, dense_level=None, envelopes=None
    ):
        self.chain, self.scene, self._settings = chain, scene, settings
        self._plan_level = plan_level  # k -> DeepLevel (build.deep_level with this tree's settings)
        self._make_envelopes = envelopes  # () -> envelope.Envelopes, called on first use; None: no envelope bits
        self._envelopes = None
        self._until = threading.local()  # .deadline: rows_until's, per thread
        self.joint_names = tuple(chain.joint_names)
        self.lower = settings.lower.copy()
        self.upper = settings.upper.copy()
        self.wrap = np.asarray(chain.wrap, dtype=bool).copy()
        for a in (self.lower, self.upper, self.wrap):
            a.flags.writeable = False
        self.dense = settings.dense
        self.meta = meta
        dense_free.flags.writeable = False
        self._dense = dense_free
        # the dense levels' labels: the first level each prefix cell collides at (0: free); None
        # when not known (a tree read from a file keeps the bits alone)
        self._dense_level = dense_level
        self._shape = tuple(int(v) for v in settings.res)
        self._scale = np.asarray(self._shape) / (self.upper - self.lower)
        self._grid = (
            tuple(self.lower.tolist()),
            tuple(self.upper.tolist()),
            tuple(self.wrap.tolist()),
            tuple(self._scale.tolist()),
            self._shape,
        )
        n = len(self._shape)
        self._rows = {k: {} for k in range(self.dense + 1, n + 1)}
        self._levels: dict = {}  # k -> build.DeepLevel, planned on first use
        self.memory_limit = int(memory_limit)
        self.saved_rows = 0  # the rows of the file last written or read (save, treefile.load_tree)
        self._memory = 0
        self._counts = {
            k: {
                "rows": 0,
                "calls": 0,
                "hits": 0,
                "misses": 0,
                "dropped": 0,
                "free": 0,
                "envelope": 0,
                "refused": 0,
                "time_s": 0.0,
            }
            for k in self._rows
        }
        self._native = None  # the compiled rows (compiled_rows), made on first use
        self._compiled = None  # the compiled lookup over them (compiled_lookup)
        self._lookup = None  # is_free's one-configuration lookup, made on first use

    # -- the grid -------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        """``(N_1, ..., N_n)`` — cells per joint."""
        return self._shape

    @property
    def ndim(self) -> int:
        """n — the number of joints."""
        return len(self._shape)

    @property
    def cell_size(self) -> np.ndarray:
        """(n,) float — cell widths, rad or m."""
        return (self.upper - self.lower) / np.asarray(self._shape)

    @property
    def dense_free(self) -> np.ndarray:
        """(N_1, ..., N_dense) bool, read-only — the dense levels: True where the prefix cell is
        free at every level up to ``dense``."""
        return self._dense

    @property
    def dense_labels(self) -> np.ndarray | None:
        """(N_1, ..., N_dense) uint8 or None — the dense levels' labels: the first level each
        prefix cell collides at (0: free); None when not known (a tree read from a file keeps
        the bits alone)."""
        return self._dense_level

    def cell_of(self, q: ArrayLike) -> tuple[int, ...] | None:
        """Cell index of configuration ``q`` (n values; continuous joints mod 2π); None outside
        the limits or not finite. ValueError when ``q`` does not hold n values."""
        q = np.asarray(q, dtype=float).reshape(self.ndim)
        return cell_of_values(q.tolist(), *self._grid)

    def cell_center(self, index: Sequence[int] | np.ndarray) -> np.ndarray:
        """(n,) float — the configuration at the centre of a cell."""
        return self.lower + (np.asarray(index, dtype=float) + 0.5) * self.cell_size

    def cell_bounds(self, index: Sequence[int] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` — the closed box of a cell."""
        lo = self.lower + np.asarray(index, dtype=float) * self.cell_size
        return lo, lo + self.cell_size

    # -- queries --------------------------------------------------------------
    def is_free(self, q: ArrayLike) -> bool:
        """Whether configuration ``q`` lies in a certified-free cell (computing the rows its
        path through the tree reaches); False outside the limits or not finite. ValueError
        when ``q`` does not hold n values.

        One call of the compiled lookup (:meth:`compiled_lookup`) when the extension is built
        and switched on when the tree is first asked, else :func:`cell_of_values` and
        :meth:`cell_free` in Python; the same answers."""
        lookup = self._lookup or self._make_lookup()
        kind = type(q)
        if kind is list or kind is tuple or (kind is np.ndarray and q.ndim == 1):
            try:
                return lookup(*(q.tolist() if kind is np.ndarray else q))
            except TypeError:
                pass  # not n numbers (or numbers as strings): cell_of says what is wrong
        cell = self.cell_of(q)
        return cell is not None and self.cell_free(cell)

    def _make_lookup(self):
        """``lookup(q_1, ..., q_n) -> bool``: :meth:`compiled_lookup` when the ``gridcheck``
        extension is built and switched on (:mod:`cspace_planner.backend`), else the same
        float operations and descent in Python. TypeError for another number of values or a
        value that is not a number."""
        lookup = self.compiled_lookup() if backend.active("gridcheck") is not None else None
        if lookup is None:
            n, grid, cell_free = self.ndim, self._grid, self.cell_free

            def lookup(*q) -> bool:
                if len(q) != n:
                    raise TypeError("expected %d joint values" % n)
                cell = cell_of_values(q, *grid)
                return cell is not None and cell_free(cell)

        self._lookup = lookup
        return lookup

    def compiled_rows(self):
        """The tree's bits held in C (``_gridcheck.TreeRows``, made once, on first use): the dense
        levels' bits and every memoised row, kept in step with :meth:`rows` (a row that is
        kept enters both); a row it does not hold is asked of the tree, which computes it.
        ``rows.get(k, prefix)`` reads a held row, ``rows.count(k)`` counts them. None when the
        extension is not built (whatever the switch), the tree has more than
        COMPILED_MAX_JOINTS joints, or its prefix cells are too many to key."""
        ext = backend.extension("gridcheck")
        if (
            self._native is None
            and ext is not None
            and self.ndim <= COMPILED_MAX_JOINTS
            and math.prod(self._shape[:-1]) <= _KEY_SPACE
        ):
            table = bytes(np.ascontiguousarray(self._dense, dtype=bool).reshape(-1).view(np.uint8))
            native = ext.TreeRows(self._shape, self.dense, table, self._row)
            for k, store in self._rows.items():
                for prefix, row in store.items():
                    native.insert(k, prefix, row)
            self._native = native
        return self._native

    def compiled_lookup(self):
        """The compiled lookup of this tree (``_gridcheck.Grid`` over :meth:`compiled_rows`, one
        per tree, shared by :meth:`is_free`; the OMPL checkers take its state twins):
        ``lookup(q_1, ..., q_n) -> bool``, :meth:`is_free` of n joint values. None when there are
        no compiled rows. Callers that honour the backend switch ask
        :func:`cspace_planner.backend.active` first."""
        if self._compiled is None:
            rows = self.compiled_rows()
            if rows is not None:
                grid = backend.extension("gridcheck").Grid
                self._compiled = grid(self.lower, self.upper, self._shape, self.wrap, rows)
        return self._compiled

    def cell_free(self, cell: Sequence[int]) -> bool:
        """Whether the cell ``cell`` (n ints within the grid) is certified free."""
        return self.refusing_level(cell) is None

    def refusing_level(self, cell: Sequence[int]) -> int | None:
        """The first level at which the cell ``cell`` collides (None: the cell is free). At the
        dense levels, the level of the labels when the tree has them, else the last dense
        level (the first level that refuses is then somewhere from 1 to ``dense``)."""
        cell = tuple(int(i) for i in cell)
        d = self.dense
        if not self._dense[cell[:d]]:
            label = int(self._dense_level[cell[:d]]) if self._dense_level is not None else 0
            return label if 0 < label <= d else d
        for k in range(d + 1, self.ndim + 1):
            if not self._row(k, cell[: k - 1])[cell[k - 1]]:
                return k
        return None

    def is_free_batch(self, Q: ArrayLike) -> np.ndarray:
        """:meth:`is_free` of (m, n) configurations: (m,) bool. The rows the batch reaches
        are computed together, a few thousand parents per call. ValueError when ``Q`` is not
        of shape (m, n)."""
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.ndim:
            raise ValueError("Q must have shape (m, %d), got %s" % (self.ndim, Q.shape))
        out = np.zeros(len(Q), dtype=bool)
        for s in range(0, len(Q), _CHUNK):
            out[s : s + _CHUNK] = self._batch(Q[s : s + _CHUNK])
        return out

    def cells_of(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(cells (m, n) int64, inside (m,) bool)`` of (m, n) configurations: the cell of each
        (by the float operations of :meth:`cell_of`), and whether it lies within the limits."""
        q = np.array(Q, dtype=float)
        w = self.wrap
        if w.any():
            with np.errstate(invalid="ignore"):
                q[:, w] = self.lower[w] + np.mod(q[:, w] - self.lower[w], TWO_PI)
        with np.errstate(invalid="ignore"):
            inside = np.all((q >= self.lower) & (q <= self.upper), axis=1)
            raw = np.floor((np.where(inside[:, None], q, self.lower) - self.lower) * self._scale)
        cells = np.minimum(raw.astype(np.int64), np.asarray(self._shape) - 1)
        return cells, inside

    def _batch(self, Q):
        cells, alive = self.cells_of(Q)
        d = self.dense
        alive &= self._dense[tuple(cells[:, :d].T)]
        for k in range(d + 1, self.ndim + 1):
            rows = np.flatnonzero(alive)
            if len(rows) == 0:
                break
            prefixes, inverse = np.unique(cells[rows, : k - 1], axis=0, return_inverse=True)
            inverse = inverse.reshape(-1)
            keys = [tuple(p) for p in prefixes.tolist()]
            store = self._rows[k]
            missing = [key for key in keys if key not in store]
            computed = self._compute(k, missing) if missing else {}
            table = np.array([store[key] if key in store else computed[key] for key in keys], dtype=bool)
            counts = self._counts[k]
            counts["hits"] += len(keys) - len(missing)
            counts["misses"] += len(missing)
            alive[rows] = table[inverse, cells[rows, k - 1]]
        return alive

    # -- the lazy rows ----------------------------------------------------------
    def _row(self, k: int, prefix: tuple) -> np.ndarray:
        """The (N_k,) bool row of level k under ``prefix`` (k - 1 cell indices, free through
        level k - 1), computed and memoised on first use."""
        row = self._rows[k].get(prefix)
        counts = self._counts[k]
        if row is not None:
            counts["hits"] += 1
            return row
        deadline = getattr(self._until, "deadline", None)
        if deadline is not None and time.perf_counter() >= deadline:
            counts["refused"] += 1  # not computed, not kept: the cells under it count as not free
            return np.zeros(self._shape[k - 1], dtype=bool)
        counts["misses"] += 1
        return self._compute(k, [prefix])[prefix]

    @contextmanager
    def rows_until(self, deadline: float | None) -> Iterator[None]:
        """Within the block, in this thread, a single lookup (``is_free``, ``cell_free``, the OMPL
        checkers) that needs a missing row past ``deadline`` (a ``time.perf_counter()`` value;
        None: no deadline) is answered "not free" without computing it (counted in ``stats`` as
        ``refused``; nothing is kept, so the same lookup later computes the row). ``plan`` runs
        its planner so: past its time limit a check ends at the next missing row."""
        before = getattr(self._until, "deadline", None)
        self._until.deadline = deadline
        try:
            yield
        finally:
            self._until.deadline = before

    def prefix_free(self, k: int, prefix: tuple) -> bool:
        """Whether the prefix cell (i_1 … i_k) (``prefix``, k ints) is free through level k."""
        if k == self.dense:
            return bool(self._dense[prefix])
        return bool(self._row(k, prefix[:-1])[prefix[-1]])

    def _level(self, k: int):
        lv = self._levels.get(k)
        if lv is None:
            lv = self._levels[k] = self._plan_level(k)
        return lv

    def _compute(self, k: int, prefixes: list) -> dict:
        """The rows of level k under ``prefixes`` (tuples of k - 1 cell indices), evaluated by
        parent (i_1 … i_{k-2}), NODE_BATCH parents per call; memoised while the memory limit
        allows. Returns them."""
        t0 = time.perf_counter()
        counts = self._counts[k]
        by_parent: dict = {}
        for prefix in prefixes:
            by_parent.setdefault(prefix[:-1], []).append(prefix[-1])
        parents = list(by_parent)
        out = {}
        for s in range(0, len(parents), NODE_BATCH):
            part = parents[s : s + NODE_BATCH]
            mask = np.zeros((len(part), self._shape[k - 2]), dtype=bool)
            for r, parent in enumerate(part):
                cells = np.array(by_parent[parent], dtype=np.int64)
                mask[r, cells] = [self.prefix_free(k - 1, parent + (int(i),)) for i in cells]
            free = self._evaluate(k, part, mask)
            counts["calls"] += 1
            for r, parent in enumerate(part):
                for i in by_parent[parent]:
                    row = free[r, i].copy()
                    row.flags.writeable = False
                    out[parent + (i,)] = row
                    counts["rows"] += 1
                    counts["free"] += int(row.sum())
                    counts["envelope"] += self._has_envelope(k - 1, parent + (i,))
                    if self._memory + self.row_bytes(k) <= self.memory_limit:
                        self._keep(k, parent + (i,), row)
                    else:
                        counts["dropped"] += 1
        counts["time_s"] += time.perf_counter() - t0
        return out

    def _evaluate(self, k: int, part: list, mask: np.ndarray) -> np.ndarray:
        """(P, N_{k-1}, N_k) bool — "free through level k" of the rows ``mask`` (P, N_{k-1}) of
        the parents ``part`` (prefix cells free through level k - 1; False elsewhere), evaluated
        in one call. A row whose prefix cell has an envelope bit (``engine.envelope``: body k
        and every later one reach no obstacle below it) skips the FFT evaluation; its
        self-collision tables are read as for any row."""
        lv = self._level(k)
        n_k = self._shape[k - 1]
        idx = np.array(part, dtype=np.int64).reshape(len(part), k - 2)
        if lv.rows is None:
            free = np.repeat(mask[:, :, None], n_k, axis=2) & (not lv.constant)
        else:
            fft = mask & ~self._enveloped(k, part, mask)
            free = np.repeat(mask[:, :, None], n_k, axis=2)
            if fft.any():
                parent_q = self.lower[: k - 2] + (idx + 0.5) * self.cell_size[: k - 2]
                hit, _ = lv.rows.evaluate_parents(parent_q, fft, self.lower, np.asarray(self._shape))
                free &= ~hit
        if lv.near:  # body k against earlier bodies: tables keyed by the joints between
            p_idx, i_idx = np.nonzero(mask)
            for table in lv.near:
                keys = np.c_[idx[p_idx, table.j :], i_idx]
                free[p_idx, i_idx] &= ~table.rows(keys)
        return free

    def _enveloped(self, k: int, part: list, mask: np.ndarray) -> np.ndarray:
        """(P, N_{k-1}) bool — the rows of ``mask`` whose prefix cell (level k - 1) has an
        envelope bit; counted in ``stats`` (``envelope``) when the rows are computed."""
        env = np.zeros(mask.shape, dtype=bool)
        if self._make_envelopes is None:
            return env
        if self._envelopes is None:
            self._envelopes = self._make_envelopes()
        if k - 1 not in self._envelopes.levels:
            return env
        free = self._envelopes.free
        for r, i in zip(*np.nonzero(mask)):
            env[r, i] = free(k - 1, part[r] + (int(i),))
        return env

    def _has_envelope(self, level: int, prefix: tuple) -> bool:
        env = self._envelopes
        return env is not None and env.held(level, prefix)

    @property
    def envelopes(self):
        """The tree's envelope bits (``engine.envelope.Envelopes``), made on first use; None when
        the tree has none (a tree made without them)."""
        if self._envelopes is None and self._make_envelopes is not None:
            self._envelopes = self._make_envelopes()
        return self._envelopes

    def recompute(self, k: int, prefix: tuple) -> np.ndarray:
        """The row of level k under ``prefix`` computed afresh (not memoised, not counted):
        what a loaded file's stored row is compared with."""
        prefix = tuple(int(i) for i in prefix)
        mask = np.zeros((1, self._shape[k - 2]), dtype=bool)
        mask[0, prefix[-1]] = self.prefix_free(k - 1, prefix)
        return self._evaluate(k, [prefix[:-1]], mask)[0, prefix[-1]]

    def deepen(self, levels: int, progress: Callable[[int, int, int], object] | None = None) -> None:
        """Compute every row of the levels dense + 1 … ``levels`` whose prefix is free (the
        eager mode, for a scene that will be queried many times); ``progress(level, done,
        total)`` after each batch. BuildError for a level outside dense … n."""
        if (
            isinstance(levels, bool)
            or not isinstance(levels, (int, np.integer))
            or not self.dense <= levels <= self.ndim
        ):
            raise BuildError("levels must be an integer from %d to %d, got %r" % (self.dense, self.ndim, levels))
        for k in range(self.dense + 1, int(levels) + 1):
            store = self._rows[k]
            todo = [p for p in self._free_prefixes(k) if p not in store]
            step = NODE_BATCH * 8
            for s in range(0, len(todo), step):
                self._compute(k, todo[s : s + step])
                if progress is not None:
                    progress(k, min(s + step, len(todo)), len(todo))

    def _free_prefixes(self, k: int) -> list:
        """The prefixes (i_1 … i_{k-1}) free through level k - 1: the rows level k has."""
        if k - 1 == self.dense:
            return [tuple(c) for c in np.argwhere(self._dense).tolist()]
        out = []
        for prefix, row in list(self._rows[k - 1].items()):
            out.extend(prefix + (int(i),) for i in np.flatnonzero(row))
        return out

    # -- the rows it holds ------------------------------------------------------
    def rows(self, k: int) -> dict:
        """The memoised rows of level k (dense < k <= n): a read-only view ``{prefix (k - 1
        ints): (N_k,) bool "free through level k"}``."""
        return MappingProxyType(self._rows[k])

    def adopt(self, k: int, prefix: tuple, row: np.ndarray) -> None:
        """Keep ``row`` as the row of level k under ``prefix`` (a file's rows, read back by
        ``engine.treefile.load_tree``, which checks them first); counted in memory."""
        row = np.array(row, dtype=bool).reshape(self._shape[k - 1])
        row.flags.writeable = False
        self._keep(k, prefix, row)

    def _keep(self, k: int, prefix: tuple, row: np.ndarray) -> None:
        """The one place a row enters the tree (computed, deepened, adopted from a file): memoised
        in ``_rows`` (counted in memory when new) and in the compiled rows when they exist, so
        the two hold the same rows."""
        store = self._rows[k]
        if prefix not in store:
            self._memory += self.row_bytes(k)
        store[prefix] = row
        if self._native is not None:
            self._native.insert(k, prefix, row)

    def row_bytes(self, k: int) -> int:
        """Bytes counted for one memoised row of level k: its N_k bits (a byte each) and ROW_OVERHEAD."""
        return self._shape[k - 1] + ROW_OVERHEAD

    def row_count(self) -> int:
        """The number of memoised rows, all levels together."""
        return sum(len(store) for store in self._rows.values())

    def to_bytes(self) -> bytes:
        """The level-tree file's bytes (``io.mapfile.tree_bytes``, format version 4): the grid,
        the build record, the dense levels' bits and every memoised row. MapError when
        ``meta`` holds something that is not JSON data."""
        header = {
            "joint_names": list(self.joint_names),
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "shape": list(self.shape),
            "wrap": self.wrap.tolist(),
            "dense_levels": self.dense,
            "meta": jsonable(dict(self.meta, file=None), "LevelTree.to_bytes"),
        }
        levels = []
        for k, store in self._rows.items():
            keys = sorted(store)
            kb = np.array(keys, dtype="<i4").reshape(len(keys), k - 1).tobytes()
            bits = np.array([store[key] for key in keys], dtype=bool).reshape(len(keys), self._shape[k - 1])
            levels.append((k, kb, np.packbits(bits, axis=1).tobytes(), len(keys)))
        return tree_bytes(header, np.packbits(self._dense.reshape(-1)).tobytes(), levels)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the tree file (:meth:`to_bytes`) to ``path`` atomically: a reader, or a second
        writer, sees one complete file or the other, never a mixture. Returns ``path``."""
        path = Path(path)
        count = self.row_count()
        atomic_write(path, self.to_bytes())
        self.saved_rows = count
        return path

    # -- what it holds ----------------------------------------------------------
    @property
    def memory(self) -> int:
        """Bytes counted for the memoised rows (their bits and ROW_OVERHEAD each)."""
        return self._memory

    @property
    def stats(self) -> dict:
        """Build statistics of the dense levels (as a dense map's, ``levels``) and, per deeper
        level (``tree``): rows computed and evaluation calls, hits and misses of row lookups,
        rows computed but not kept (memory limit), free cells among the rows computed, rows
        computed under an envelope bit (``envelope``: no FFT evaluation), lookups that found
        their row missing past a deadline (``refused``, :meth:`rows_until`), rows kept, bytes
        counted and seconds spent; ``envelopes``: per level l with envelope bits, the prefix
        cells tested and those found free."""
        tree = []
        compiled = self._native.hits() if self._native is not None else (0,) * len(self._counts)
        for (k, c), c_hits in zip(self._counts.items(), compiled):
            store = self._rows[k]
            tree.append(
                dict(
                    c,
                    hits=c["hits"] + c_hits,  # the lookups answered in C count as the Python ones do
                    level=k,
                    joint=self.joint_names[k - 1],
                    kept=len(store),
                    bytes=len(store) * self.row_bytes(k),
                )
            )
        env = self._envelopes
        envelopes = [
            {"level": lev, "tested": env.tested[lev], "free": env.free_count[lev]}
            for lev in (env.levels if env else ())
        ]
        return dict(
            self.meta.get("stats", {}),
            tree=tree,
            envelopes=envelopes,
            memory=self._memory,
            memory_limit=self.memory_limit,
        )

    @property
    def free_fraction(self) -> float:
        """An estimate of the fraction of free cells: the dense levels' exact fraction times,
        per deeper level, the fraction of cells left free in the rows computed so far (rows
        reached by queries are not a uniform sample: near obstacles they are more often
        colliding). 1 per level where no row was computed yet."""
        f = float(self._dense.mean())
        for k in self._rows:
            c = self._counts[k]
            if c["rows"]:
                f *= c["free"] / (c["rows"] * self._shape[k - 1])
        return f
