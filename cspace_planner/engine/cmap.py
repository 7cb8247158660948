"""The C-space map: a dense n-D bitmap of certified-free cells over joint limits.

``CSpaceMap`` owns the grid (limits, cell counts, wrap-around of continuous joints), the free
bits and the first-colliding-body labels, their lookups, and the checks of every value a map
is made from. It knows nothing about robots or obstacles beyond the content hashes recorded
when it was built. Its file's bytes (magic, version, header, payload, checksum) are written
and read back by :mod:`cspace_planner.io.mapfile`; ``save`` and ``load`` here check what they
hold: every header value goes through the constructor's checks before anything is allocated,
and against the resolution and joints the build's meta records.
"""

from __future__ import annotations

import math
import numbers
import os
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .. import backend
from ..errors import MapError
from ..io.atomic import atomic_write
from ..io.mapfile import inflate, is_real, jsonable, map_bytes, read_map_file
from ..model.geometry import TWO_PI

LIMIT_MAX = 1e6  # |joint limit| of a map, rad or m
MIN_CELL_WIDTH = 1e-9  # rad or m: narrower cells are below the resolution of the lookups' arithmetic
_CHUNK = 1 << 15  # states per block in is_free_batch: keeps the work arrays in cache
COMPILED_MAX_JOINTS = 8  # the most joints the compiled lookup (_gridcheck.Grid) takes


if TYPE_CHECKING:  # for the annotations only
    from ..model.chain import Chain
    from ..model.scene import Scene


class CSpaceMap:
    """Boolean grid of certified-free cells.

    The cells tile the joint limits: cell ``i`` of joint j is the closed interval
    ``[lower_j + i w_j, lower_j + (i + 1) w_j]``, ``w_j = (upper_j - lower_j) / N_j``.
    A map never changes: ``free`` is a read-only copy (an array that is already owned
    and read-only is adopted without one).

    Parameters
    ----------
    free : (N_1, ..., N_n) bool
        True where every configuration in the cell is collision-free (numbers that are
        all 0 or 1 are accepted).
    joint_names : sequence of n str
        Unique, non-empty.
    lower, upper : (n,) float
        The joint limits the cells tile, rad or m: finite, within ±LIMIT_MAX, lower <
        upper, cells at least MIN_CELL_WIDTH wide.
    wrap : (n,) bool, optional
        Continuous joints (SO(2) topology: q is taken mod 2π into
        ``[lower, lower + 2π)``, and the last cell neighbours the first); such a joint
        must span exactly 2π. Default: none.
    level : (N_1, ..., N_n) uint8, optional
        0 where free, else the number k of the first body found in collision (255: the
        fixed base), for display.
    meta : dict, optional
        Build settings, hashes and statistics (JSON-serialisable); the fields a map's
        users read back (margin, self_collision, locked, allowed_pairs, the digests,
        the typed fields of ``stats``) are checked.

    Raises
    ------
    MapError
        Naming the joint or field, for any argument that does not make a valid grid
        (checked before anything is allocated), including a grid with more cells than
        fit in this machine's memory.

    Examples
    --------
    >>> import numpy as np
    >>> from cspace_planner import CSpaceMap
    >>> free = np.ones((4, 8), dtype=bool)
    >>> free[0, :] = False
    >>> cmap = CSpaceMap(free, ["a", "b"], [0.0, -np.pi], [1.0, np.pi], wrap=[False, True])
    >>> cmap.shape, cmap.cell_size.tolist()
    ((4, 8), [0.25, 0.7853981633974483])
    >>> cmap.cell_of([0.1, 0.0]), cmap.is_free([0.1, 0.0]), cmap.is_free([0.6, 0.0])
    ((0, 4), False, True)
    >>> cmap.is_free([0.6, 2 * np.pi])  # b wraps
    True
    >>> cmap.is_free_batch(np.array([[0.6, 0.0], [2.0, 0.0], [np.nan, 0.0]])).tolist()
    [True, False, False]
    >>> CSpaceMap(free, ["a", "a"], [0.0, 0.0], [1.0, 1.0])
    Traceback (most recent call last):
    ...
    cspace_planner.errors.MapError: CSpaceMap: joint_names lists a joint twice: a, a
    """

    def __init__(
        self,
        free: ArrayLike,
        joint_names: Sequence[str],
        lower: ArrayLike,
        upper: ArrayLike,
        *,
        wrap: ArrayLike | None = None,
        level: ArrayLike | None = None,
        meta: dict | None = None,
    ) -> None:
        free = _bool_grid(free)
        grid = check_grid(joint_names, lower, upper, free.shape, wrap, meta)
        self.joint_names, self.lower, self.upper, self.wrap = grid.joint_names, grid.lower, grid.upper, grid.wrap
        self.meta = grid.meta
        self.level = _labels(level, free.shape)
        if free.flags.writeable or not free.flags.owndata:
            free = free.copy()  # the map is a snapshot of the caller's array
        free.flags.writeable = False
        self._free = free
        self._prepare()

    def _prepare(self) -> None:
        shape = np.asarray(self.free.shape)
        self._shape = shape
        self._scale = shape / (self.upper - self.lower)  # cells per unit
        # a copy padded with one "not free" cell on each side of every axis: out-of-limits
        # states land there after clipping, so lookups need no bounds test
        padded = np.zeros(tuple(shape + 2), dtype=bool)
        padded[tuple(slice(1, -1) for _ in shape)] = self.free
        self._padded = padded.reshape(-1)
        self._pstrides = np.array([int(np.prod(shape[k + 1 :] + 2)) for k in range(len(shape))], dtype=np.int64)
        self._offset = 1.0 - self.lower * self._scale  # t = q * scale + offset lies in [1, N + 1]
        self._bscale = self._scale * (1.0 - 2.0**-50)  # the upper limit lands just inside the last cell
        self._boffset = 1.0 - self.lower * self._bscale
        self._lookup = None  # is_free's one-configuration lookup, made on first use
        self._compiled = None  # the compiled lookup (_gridcheck.Grid), made on first use

    # -- grid -------------------------------------------------------------
    @property
    def free(self) -> np.ndarray:
        """(N_1, ..., N_n) bool, read-only — True where every configuration in the cell is
        collision-free. A map never changes (its lookups, compiled tables and component labels
        are computed once per map); build a new CSpaceMap for other cells."""
        return self._free

    @property
    def shape(self) -> tuple[int, ...]:
        """``(N_1, ..., N_n)`` — cells per joint."""
        return self.free.shape

    @property
    def ndim(self) -> int:
        """n — the number of joints (axes of the grid)."""
        return self.free.ndim

    @property
    def cell_size(self) -> np.ndarray:
        """(n,) float — cell widths, rad or m."""
        return (self.upper - self.lower) / np.asarray(self.shape)

    @property
    def free_fraction(self) -> float:
        """The fraction of cells that are free, in [0, 1]."""
        return float(self.free.mean())

    @property
    def stats(self) -> dict:
        """Build statistics: per level rows evaluated / pruned, points after culling, time."""
        return self.meta.get("stats", {})

    def _wrapped(self, q: np.ndarray) -> np.ndarray:
        if self.wrap.any():
            q = np.array(q, dtype=float, copy=True)
            w = self.wrap
            with np.errstate(invalid="ignore"):
                q[..., w] = self.lower[w] + np.mod(q[..., w] - self.lower[w], TWO_PI)
        return q

    def cell_of(self, q: ArrayLike) -> tuple[int, ...] | None:
        """Cell index of configuration ``q``; None outside the limits (or not finite).

        Parameters
        ----------
        q : (n,) float
            URDF joint values, rad or m (continuous joints taken mod 2π).

        Returns
        -------
        tuple of n int, or None
            Cells are closed boxes: the upper limit belongs to the last cell.

        Raises
        ------
        ValueError
            ``q`` does not hold n values.
        """
        q = self._wrapped(np.asarray(q, dtype=float).reshape(self.ndim))
        if not np.all(np.isfinite(q)) or np.any(q < self.lower) or np.any(q > self.upper):
            return None
        idx = np.minimum(np.floor((q - self.lower) * self._scale).astype(np.int64), self._shape - 1)
        return tuple(int(i) for i in np.maximum(idx, 0))

    def cell_center(self, index: Sequence[int] | np.ndarray) -> np.ndarray:
        """The configuration at the centre of a cell.

        Parameters
        ----------
        index : n int
            The cell.

        Returns
        -------
        (n,) float
            ``lower + (index + 1/2) * cell_size``, rad or m.

        Examples
        --------
        >>> from cspace_planner import CSpaceMap
        >>> CSpaceMap([[True, False]], ["a", "b"], [0.0, 0.0], [1.0, 2.0]).cell_center((0, 1)).tolist()
        [0.5, 1.5]
        """
        idx = np.asarray(index, dtype=float)
        return self.lower + (idx + 0.5) * self.cell_size

    def cell_bounds(self, index: Sequence[int] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The closed box of a cell.

        Parameters
        ----------
        index : n int
            The cell.

        Returns
        -------
        lo, hi : (n,) float
            Its lower and upper corners, rad or m.

        Examples
        --------
        >>> from cspace_planner import CSpaceMap
        >>> lo, hi = CSpaceMap([[True, False]], ["a", "b"], [0.0, 0.0], [1.0, 2.0]).cell_bounds((0, 1))
        >>> lo.tolist(), hi.tolist()
        ([0.0, 1.0], [1.0, 2.0])
        """
        idx = np.asarray(index, dtype=float)
        lo = self.lower + idx * self.cell_size
        return lo, lo + self.cell_size

    # -- queries ----------------------------------------------------------
    def is_free(self, q: ArrayLike) -> bool:
        """Whether a configuration lies in a certified-free cell.

        Parameters
        ----------
        q : (n,) float
            URDF joint values, rad or m (continuous joints taken mod 2π).

        Returns
        -------
        bool
            True in a free cell; False in a colliding cell, outside the limits or when ``q``
            is not finite.

        Raises
        ------
        ValueError
            ``q`` does not hold n values.

        Examples
        --------
        >>> from cspace_planner import CSpaceMap
        >>> cmap = CSpaceMap([[True, False]], ["a", "b"], [0.0, 0.0], [1.0, 2.0])
        >>> cmap.is_free([0.5, 0.5]), cmap.is_free([0.5, 1.5]), cmap.is_free([0.5, 2.5])
        (True, False, False)
        """
        lookup = self._lookup or self._make_lookup()
        kind = type(q)
        if kind is list or kind is tuple or (kind is np.ndarray and q.ndim == 1):
            try:
                return lookup(*(q.tolist() if kind is np.ndarray else q))
            except (TypeError, ValueError):
                pass  # not n numbers: cell_of says what is wrong
        idx = self.cell_of(q)
        return idx is not None and bool(self.free[idx])

    def _make_lookup(self):
        """``lookup(q_1, ..., q_n) -> bool``: :meth:`cell_of` and one read, in one call — the
        compiled ``_gridcheck.Grid`` (bits packed, as the OMPL checker uses it) when that extension
        is built and switched on (:mod:`cspace_planner.backend`), else the same float operations
        in Python. TypeError for another number of values or a value that is not a number."""
        lookup = self.compiled_lookup() if backend.active("gridcheck") is not None else None
        self._lookup = lookup = lookup or _python_lookup(self)
        return lookup

    def compiled_lookup(self):
        """The compiled ``_gridcheck.Grid`` of this map (one per map, shared by :meth:`is_free`
        and the OMPL checkers), or None when the extension is not built or the map has more
        than COMPILED_MAX_JOINTS joints. Callers that honour the backend switch ask
        :func:`cspace_planner.backend.active` first."""
        ext = backend.extension("gridcheck")
        if self._compiled is None and ext is not None and self.ndim <= COMPILED_MAX_JOINTS:
            table = bytes(np.ascontiguousarray(self.free).reshape(-1).view(np.uint8))
            self._compiled = ext.Grid(self.lower, self.upper, self.shape, self.wrap, table)
        return self._compiled

    def is_free_batch(self, Q: ArrayLike) -> np.ndarray:
        """:meth:`is_free` of many configurations at once.

        Parameters
        ----------
        Q : (m, n) float
            URDF joint values, rad or m.

        Returns
        -------
        (m,) bool
            True where the configuration lies in a free cell; False outside the limits and
            for NaN or inf.

        Raises
        ------
        ValueError
            ``Q`` is not of shape (m, n).

        Notes
        -----
        Vectorised, one axis at a time over cache-sized blocks: a multiply-add into cell
        units, a clamp into the padded grid (its border cells are "not free", so no bounds
        test is needed; NaN clamps to the border too), a truncation to the cell index, and
        one gather. The scale is shortened by 2^-50 so that the upper limit itself falls in
        the last cell (cells are closed); that moves cell boundaries by ~1e-13 of a cell,
        below the rounding of the float arithmetic itself.
        """
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.ndim:
            raise ValueError("Q must have shape (m, %d), got %s" % (self.ndim, Q.shape))
        n = self.ndim
        out = np.empty(len(Q), dtype=bool)
        itype = np.int32 if self._padded.size < 2**31 else np.int64
        size = min(_CHUNK, max(1, len(Q)))
        t, idx, lin = np.empty(size), np.empty(size, itype), np.empty(size, itype)
        scale, offset, top = self._bscale, self._boffset, self._shape + 1.5
        strides, flat, wrap, lower = self._pstrides, self._padded, self.wrap, self.lower
        for s in range(0, len(Q), _CHUNK):
            q = Q[s : s + _CHUNK]
            m = len(q)
            tt, ii, ll = t[:m], idx[:m], lin[:m]
            for j in range(n):
                if wrap[j]:
                    with np.errstate(invalid="ignore"):
                        np.mod(q[:, j] - lower[j], TWO_PI, out=tt)
                    tt *= scale[j]
                    tt += 1.0
                else:
                    np.multiply(q[:, j], scale[j], out=tt)
                    tt += offset[j]
                np.fmax(tt, 0.0, out=tt)
                np.fmin(tt, top[j], out=tt)
                if j == 0:
                    ll[...] = tt  # truncation is floor for t >= 0
                    if strides[0] != 1:
                        ll *= strides[0]
                else:
                    ii[...] = tt
                    if strides[j] != 1:
                        ii *= strides[j]
                    ll += ii
            np.take(flat, ll, out=out[s : s + m])
        return out

    # -- files ------------------------------------------------------------
    def to_bytes(self) -> bytes:
        """The map file's bytes.

        Returns
        -------
        bytes
            Format version 2 (see the module's docstring): magic, version, header length,
            the JSON header, the packed bits, the compressed labels, and a SHA-256 of all
            of it.

        Raises
        ------
        MapError
            ``meta`` holds something that is not JSON data.
        """
        bits = np.packbits(self.free.reshape(-1)).tobytes()
        labels = b"" if self.level is None else zlib.compress(np.ascontiguousarray(self.level).tobytes(), 6)
        header = {
            "joint_names": list(self.joint_names),
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "shape": list(self.shape),
            "wrap": self.wrap.tolist(),
            "meta": jsonable(self.meta, "CSpaceMap.to_bytes"),
        }
        return map_bytes(header, bits, labels)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the map file (:meth:`to_bytes`) to ``path``, atomically (a reader sees the old
        file or the new one, never part of it).

        Parameters
        ----------
        path : str or os.PathLike
            The file to write (its folder must exist).

        Returns
        -------
        Path
            ``path``.

        Raises
        ------
        MapError
            ``meta`` holds something that is not JSON data.
        OSError
            The file cannot be written.

        Examples
        --------
        >>> import tempfile, pathlib
        >>> from cspace_planner import CSpaceMap
        >>> cmap = CSpaceMap([[True, False]], ["a", "b"], [0.0, 0.0], [1.0, 2.0], meta={"margin": 0.01})
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     back = CSpaceMap.load(cmap.save(pathlib.Path(folder) / "m.cspace"))
        >>> back.free.tolist(), back.joint_names, back.meta["margin"]
        ([[True, False]], ('a', 'b'), 0.01)
        """
        path = Path(path)
        atomic_write(path, self.to_bytes())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, *, chain: Chain | None = None, scene: Scene | None = None) -> CSpaceMap:
        """Read a map written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The map file.
        chain, scene : Chain, Scene, optional
            When given, the map's recorded content hashes must match ``chain.digest()``
            and ``scene.digest()`` (and its joints the chain's), see :meth:`check_matches`.

        Returns
        -------
        CSpaceMap
            With ``meta["file"]`` set to ``str(path)``.

        Raises
        ------
        MapError
            Naming the file: missing or unreadable, not a regular file, truncated, padded,
            corrupted or not a map file, larger than its header's grid allows (refused
            before it is read), another format version, header values that do not make a
            valid grid (checked before the grid is allocated) or that disagree with the
            build record in its meta, labels that inflate beyond the grid, or hashes that
            do not match.
        """
        path = Path(path)
        header, grid, body, start = read_map_file(path, _check_shape)
        free_shape, sizes, meta = grid
        grid = check_grid(
            header["joint_names"], header["lower"], header["upper"], free_shape, header["wrap"], meta, where=str(path)
        )
        cells = math.prod(free_shape)
        n_bits, n_labels = sizes
        if n_bits != (cells + 7) // 8:
            raise MapError("%s: corrupted map header (%d bytes of bits for %d cells)" % (path, n_bits, cells))
        payload = body[start:]
        if len(payload) != n_bits + n_labels:
            raise MapError(
                "%s: corrupted map header (payload %d bytes, the header says %d)"
                % (path, len(payload), n_bits + n_labels)
            )
        free = np.unpackbits(np.frombuffer(payload, dtype=np.uint8, count=n_bits), count=cells).astype(bool)
        free.flags.writeable = False  # owned and read-only: the map adopts it without a copy
        level = None
        if n_labels:
            level = np.frombuffer(inflate(payload[n_bits:], cells, path), dtype=np.uint8).reshape(free_shape)
        cmap = cls(
            free.reshape(free_shape),
            grid.joint_names,
            grid.lower,
            grid.upper,
            wrap=grid.wrap,
            level=level,
            meta=grid.meta,
        )
        cmap.meta["file"] = str(path)
        if chain is not None or scene is not None:
            cmap.check_matches(chain=chain, scene=scene, where=str(path))
        return cmap

    def check_matches(self, *, chain: Chain | None = None, scene: Scene | None = None, where: str = "map") -> None:
        """Check that the map was built for this chain and this scene.

        Parameters
        ----------
        chain : Chain, optional
            Its content hash (``chain.digest()``) and joint names must be the map's; None is
            not checked.
        scene : Scene, optional
            Its content hash (``scene.digest()``) must be the map's; None is not checked.
        where : str
            Prefix of the error message (the file, say).

        Raises
        ------
        MapError
            Built for another robot model, other joints, or another scene.
        """
        check_digests(self.meta, self.joint_names, chain, scene, where)


def check_digests(meta: dict, joint_names, chain=None, scene=None, where: str = "map") -> None:
    """:meth:`CSpaceMap.check_matches` of a map's ``meta`` and joints (a level tree's too)."""
    if chain is not None:
        want = meta.get("robot_digest")
        if want != chain.digest():
            raise MapError(
                "%s: built for another robot model (robot hash %s..., this one %s...)"
                % (where, str(want)[:12], chain.digest()[:12])
            )
        if tuple(joint_names) != tuple(chain.joint_names):
            raise MapError(
                "%s: built for joints %s, the chain has %s"
                % (where, ", ".join(joint_names), ", ".join(chain.joint_names))
            )
    if scene is not None:
        want = meta.get("scene_digest")
        if want != scene.digest():
            raise MapError(
                "%s: built for another scene (scene hash %s..., this one %s...)"
                % (where, str(want)[:12], scene.digest()[:12])
            )


def memory_budget() -> int:
    """Bytes one map or one build may take: half of this machine's physical memory (8 GiB
    when it is unknown)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")) // 2
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def max_cells() -> int:
    """The most cells a map may have: a map holds about two bytes per cell (its bits and a
    padded copy), so no more than ``memory_budget()`` of them."""
    return memory_budget()


def _numbers(values, n, what, where) -> np.ndarray:
    """(n,) float from a sequence of n real numbers; MapError for anything else."""
    try:
        arr = np.asarray(values)
    except (ValueError, TypeError):
        raise MapError("%s: %s must be %d numbers, got %r" % (where, what, n, values)) from None
    if arr.dtype.kind not in "iuf" or arr.size != n or arr.ndim > 1:
        raise MapError("%s: %s must be %d numbers, got %r" % (where, what, n, values))
    return arr.astype(float).reshape(n)


def _check_shape(shape, where, stored: bool = True) -> tuple[int, ...]:
    """``shape`` as a tuple of int after checking it: n >= 1 axes of at least one cell each,
    with (when ``stored``) no more cells (padded copy included) than fit in memory."""
    shape = tuple(shape)
    if len(shape) < 1 or not all(
        isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in shape
    ):
        raise MapError("%s: the grid shape must be one or more cell counts, got %r" % (where, list(shape)))
    if any(v < 1 for v in shape):
        raise MapError("%s: the grid shape %s has an axis of fewer than one cell" % (where, list(map(int, shape))))
    limit = max_cells()
    if stored and (math.prod(int(v) for v in shape) > limit or math.prod(int(v) + 2 for v in shape) > limit):
        raise MapError(
            "%s: a grid of %s cells cannot fit in this machine's memory (%d cells at most)"
            % (where, " x ".join(str(int(v)) for v in shape), limit)
        )
    return tuple(int(v) for v in shape)


class Grid(NamedTuple):
    """A grid's axes, checked (see :func:`check_grid`)."""

    joint_names: tuple[str, ...]
    lower: np.ndarray  # (n,) float
    upper: np.ndarray  # (n,) float
    wrap: np.ndarray  # (n,) bool
    meta: dict  # a checked copy


def check_grid(
    joint_names, lower, upper, shape, wrap=None, meta=None, *, where="CSpaceMap", stored: bool = True
) -> Grid:
    """The validated :class:`Grid` of ``shape`` cells with these axes.

    Checks, before anything is allocated: a shape of n >= 1 axes of at least one cell each,
    with no more cells (padded copy included) than fit in memory; n unique non-empty joint
    names; finite limits within +-LIMIT_MAX with lower < upper and cells at least
    MIN_CELL_WIDTH wide; one bool wrap flag per joint, and every continuous (wrap) joint
    spanning exactly 2 pi (its cells tile one turn, the last neighbouring the first); and the
    build settings in ``meta`` that are read back (margin, self_collision, locked values,
    allowed pairs, content hashes, the typed fields of the build statistics). MapError names
    ``where`` and the joint or field. ``stored=False``: the grid is not held in memory as a
    whole (a level tree's), so its cells are not counted against the memory.
    """
    shape = _check_shape(shape, where, stored)
    n = len(shape)
    if isinstance(joint_names, (str, bytes)) or not hasattr(joint_names, "__iter__"):
        raise MapError("%s: joint_names must be a sequence of names, got %r" % (where, joint_names))
    names = tuple(joint_names)
    if len(names) != n:
        raise MapError("%s: joint_names has %d entries for a %d-D grid" % (where, len(names), n))
    for name in names:
        if not isinstance(name, str) or not name:
            raise MapError("%s: joint names must be non-empty strings, got %r" % (where, name))
    if len(set(names)) != n:
        raise MapError("%s: joint_names lists a joint twice: %s" % (where, ", ".join(names)))
    lo = _numbers(lower, n, "lower limits", where)
    hi = _numbers(upper, n, "upper limits", where)
    if wrap is None:
        wr = np.zeros(n, bool)
    else:
        try:
            wr = np.asarray(wrap)
        except (ValueError, TypeError):
            wr = np.asarray(None)
        if (
            wr.size != n
            or wr.ndim > 1
            or not (wr.dtype.kind == "b" or (wr.dtype.kind in "iu" and np.all((wr == 0) | (wr == 1))))
        ):
            raise MapError("%s: wrap must be one flag (true/false) per joint, %d in all, got %r" % (where, n, wrap))
        wr = wr.astype(bool).reshape(n)
    for j, name in enumerate(names):
        a, b = float(lo[j]), float(hi[j])
        if not (math.isfinite(a) and math.isfinite(b)) or max(abs(a), abs(b)) > LIMIT_MAX:
            raise MapError(
                "%s: joint '%s': limits [%r, %r] must be finite numbers within +-%g" % (where, name, a, b, LIMIT_MAX)
            )
        if not a < b:
            raise MapError("%s: joint '%s': the lower limit %r must be below the upper limit %r" % (where, name, a, b))
        if (b - a) / int(shape[j]) < MIN_CELL_WIDTH:
            raise MapError(
                "%s: joint '%s': %d cells over [%r, %r] are narrower than %g"
                % (where, name, int(shape[j]), a, b, MIN_CELL_WIDTH)
            )
        if wr[j] and abs((b - a) - TWO_PI) > 8 * np.finfo(float).eps * max(TWO_PI, abs(a), abs(b)):
            raise MapError(
                "%s: joint '%s' is continuous (wrap) but its limits [%r, %r] span %r, not one turn (2 pi)"
                % (where, name, a, b, b - a)
            )
    return Grid(names, lo, hi, wr, _check_meta(meta, names, shape, where))


def _check_meta(meta, names, shape, where) -> dict:
    """A copy of ``meta`` after checking that it is JSON data (:func:`jsonable`), the build
    settings a map's users read from it, and that its record of the build agrees with the
    grid (:func:`_check_build_record`)."""
    if meta is None:
        return {}
    if not isinstance(meta, dict):
        raise MapError("%s: meta must be a dict, got %r" % (where, type(meta).__name__))
    jsonable(meta, where)
    meta = dict(meta)
    margin = meta.get("margin", 0.0)
    if not (is_real(margin) and math.isfinite(margin) and 0.0 <= margin <= LIMIT_MAX):
        raise MapError("%s: meta field margin must be a finite distance >= 0 m, got %r" % (where, margin))
    if not isinstance(meta.get("self_collision", True), (bool, np.bool_)):
        raise MapError("%s: meta field self_collision must be true or false, got %r" % (where, meta["self_collision"]))
    locked = meta.get("locked", {})
    if not isinstance(locked, dict):
        raise MapError("%s: meta field locked must map joint names to values, got %r" % (where, locked))
    for name, value in locked.items():
        if not (isinstance(name, str) and is_real(value) and math.isfinite(value) and abs(value) <= LIMIT_MAX):
            raise MapError("%s: meta field locked: joint %r = %r must be a finite value" % (where, name, value))
        if name in names:
            raise MapError("%s: meta field locked: joint '%s' is also an axis of the grid" % (where, name))
    for key in ("robot_digest", "scene_digest", "rules_digest", "cache_key", "robot", "scene", "file"):
        if not isinstance(meta.get(key), (str, type(None))):
            raise MapError("%s: meta field %s must be a string, got %r" % (where, key, meta[key]))
    pairs = meta.get("allowed_pairs", [])
    if not (
        isinstance(pairs, (list, tuple))
        and all(isinstance(p, (list, tuple)) and len(p) == 2 and all(isinstance(x, str) for x in p) for p in pairs)
    ):
        raise MapError("%s: meta field allowed_pairs must be a list of link-name pairs, got %.80r" % (where, pairs))
    _check_stats(meta.get("stats", {}), where)
    _check_build_record(meta, names, shape, where)
    return meta


def _check_build_record(meta, names, shape, where) -> None:
    """MapError unless the grid is the one ``meta`` says was built: the resolution recorded
    (``meta["resolution"]`` and ``meta["stats"]["resolution"]``, as build_cspace writes them)
    equals the grid's shape, and each level of the build statistics names the grid's joint
    of that level. Fields the meta does not record are not compared."""
    stats = meta.get("stats", {})
    for field, value in (("resolution", meta.get("resolution")), ("stats.resolution", stats.get("resolution"))):
        if value is None:
            continue
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not (
            isinstance(value, (list, tuple))
            and all(isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_)) for v in value)
        ):
            raise MapError("%s: meta field %s must be one cell count per joint, got %.80r" % (where, field, value))
        if [int(v) for v in value] != list(shape):
            raise MapError(
                "%s: the grid shape %s is not the resolution %s the map was built at (meta field %s)"
                % (where, list(shape), [int(v) for v in value], field)
            )
    for k, lv in enumerate(stats.get("levels", [])):
        level = int(lv["level"])
        if not 1 <= level <= len(names):
            raise MapError(
                "%s: meta field stats.levels[%d].level = %d, the grid has levels 1 to %d"
                % (where, k, level, len(names))
            )
        if lv["joint"] != names[level - 1]:
            raise MapError(
                "%s: meta field stats.levels[%d]: level %d was built for joint '%s', the grid's "
                "axis %d is joint '%s'" % (where, k, level, lv["joint"], level, names[level - 1])
            )


_LEVEL_FIELDS = {
    "level": int,
    "joint": str,
    "rows_total": int,
    "rows_evaluated": int,
    "rows_pruned": int,
    "points": int,
    "time_s": float,
}


def _check_stats(stats, where) -> None:
    """The build statistics' fields that summaries print, typed as build_cspace writes them."""

    def bad(field, value):
        return MapError("%s: meta field stats.%s is malformed: %.80r" % (where, field, value))

    if not isinstance(stats, dict):
        raise bad("", stats)
    for key in ("time_s", "margin"):
        if key in stats and not (is_real(stats[key]) and math.isfinite(stats[key])):
            raise bad(key, stats[key])
    if not isinstance(stats.get("self_collision", True), (bool, np.bool_)):
        raise bad("self_collision", stats["self_collision"])
    options = stats.get("options", {})
    if not isinstance(options, dict):
        raise bad("options", options)
    budget = options.get("pairs_per_cell")
    if budget is not None and not (is_real(budget) and math.isfinite(budget) and budget > 0):
        raise bad("options.pairs_per_cell", budget)
    warnings = stats.get("warnings", [])
    if not (isinstance(warnings, list) and all(isinstance(w, str) for w in warnings)):
        raise bad("warnings", warnings)
    base = stats.get("base_in_collision", [])
    if not (
        isinstance(base, list)
        and all(isinstance(p, (list, tuple)) and len(p) == 2 and all(isinstance(x, str) for x in p) for p in base)
    ):
        raise bad("base_in_collision", base)
    levels = stats.get("levels", [])
    if not isinstance(levels, list):
        raise bad("levels", levels)
    for k, lv in enumerate(levels):
        if not isinstance(lv, dict):
            raise bad("levels[%d]" % k, lv)
        for key, kind in _LEVEL_FIELDS.items():
            v = lv.get(key)
            ok = (
                isinstance(v, str)
                if kind is str
                else (
                    isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))
                    if kind is int
                    else is_real(v) and math.isfinite(v)
                )
            )
            if not ok:
                raise bad("levels[%d].%s" % (k, key), v)


def _bool_grid(free) -> np.ndarray:
    """``free`` as a bool array: bool, or numbers that are all 0 or 1."""
    try:
        arr = np.asarray(free)
    except (ValueError, TypeError):
        raise MapError("CSpaceMap: free must be an array of bools") from None
    if arr.dtype.kind != "b":
        if arr.dtype.kind not in "iuf" or not np.all((arr == 0) | (arr == 1)):
            raise MapError("CSpaceMap: free must be an array of bools (or of 0 and 1), got dtype %s" % arr.dtype)
        arr = arr.astype(bool)
    return arr


def _labels(level, shape) -> np.ndarray | None:
    """``level`` as a uint8 array of ``shape`` (None stays None); MapError otherwise."""
    if level is None:
        return None
    try:
        arr = np.asarray(level)
    except (ValueError, TypeError):
        raise MapError("CSpaceMap: level must be an array of body numbers 0-255") from None
    if arr.shape != tuple(shape):
        raise MapError("CSpaceMap: level has shape %s, free has %s" % (arr.shape, tuple(shape)))
    if arr.dtype != np.uint8:
        if arr.dtype.kind not in "iu" or (arr.size and (arr.min() < 0 or arr.max() > 255)):
            raise MapError("CSpaceMap: level must hold body numbers 0-255, got dtype %s" % arr.dtype)
        arr = arr.astype(np.uint8)
    return arr


def cell_of_values(q, lower, upper, wrap, scale, shape) -> tuple[int, ...] | None:
    """:meth:`CSpaceMap.cell_of` of one configuration in plain Python floats, with the same float
    operations (``lower + (q - lower) mod 2π`` on continuous joints, the limits test,
    ``floor((q - lower) · scale)`` clamped into the grid): cheaper than numpy for one
    configuration. ``q`` holds n numbers; the grid is given as n-tuples of floats, bools and
    ints. None outside the limits or not finite."""
    cell = []
    for value, lo, hi, wraps, per, cells in zip(q, lower, upper, wrap, scale, shape):
        x = float(value)
        if wraps:
            x = lo + (x - lo) % TWO_PI
        if not lo <= x <= hi:  # NaN fails too
            return None
        i = math.floor((x - lo) * per)
        cell.append(cells - 1 if i >= cells else i)
    return tuple(cell)


def _python_lookup(cmap: CSpaceMap):
    """:meth:`CSpaceMap.is_free` of n separate values: :func:`cell_of_values` and one read."""
    n, flat = cmap.ndim, np.ascontiguousarray(cmap.free).reshape(-1)
    grid = (
        tuple(cmap.lower.tolist()),
        tuple(cmap.upper.tolist()),
        tuple(cmap.wrap.tolist()),
        tuple(cmap._scale.tolist()),
        cmap.shape,
    )
    strides = tuple(int(np.prod(cmap.shape[k + 1 :])) for k in range(n))

    def lookup(*q) -> bool:
        if len(q) != n:
            raise TypeError("expected %d joint values" % n)
        cell = cell_of_values(q, *grid)
        if cell is None:
            return False
        lin = 0
        for i, stride in zip(cell, strides):
            lin += i * stride
        return bool(flat[lin])

    return lookup
