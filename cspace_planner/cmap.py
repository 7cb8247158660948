"""The C-space map: a dense n-D bitmap of certified-free cells over joint limits.

``CSpaceMap`` owns the grid (limits, cell counts, wrap-around of continuous
joints), the free bits, and their file format. It knows nothing about robots
or obstacles beyond the content hashes recorded when it was built.

File format (version 1), all little-endian::

    b"CSPACEMAP\\n"  magic, 10 bytes
    uint32           format version
    uint64           header length H
    H bytes          header, UTF-8 JSON: grid, metadata, payload sizes and its SHA-256
    payload          free bits (numpy.packbits, C order, big bit order), then the
                     first-colliding-body labels compressed with zlib (may be empty)
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import tempfile
import zlib
from pathlib import Path

import numpy as np

from .errors import MapError

TWO_PI = 2.0 * np.pi
MAGIC = b"CSPACEMAP\n"
FORMAT_VERSION = 1
_CHUNK = 1 << 15  # states per block in is_free_batch: keeps the work arrays in cache


class CSpaceMap:
    """Boolean grid of certified-free cells.

    free : (N_1, ..., N_n) bool — True where every configuration in the cell is
        collision-free
    joint_names : sequence of n str
    lower, upper : (n,) float — the joint limits the cells tile, rad or m
    wrap : (n,) bool — continuous joints (SO(2) topology: q is taken mod 2 pi
        into [lower, lower + 2 pi), and the last cell neighbours the first)
    level : (N_1, ..., N_n) uint8, optional — 0 where free, else the number k of
        the first body found in collision (255: the fixed base), for display
    meta : dict — build settings, hashes and statistics (JSON-serialisable)
    """

    def __init__(self, free, joint_names, lower, upper, *, wrap=None, level=None, meta=None):
        free = np.asarray(free, dtype=bool)
        if free.flags.writeable or not free.flags.owndata:
            free = free.copy()  # the map is a snapshot of the caller's array
        free.flags.writeable = False
        n = free.ndim
        self._free = free
        self.joint_names = tuple(joint_names)
        self.lower = np.asarray(lower, dtype=float).reshape(n)
        self.upper = np.asarray(upper, dtype=float).reshape(n)
        self.wrap = np.zeros(n, bool) if wrap is None else np.asarray(wrap, dtype=bool).reshape(n)
        self.level = None if level is None else np.asarray(level, dtype=np.uint8)
        self.meta = dict(meta or {})
        if len(self.joint_names) != n:
            raise ValueError("joint_names has %d entries for a %d-D grid" % (len(self.joint_names), n))
        if np.any(self.upper <= self.lower):
            raise ValueError("every upper limit must exceed its lower limit")
        if self.level is not None and self.level.shape != free.shape:
            raise ValueError("level has shape %s, free has %s" % (self.level.shape, free.shape))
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
        self._pstrides = np.array([int(np.prod(shape[k + 1:] + 2)) for k in range(len(shape))], dtype=np.int64)
        self._offset = 1.0 - self.lower * self._scale  # t = q * scale + offset lies in [1, N + 1]
        self._bscale = self._scale * (1.0 - 2.0 ** -50)  # the upper limit lands just inside the last cell
        self._boffset = 1.0 - self.lower * self._bscale

    # -- grid -------------------------------------------------------------
    @property
    def free(self) -> np.ndarray:
        """(N_1, ..., N_n) bool, read-only — True where every configuration in the cell is
        collision-free. A map never changes (its lookups, compiled tables and component labels
        are computed once per map); build a new CSpaceMap for other cells."""
        return self._free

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

    def cell_of(self, q) -> tuple[int, ...] | None:
        """Cell index of configuration ``q`` ((n,) URDF joint values); None outside the limits.

        Cells are closed boxes: the upper limit belongs to the last cell.
        """
        q = self._wrapped(np.asarray(q, dtype=float).reshape(self.ndim))
        if not np.all(np.isfinite(q)) or np.any(q < self.lower) or np.any(q > self.upper):
            return None
        idx = np.minimum(np.floor((q - self.lower) * self._scale).astype(np.int64), self._shape - 1)
        return tuple(int(i) for i in np.maximum(idx, 0))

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
        """(m,) bool for configurations ``Q`` of shape (m, n); outside the limits → False.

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
            q = Q[s:s + _CHUNK]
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
            np.take(flat, ll, out=out[s:s + m])
        return out

    # -- files ------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the map (bits packed, metadata, checksum) atomically to ``path``."""
        path = Path(path)
        bits = np.packbits(self.free.reshape(-1)).tobytes()
        labels = b"" if self.level is None else zlib.compress(np.ascontiguousarray(self.level).tobytes(), 6)
        payload = bits + labels
        header = {
            "joint_names": list(self.joint_names),
            "lower": self.lower.tolist(), "upper": self.upper.tolist(),
            "shape": list(self.shape), "wrap": self.wrap.tolist(),
            "meta": _jsonable(self.meta),
            "payload": {"bits": len(bits), "labels": len(labels), "sha256": hashlib.sha256(payload).hexdigest()},
        }
        head = json.dumps(header, sort_keys=True).encode()
        data = MAGIC + struct.pack("<IQ", FORMAT_VERSION, len(head)) + head + payload
        atomic_write(path, data)
        return path

    @classmethod
    def load(cls, path, *, chain=None, scene=None) -> "CSpaceMap":
        """Read a map written by :meth:`save`.

        chain, scene : optional — when given, the map's recorded content hashes must match
            ``chain.digest()`` and ``scene.digest()``.
        Raises MapError for a missing, truncated, corrupted or foreign file, another format
        version, or hashes that do not match.
        """
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise MapError("%s: cannot read map file: %s" % (path, exc.strerror or exc)) from None
        if not data.startswith(MAGIC):
            raise MapError("%s: not a cspace-planner map file" % path)
        fixed = len(MAGIC) + 12
        if len(data) < fixed:
            raise MapError("%s: truncated map file" % path)
        version, head_len = struct.unpack("<IQ", data[len(MAGIC):fixed])
        if version != FORMAT_VERSION:
            raise MapError("%s: map format version %d, this cspace-planner reads version %d; rebuild the map"
                           % (path, version, FORMAT_VERSION))
        if len(data) < fixed + head_len:
            raise MapError("%s: truncated map file (header)" % path)
        try:
            header = json.loads(data[fixed:fixed + head_len].decode())
            pay = header["payload"]
            shape = tuple(int(v) for v in header["shape"])
            n_bits, n_labels, digest = int(pay["bits"]), int(pay["labels"]), pay["sha256"]
        except (ValueError, KeyError, TypeError, UnicodeDecodeError):
            raise MapError("%s: corrupted map header" % path) from None
        payload = data[fixed + head_len:]
        if len(payload) != n_bits + n_labels:
            raise MapError("%s: truncated or padded map file (payload %d bytes, expected %d)"
                           % (path, len(payload), n_bits + n_labels))
        if hashlib.sha256(payload).hexdigest() != digest:
            raise MapError("%s: corrupted map file (checksum mismatch)" % path)
        cells = int(np.prod(shape))
        if n_bits != (cells + 7) // 8:
            raise MapError("%s: corrupted map file (bit count does not match the grid)" % path)
        free = np.unpackbits(np.frombuffer(payload[:n_bits], dtype=np.uint8), count=cells).astype(bool)
        level = None
        if n_labels:
            try:
                raw = zlib.decompress(payload[n_bits:])
            except zlib.error:
                raise MapError("%s: corrupted map file (labels)" % path) from None
            if len(raw) != cells:
                raise MapError("%s: corrupted map file (label count)" % path)
            level = np.frombuffer(raw, dtype=np.uint8).reshape(shape).copy()
        try:
            cmap = cls(free.reshape(shape), header["joint_names"], header["lower"], header["upper"],
                       wrap=header["wrap"], level=level, meta=header.get("meta", {}))
        except (ValueError, KeyError, TypeError) as exc:
            raise MapError("%s: corrupted map header: %s" % (path, exc)) from None
        cmap.meta["file"] = str(path)
        if chain is not None or scene is not None:
            cmap.check_matches(chain=chain, scene=scene, where=str(path))
        return cmap

    def check_matches(self, *, chain=None, scene=None, where="map") -> None:
        """MapError unless the map was built for this chain and scene (content hashes)."""
        if chain is not None:
            want = self.meta.get("robot_digest")
            if want != chain.digest():
                raise MapError("%s: built for another robot model (robot hash %s..., this one %s...)"
                               % (where, str(want)[:12], chain.digest()[:12]))
            if tuple(self.joint_names) != tuple(chain.joint_names):
                raise MapError("%s: built for joints %s, the chain has %s"
                               % (where, ", ".join(self.joint_names), ", ".join(chain.joint_names)))
        if scene is not None:
            want = self.meta.get("scene_digest")
            if want != scene.digest():
                raise MapError("%s: built for another scene (scene hash %s..., this one %s...)"
                               % (where, str(want)[:12], scene.digest()[:12]))


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename:
    the file is either the old one or the complete new one, never half-written."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=str(path.parent))
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj
