"""The C-space map: a dense n-D bitmap of certified-free cells over joint limits.

``CSpaceMap`` owns the grid (limits, cell counts, wrap-around of continuous
joints), the free bits, and their file format. It knows nothing about robots
or obstacles beyond the content hashes recorded when it was built.
"""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


class CSpaceMap:
    """Boolean grid of certified-free cells.

    free : (N_1, ..., N_n) bool — True where every configuration in the cell is
        collision-free
    joint_names : sequence of n str
    lower, upper : (n,) float — the joint limits the cells tile, rad or m
    wrap : (n,) bool — continuous joints (SO(2) topology: q is taken mod 2 pi
        into [lower, lower + 2 pi), and the last cell neighbours the first)
    level : (N_1, ..., N_n) uint8, optional — 0 where free, else the number k of
        the first body (1-based level; 0 for the fixed base is stored as 255)
        found in collision, for display
    meta : dict — build settings, hashes and statistics (JSON-serialisable)
    """

    def __init__(self, free, joint_names, lower, upper, *, wrap=None, level=None, meta=None):
        free = np.asarray(free, dtype=bool)
        n = free.ndim
        self.free = free
        self.joint_names = tuple(joint_names)
        self.lower = np.asarray(lower, dtype=float).reshape(n)
        self.upper = np.asarray(upper, dtype=float).reshape(n)
        self.wrap = np.zeros(n, bool) if wrap is None else np.asarray(wrap, dtype=bool).reshape(n)
        self.level = level
        self.meta = dict(meta or {})
        if len(self.joint_names) != n:
            raise ValueError("joint_names has %d entries for a %d-D grid" % (len(self.joint_names), n))
        if np.any(self.upper <= self.lower):
            raise ValueError("every upper limit must exceed its lower limit")
        self._prepare()

    def _prepare(self) -> None:
        shape = np.asarray(self.free.shape)
        self._scale = shape / (self.upper - self.lower)  # cells per unit
        self._strides = np.array([int(np.prod(shape[k + 1:])) for k in range(len(shape))], dtype=np.int64)
        self._flat = np.ascontiguousarray(self.free).reshape(-1)

    # -- grid -------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        return self.free.shape

    @property
    def ndim(self) -> int:
        return self.free.ndim

    @property
    def cell_size(self) -> np.ndarray:
        """(n,) float — cell widths, rad or m."""
        return (self.upper - self.lower) / np.asarray(self.shape)

    @property
    def free_fraction(self) -> float:
        return float(self.free.mean())

    def _wrapped(self, q: np.ndarray) -> np.ndarray:
        if self.wrap.any():
            q = np.array(q, dtype=float, copy=True)
            w = self.wrap
            q[..., w] = self.lower[w] + np.mod(q[..., w] - self.lower[w], TWO_PI)
        return q

    def cell_of(self, q) -> tuple[int, ...] | None:
        """Cell index of configuration ``q`` ((n,) URDF joint values); None outside the limits."""
        q = self._wrapped(np.asarray(q, dtype=float).reshape(self.ndim))
        t = (q - self.lower) * self._scale
        idx = np.floor(t).astype(np.int64)
        shape = np.asarray(self.shape)
        # the upper limit itself belongs to the last cell
        idx = np.where((q == self.upper), shape - 1, idx)
        if np.any(idx < 0) or np.any(idx >= shape) or not np.all(np.isfinite(q)):
            return None
        return tuple(int(i) for i in idx)

    def cell_center(self, index) -> np.ndarray:
        """(n,) float — configuration at the centre of cell ``index``."""
        idx = np.asarray(index, dtype=float)
        return self.lower + (idx + 0.5) * self.cell_size

    def cell_bounds(self, index) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` (n,) float — the closed box of cell ``index``."""
        idx = np.asarray(index, dtype=float)
        lo = self.lower + idx * self.cell_size
        return lo, lo + self.cell_size

    # -- queries ----------------------------------------------------------
    def is_free(self, q) -> bool:
        """True when ``q`` ((n,) URDF joint values) lies in a certified-free cell."""
        idx = self.cell_of(q)
        return idx is not None and bool(self.free[idx])

    def is_free_batch(self, Q) -> np.ndarray:
        """(m,) bool for configurations ``Q`` of shape (m, n); outside the limits → False."""
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.ndim:
            raise ValueError("Q must have shape (m, %d), got %s" % (self.ndim, Q.shape))
        out = np.empty(len(Q), dtype=bool)
        step = 1 << 16
        shape = np.asarray(self.shape)
        for s in range(0, len(Q), step):
            q = self._wrapped(Q[s:s + step])
            t = (q - self.lower) * self._scale
            at_top = q == self.upper
            idx = np.floor(t)
            idx[at_top] -= 1.0
            inside = np.all((idx >= 0) & (idx < shape), axis=1)
            lin = np.clip(idx, 0, shape - 1).astype(np.int64) @ self._strides
            out[s:s + step] = self._flat[lin] & inside
        return out
