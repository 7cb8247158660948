"""Self-collision pairs of a level tree answered by the exact distance: body k against an earlier body j.

The pose of body k relative to body j (j <= k - 2) depends on the joints between them alone,
q_{j+1} … q_k (joints 1 … j move both rigidly), so whether the two touch anywhere in a cell is
one table over (i_{j+1}, …, i_k), the same for every prefix i_1 … i_j. The FFT rows, whose bins
and obstacle cover are sized for the level's whole prefix motion and which dilate all of body j
by the largest motion of any of its points, would close the gap of bodies that sit close by
design (a wrist's links, a hand beside the forearm, a UR5's upper arm above its base). The table
certifies each cell instead by the exact distance at a configuration inside it.

The bound. From the cell's centre c, move joint j+1 to any value within its half-width h_{j+1},
then joint j+2, …, then joint k. Moving joint i rotates everything after it rigidly about axis
i, so a point x of body k moves relative to body j by at most h_i r_i(x), r_i(x) its distance
from axis i with joints i+1 … k at the centre (joints before i move axis i and x together and
do not change it); a prismatic joint moves it by h_i. Both bodies' geometry is cut into chunks of
about CHUNK metres (a mesh's faces by their centroids, pieces of more than CHUNK_FACES faces cut
finer; a primitive is one chunk), each of body k's with its
own bound (the largest r over its box's corners: a distance to a line is largest at a vertex of
a convex hull, and the box holds the chunk), so the part of a link next to the other body is
dilated by its own small motion, not by the motion of the link's far end. A (sub)cell is free
for the pair when, at its centre, the FCL distance of every pair of chunks (triangle to triangle
for mesh pieces, as the exact checker measures) exceeds the body-k chunk's bound plus
DISTANCE_TOLERANCE.

Refinement. A cell that fails the test but whose centre does not touch, with the failing
distance at least REFINE_FROM of its bound, is split in two along the joint whose term
dominates the failing chunk's bound, each half tested with its own centre and half-width, and
so on, up to REFINE_TESTS tests per cell: the cell is free when every leaf passes, and may touch
when a leaf's centre touches, a leaf fails by more, or the budget runs out. Rows of the table
(all cells of joint k for one cell of each of joints j+1 … k-1) are computed on first use and
kept (docs/design.md, "The level tree").

Sharing. A table depends on the robot, the pairs it checks and the grid of the joints between
the two bodies — not on the scene, the joints before them, or the grid of the others. So
:func:`shared_table` hands every tree of a process one table per content hash and folder (kept
while a tree uses it, and the KEEP_RECENT last made besides), and a table made with a ``folder``
reads the rows a file there holds (``<hash>.selftable``) and :func:`save_tables` writes the rows
it has computed since back to it, merged with what the file holds by then, atomically. A file is
trusted only after its size, members, format, hash, shapes and SHA-256 check out, and
TABLE_SPOT_CHECKS of its rows picked at random, recomputed, and the rows the table already
holds agree; else it is ignored, with a warning, and its rows are computed again. (The
checksum protects against damage and against writers that are wrong, as a map file's does, not
against one that signs what it writes: the cache folder is the user's own.)
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import stat
import threading
import weakref
import zipfile
from collections import OrderedDict
from pathlib import Path

import numpy as np

from ..collision.exact import fcl_geometry, import_fcl
from ..io.atomic import atomic_write
from ..model.geometry import Shape, ShapeKind
from .levels import cell_centres, cell_widths

log = logging.getLogger(__name__)

DISTANCE_TOLERANCE = 1e-4  # m: FCL's distance for separated pairs is accurate to well below this
CHUNK = 0.05  # m: the size of the pieces meshes are cut into, each with its own motion bound
CHUNK_FACES = 256  # a piece of more faces is cut again, by cubes of half the size ...
MIN_CHUNK = 0.005  # m: ... down to this size
REFINE_TESTS = 32  # exact tests one cell may spend on halving before it is called touching
WHOLE_FROM = 8  # a geometry of body k with this many chunk pairs left is first measured whole ...
WHOLE_TRIES, WHOLE_SHARE = 32, 0.05  # ... unless after this many tries less than this share succeeded
REFINE_FROM = 0.25  # a (sub)cell is halved only when the failing distance is at least this share of its bound
PREFILTER_SIZE = 1_000_000  # chunk positions the vectorised ball prefilter holds at once

TABLE_VERSION = 1  # of the bits a table holds: raised whenever the test that decides them changes
KEEP_RECENT = 32  # tables shared_table keeps alive after the last tree using them is gone
TABLE_SPOT_CHECKS = 2  # rows of a table file recomputed and compared before it is trusted
TABLE_SUFFIX = ".selftable"

_FREE, _NEAR, _TOUCH = 0, 1, 2  # a (sub)cell's test: passed, failed, its centre touches


class Chunk:
    """A piece of a geometry: its FCL object (a mesh piece as a mesh of its own faces, whose
    distances FCL computes triangle by triangle, as the exact checker's; a primitive itself),
    its points in the geometry's frame (vertices, or a primitive's box corners), the corners of
    their box and a ball holding them."""

    def __init__(self, fcl, shape: Shape, points: np.ndarray):
        self.obj = fcl.CollisionObject(fcl_geometry(shape), fcl.Transform())
        self.points = points
        lo, hi = points.min(axis=0), points.max(axis=0)
        self.corners = np.c_[np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T, np.ones(8)]
        self.centre = (lo + hi) / 2.0
        self.radius = float(np.linalg.norm(points - self.centre, axis=1).max())


def chunks_of(fcl, shape: Shape, size: float = CHUNK, max_faces: int = CHUNK_FACES) -> list[Chunk]:
    """``shape`` cut into chunks: a mesh's faces grouped by the cube of ``size`` their centroid
    lies in, a group of more than ``max_faces`` faces cut again by cubes of half the size (down
    to MIN_CHUNK), each group a mesh of its own; a primitive whole, with its box's 8 corners."""
    if shape.kind is not ShapeKind.MESH:
        lo, hi = shape.aabb(np.eye(4))
        corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T
        return [Chunk(fcl, shape, corners)]
    v, f = np.asarray(shape.vertices, float), np.asarray(shape.faces, np.int64)
    if len(f) == 0:
        return []
    out = []
    todo = [(f, size)]
    while todo:
        faces, edge = todo.pop()
        cube = np.floor(v[faces].mean(axis=1) / edge).astype(np.int64)
        _, group = np.unique(cube, axis=0, return_inverse=True)
        group = group.reshape(-1)
        for g in range(int(group.max()) + 1):
            part = faces[group == g]
            if len(part) > max_faces and edge / 2.0 >= MIN_CHUNK:
                todo.append((part, edge / 2.0))
                continue
            used, local = np.unique(part, return_inverse=True)
            out.append(Chunk(fcl, Shape.mesh(v[used], local.reshape(-1, 3)), v[used]))
    return out


class _Pack:
    """Geometries' chunks, all together, as arrays in the frame the geometries' poses are given
    in: their box corners (C, 8, 4) and balls' centres (C, 4), homogeneous, their balls' radii
    (C,), and each chunk's geometry (C,) with the geometries' poses (G, 4, 4)."""

    def __init__(self, geometries, fcl):
        per = [chunks_of(fcl, g.shape) for g in geometries]
        self.chunks = [c for cs in per for c in cs]
        self.geometry = np.array([gi for gi, cs in enumerate(per) for _ in cs], dtype=np.int64)
        self.poses = np.array([g.pose for g in geometries]).reshape(-1, 4, 4)
        pose = self.poses[self.geometry]  # (C, 4, 4)
        self.corners = np.einsum("cij,cvj->cvi", pose, np.array([c.corners for c in self.chunks]).reshape(-1, 8, 4))
        local = np.c_[np.array([c.centre for c in self.chunks]).reshape(-1, 3), np.ones(len(self.chunks))]
        self.centres = np.einsum("cij,cj->ci", pose, local)
        self.radii = np.array([c.radius for c in self.chunks])


_PACKS: OrderedDict = OrderedDict()  # (robot digest, k) -> _Pack of body k: the KEEP_RECENT last
_COMPUTING = threading.RLock()  # held while a table computes rows (its tests set shared transforms)


def _pack_of(chain, k: int, fcl) -> _Pack:
    """Body k's chunks (a :class:`_Pack` of its geometries), made once for the tables of a robot
    that share body k (its tables against several earlier bodies, and every tree's)."""
    key = (chain.digest(), int(k))
    with _COMPUTING:
        pack = _PACKS.get(key)
        if pack is None:
            pack = _PACKS[key] = _Pack(chain.bodies[k].collisions, fcl)
        _PACKS.move_to_end(key)
        while len(_PACKS) > KEEP_RECENT:
            _PACKS.popitem(last=False)
        return pack


class _Target:
    """A checked geometry of body j cut into chunks placed in F_j (a :class:`_Pack` of it, its
    FCL objects set at its pose), and the geometries of body k it is checked against."""

    def __init__(self, fcl, geometry, body_k):
        pack = _Pack([geometry], fcl)
        place = _transform(fcl, geometry.pose)
        for c in pack.chunks:
            c.obj.setTransform(place)
        self.whole = fcl.CollisionObject(fcl_geometry(geometry.shape), place)  # the geometry whole
        self.whole_score: dict[int, list] = {}  # body k's geometry -> [whole tests, successes]
        self.objs = [c.obj for c in pack.chunks]
        self.centres = pack.centres[:, :3]
        self.corners = pack.corners[..., :3]
        self.radii = pack.radii
        self.body_k = body_k  # (G,) bool: body k's geometries it is checked against


class NearSelfTable:
    """The cells (i_{j+1}, …, i_k) where body k may touch body j (see the module's docstring).

    Parameters
    ----------
    chain : Chain
    k : int
        The level (2 … n).
    j : int
        The earlier body (0 … k - 2).
    pairs : list of (int, (n_k,) bool)
        Geometry ``gi`` of body j and the mask of body k's geometries it is checked against
        (``SelfCollisionRules.obstacle_geometries_for``).
    lower, upper, res : (n,) arrays
        The grid.
    folder : str, optional
        The folder of its file (:meth:`load`, :meth:`save`); None: not kept on disk.
    """

    def __init__(self, chain, k: int, j: int, pairs, lower, upper, res, folder: str | None = None):
        if not 0 <= j <= k - 2:
            raise ValueError("body %d is not two or more bodies before body %d" % (j, k))
        self.k, self.j = k, j
        self.chain = chain
        fcl = self._fcl = import_fcl()
        dh = chain.dh
        widths = cell_widths(lower, upper, res)
        self.joints = np.arange(j, k)  # 0-based joints j+1 … k, the ones between the bodies
        self.n_k = int(res[k - 1])
        self._values = []  # per joint between: the DH variable at each cell's centre
        for i in self.joints:
            q = cell_centres(lower[i], widths[i], np.arange(int(res[i])))
            self._values.append(dh.sign[i] * q + (dh.d[i] if dh.prismatic[i] else dh.theta[i]))
        self._halves = widths[self.joints] / 2.0
        self._prismatic = np.asarray(dh.prismatic, bool)[self.joints]
        self._pack = _pack_of(chain, k, fcl)
        self._whole = [fcl.CollisionObject(fcl_geometry(g.shape), fcl.Transform()) for g in chain.bodies[k].collisions]
        earlier = chain.bodies[j].collisions
        self._targets = [_Target(fcl, earlier[gi], np.asarray(mask, bool)) for gi, mask in pairs]
        for t in self._targets:
            t.chunks = np.flatnonzero(t.body_k[self._pack.geometry])  # body k's chunks checked against it
        self._creq = fcl.CollisionRequest()
        self._dreq = fcl.DistanceRequest()
        self._rows: dict[tuple, np.ndarray] = {}
        self.tests = 0  # exact (sub)cell tests so far
        self.refined = 0  # cells freed by halving
        self.digest = table_digest(chain, k, j, pairs, lower, upper, res)
        self._key_cells = np.asarray(res, dtype=np.int64)[self.joints[:-1]]
        self.folder = folder
        self.stored = 0  # rows read from or written to its file
        self._distrusted = False  # its file failed the spot checks: the next save replaces it

    @property
    def row_count(self) -> int:
        """Rows computed or read so far."""
        return len(self._rows)

    @property
    def path(self) -> Path | None:
        """Its file, when it has a folder."""
        return None if self.folder is None else Path(self.folder) / (self.digest[:32] + TABLE_SUFFIX)

    def rows(self, keys) -> np.ndarray:
        """(len(keys), N_k) bool — True where the cell may touch, for the rows ``keys`` ((R, k-j-1)
        ints: cells of joints j+1 … k-1; a 1-D sequence when k - j = 2), each computed once."""
        keys = np.asarray(keys, dtype=np.int64).reshape(-1, len(self.joints) - 1)
        out = np.empty((len(keys), self.n_k), dtype=bool)
        todo = {}
        for r, key in enumerate(map(tuple, keys.tolist())):
            row = self._rows.get(key)
            if row is None:
                todo.setdefault(key, []).append(r)
            else:
                out[r] = row
        missing = list(todo)
        batch = max(1, PREFILTER_SIZE // (self.n_k * max(len(self._pack.chunks), 1) * len(self.joints)))
        for s in range(0, len(missing), batch):
            part = missing[s : s + batch]
            for key, row in zip(part, self._compute(np.array(part, dtype=np.int64).reshape(len(part), -1))):
                row.flags.writeable = False
                self._rows[key] = row
                out[todo[key]] = row
        return out

    # -- its file ---------------------------------------------------------------------------

    def to_bytes(self, extra: dict | None = None) -> bytes:
        """The file of its rows (and the rows ``extra``, key -> row, it lacks): an uncompressed
        npz of its format version, content hash, keys (R, k - j - 1) int32, rows packed to bits
        (R, ceil(N_k / 8)) uint8 and the SHA-256 of those four (:func:`_checksum`)."""
        rows = dict(extra or {})
        rows.update(self._rows)
        keys = np.array(list(rows), dtype=np.int32).reshape(len(rows), len(self.joints) - 1)
        bits = np.packbits(np.array(list(rows.values()), dtype=bool).reshape(len(rows), self.n_k), axis=1)
        buf = io.BytesIO()
        np.savez(
            buf,
            version=np.int64(TABLE_VERSION),
            digest=np.array(self.digest),
            keys=keys,
            bits=bits,
            sha256=np.array(_checksum(TABLE_VERSION, self.digest, keys, bits)),
        )
        return buf.getvalue()

    def _member_limits(self) -> dict:
        """The largest size each member of its file can have (a table of every key)."""
        rows = int(np.prod(self._key_cells))
        head = 4096  # an .npy header and a 0-d array
        return {
            "version.npy": head,
            "digest.npy": head,
            "sha256.npy": head,
            "keys.npy": head + rows * 4 * len(self._key_cells),
            "bits.npy": head + rows * ((self.n_k + 7) // 8),
        }

    def read_file(self) -> dict:
        """The rows of its file, key -> (N_k,) bool, checked: {} when there is none; ValueError
        naming what is wrong with one that does not hold this table's rows (not a regular
        file, members compressed or larger than a table of every key, another format, table or
        shape, keys outside the grid or twice, padding bits set, a checksum that disagrees)."""
        path = self.path
        try:
            st = os.lstat(path) if path is not None else None
        except FileNotFoundError:
            st = None
        except OSError as exc:
            raise ValueError("it cannot be read (%s)" % exc) from None
        if st is None:
            return {}
        if not stat.S_ISREG(st.st_mode):
            raise ValueError("it is not a regular file")
        limits = self._member_limits()
        if st.st_size > sum(limits.values()) + 65536:
            raise ValueError("it is larger (%d bytes) than a table of every key" % st.st_size)
        try:
            with zipfile.ZipFile(path) as zf:
                infos = zf.infolist()
            if sorted(i.filename for i in infos) != sorted(limits):
                raise ValueError("its fields are %s" % ", ".join(sorted(i.filename for i in infos)))
            for i in infos:
                if i.compress_type != zipfile.ZIP_STORED or i.file_size > limits[i.filename]:
                    raise ValueError("its member %s is compressed or too large" % i.filename)
            with np.load(path, allow_pickle=False) as z:
                version, digest, keys, bits, checksum = (z[f] for f in ("version", "digest", "keys", "bits", "sha256"))
        except (OSError, EOFError, KeyError, zipfile.BadZipFile) as exc:
            raise ValueError("it cannot be read (%s)" % exc) from None
        if version.shape != () or version.dtype.kind != "i" or int(version) != TABLE_VERSION:
            raise ValueError("it is of another format (version %s, this build reads %d)" % (version, TABLE_VERSION))
        if digest.shape != () or digest.dtype.kind != "U" or str(digest) != self.digest:
            raise ValueError("it holds another table (content hash %.16s…)" % digest)
        m = len(self.joints) - 1
        width = (self.n_k + 7) // 8
        if keys.dtype != np.int32 or keys.ndim != 2 or keys.shape[1] != m:
            raise ValueError("its keys are %s %s, not (R, %d) int32" % (keys.dtype, keys.shape, m))
        if bits.dtype != np.uint8 or bits.shape != (len(keys), width):
            raise ValueError("its rows are %s %s, not (%d, %d) uint8" % (bits.dtype, bits.shape, len(keys), width))
        if (
            checksum.shape != ()
            or checksum.dtype.kind != "U"
            or str(checksum) != _checksum(TABLE_VERSION, self.digest, keys, bits)
        ):
            raise ValueError("its checksum does not match its rows")
        if len(keys) and ((keys < 0).any() or (keys >= self._key_cells).any()):
            raise ValueError("a key lies outside the grid %s" % self._key_cells.tolist())
        if len(np.unique(keys, axis=0)) != len(keys):
            raise ValueError("a key appears twice")
        rows = np.unpackbits(bits, axis=1, count=self.n_k).astype(bool)
        if len(rows) and np.packbits(rows, axis=1).tobytes() != bits.tobytes():
            raise ValueError("the padding bits of its rows are not zero")
        return {tuple(key): row for key, row in zip(keys.tolist(), rows)}

    def load(self) -> None:
        """Adopt the rows of its file after its checks (:meth:`read_file`), TABLE_SPOT_CHECKS of
        its rows picked at random and recomputed, and every row this table already holds, agree;
        a file that fails is ignored with a warning (and replaced by the next :meth:`save`)."""
        try:
            rows = self.read_file()
        except ValueError as exc:
            log.warning("%s: %s; its rows are computed again", self.path, exc)
            self._distrusted = True
            return
        if not rows:
            return
        keys = list(rows)
        picks = np.random.default_rng().choice(len(keys), size=min(TABLE_SPOT_CHECKS, len(keys)), replace=False)
        check = np.array([keys[i] for i in picks], dtype=np.int64)
        held = [(key, self._rows[key]) for key in rows if key in self._rows]
        for key, row in held + list(zip(map(tuple, check.tolist()), self._compute(check))):
            if not np.array_equal(row, rows[key]):
                log.warning("%s: row %s differs from the row computed now; its rows are computed again", self.path, key)
                self._distrusted = True
                return
        for key, row in rows.items():
            row.flags.writeable = False
            self._rows.setdefault(key, row)
        self.stored = len(rows)

    def save(self) -> bool:
        """Write its rows to its file when it holds rows the file lacks, merged with the rows
        the file holds by then (checked as :meth:`read_file` checks them; a file that fails, or
        failed the spot checks when read, is replaced), atomically. Returns whether it wrote;
        OSError when it cannot."""
        if self.folder is None or len(self._rows) <= self.stored:
            return False
        try:
            st = os.lstat(self.path)
        except FileNotFoundError:
            st = None
        if st is not None and not stat.S_ISREG(st.st_mode):  # a link, a FIFO, a folder: not its file
            log.warning("%s: not a regular file; the table is not written there", self.path)
            self.stored = len(self._rows)
            return False
        try:
            theirs = {} if self._distrusted else self.read_file()
        except ValueError as exc:
            log.warning("%s: %s; replacing it", self.path, exc)
            theirs = {}
        extra = {key: row for key, row in theirs.items() if key not in self._rows}
        if not extra and len(theirs) == len(self._rows) and not self._distrusted:
            self.stored = len(self._rows)
            return False
        os.makedirs(self.folder, exist_ok=True)
        atomic_write(self.path, self.to_bytes(extra))
        self.stored = len(self._rows)
        self._distrusted = False
        return True

    # -- the frames of a cell ---------------------------------------------------------------

    def _suffixes(self, values) -> list:
        """For DH variables ``values`` (one array per joint between, broadcast together): per joint
        i between, the frame of body k in F_i, ``A_i … A_k`` (..., 4, 4); the first is F_k in F_j."""
        dh = self.chain.dh
        out = [None] * len(self.joints)
        acc = None
        for t in range(len(self.joints) - 1, -1, -1):
            a = dh.joint_transform(int(self.joints[t]), values[t])
            acc = a if acc is None else a @ acc
            out[t] = acc
        return out

    def _compute(self, keys: np.ndarray) -> np.ndarray:
        """:meth:`_evaluate` under the lock of every table's computations: tables share their
        FCL objects (:func:`_pack_of`), whose transforms a test sets, so two threads never test
        at once."""
        with _COMPUTING:
            return self._evaluate(keys)

    def _evaluate(self, keys: np.ndarray) -> np.ndarray:
        """(R, N_k) bool — the rows ``keys``: a prefilter of chunk balls against the target's chunk
        balls vectorised over the rows' cells, then the exact test (with refinement) of the cells
        it leaves."""
        r_n = len(keys)
        values = [self._values[t][keys[:, t]][:, None] for t in range(len(self.joints) - 1)]
        values.append(self._values[-1][None, :])
        values = list(np.broadcast_arrays(*values))  # each (R, N_k)
        frames = self._suffixes(values)
        suspect = np.zeros((r_n, self.n_k), dtype=bool)
        pack = self._pack
        if pack.chunks:
            # ball centres in the frame of each joint between: (m, R, N_k, C, 3)
            centres = np.stack([np.einsum("rbij,cj->rbci", f, pack.centres)[..., :3] for f in frames])
            reach = np.hypot(centres[..., 0], centres[..., 1]) + pack.radii  # largest distance from each axis
            reach[self._prismatic] = 1.0  # a prismatic joint moves every point by its half-width
            need = np.einsum("m,mrbc->rbc", self._halves, reach) + DISTANCE_TOLERANCE  # (R, N_k, C)
            for t in self._targets:
                c = t.chunks
                near_c = centres[0][:, :, c]  # (R, N_k, C_t-checked, 3)
                slack = need[:, :, c] + pack.radii[c]
                for centre, radius in zip(t.centres, t.radii):  # the target's chunk balls
                    gap = np.linalg.norm(near_c - centre, axis=-1) - radius
                    suspect |= (gap <= slack).any(axis=-1)
        out = np.zeros((r_n, self.n_k), dtype=bool)
        for r, b in zip(*np.nonzero(suspect)):
            vals = np.array([v[r, b] for v in values])
            out[r, b] = not self._cell_free(vals, self._halves.copy())
        return out

    # -- one cell ---------------------------------------------------------------------------

    def _cell_free(self, vals: np.ndarray, halves: np.ndarray) -> bool:
        """Whether the cell of DH variables ``vals`` ± ``halves`` keeps the bodies apart: its test,
        and failing that the tests of its halves (see the module's docstring)."""
        stack = [(vals, halves)]
        spent = 0
        while stack:
            v, h = stack.pop()
            spent += 1
            status, dominant, share = self._test(v, h)
            if status == _TOUCH:
                return False
            if status == _NEAR:
                if share < REFINE_FROM or spent + len(stack) + 2 > REFINE_TESTS:
                    return False
                i = int(np.argmax(dominant))
                h = h.copy()
                h[i] /= 2.0
                for side in (-1.0, 1.0):
                    w = v.copy()
                    w[i] += side * h[i]
                    stack.append((w, h))
        if spent > 1:
            self.refined += 1
        return True

    def _test(self, vals: np.ndarray, halves: np.ndarray):
        """``(status, dominant, share)`` of the (sub)cell ``vals`` ± ``halves``: _FREE when every
        chunk is farther from body j than its bound, _TOUCH when a chunk touches at the centre,
        else _NEAR with ``dominant`` (m,), the terms of the failing chunk's bound per joint, and
        ``share``, its distance over its bound."""
        self.tests += 1
        fcl = self._fcl
        frames = self._suffixes(list(vals))
        dominant = np.zeros(len(self.joints))
        pack = self._pack
        if not pack.chunks:
            return _FREE, dominant, 1.0
        reach = np.stack([np.hypot(*np.einsum("ij,cvj->icv", f[:2], pack.corners)).max(axis=-1) for f in frames])
        terms = np.where(self._prismatic[:, None], 1.0, reach) * halves[:, None]  # (m, C)
        need = terms.sum(axis=0) + DISTANCE_TOLERANCE
        in_j = frames[0]  # F_k in F_j
        centres = (pack.centres @ in_j.T)[:, :3]
        places = {}
        for t in self._targets:
            c = t.chunks
            gap = np.linalg.norm(centres[c, None] - t.centres[None], axis=2) - pack.radii[c, None] - t.radii[None]
            ci, ti = np.nonzero(gap <= need[c, None])
            if len(ci) == 0:
                continue
            ci = c[ci]
            # a separating-axis bound along the line of the balls' centres: the two chunks' boxes
            # (which hold them) project onto it with this gap at least
            box_k = (pack.corners[ci] @ in_j.T)[..., :3]  # (P, 8, 3) in F_j
            axis = t.centres[ti] - centres[ci]
            axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
            lower = np.einsum("pvi,pi->pv", t.corners[ti], axis).min(axis=1) - np.einsum("pvi,pi->pv", box_k, axis).max(
                axis=1
            )
            keep = lower <= need[ci]
            ci, ti, lower = ci[keep], ti[keep], lower[keep]
            # a geometry of body k with many such pairs: one distance between it whole and the
            # target first; when it exceeds every bound of its chunks, none of its pairs fails
            # (a piece is no closer than the whole), and they are left out — which changes
            # neither the verdict nor the first failing pair
            # (tried while it pays: a pair of geometries that stay close, like a UR5's base and
            # upper arm, is measured whole only until WHOLE_TRIES show it seldom succeeds)
            geom = pack.geometry[ci]
            for g in np.unique(geom):
                mine = geom == g
                score = t.whole_score.setdefault(int(g), [0, 0])  # tries, successes
                if mine.sum() < WHOLE_FROM or (score[0] >= WHOLE_TRIES and score[1] < WHOLE_SHARE * score[0]):
                    continue
                score[0] += 1
                whole = self._whole[g]
                whole.setTransform(self._place(places, g, in_j))
                if fcl.collide(whole, t.whole, self._creq):
                    continue
                if fcl.distance(whole, t.whole, self._dreq) > need[ci[mine]].max():
                    score[1] += 1
                    ci, ti, lower, geom = ci[~mine], ti[~mine], lower[~mine], geom[~mine]
            for pi in np.argsort(lower, kind="stable"):
                g = int(pack.geometry[ci[pi]])
                place = self._place(places, g, in_j)
                a, b = pack.chunks[ci[pi]].obj, t.objs[ti[pi]]
                a.setTransform(place)
                if fcl.collide(a, b, self._creq):
                    return _TOUCH, dominant, 0.0
                d = fcl.distance(a, b, self._dreq)
                if d <= need[ci[pi]]:  # halving goes on from the first failing chunk
                    return _NEAR, terms[:, ci[pi]], d / need[ci[pi]]
        return _FREE, dominant, 1.0

    def _place(self, places: dict, g: int, in_j: np.ndarray):
        """The FCL transform of body k's geometry ``g`` in F_j (memoised in ``places``)."""
        place = places.get(g)
        if place is None:
            place = places[g] = _transform(self._fcl, in_j @ self._pack.poses[g])
        return place


def _checksum(version: int, digest: str, keys: np.ndarray, bits: np.ndarray) -> str:
    """SHA-256 (hex) of a table file's contents: version, content hash, keys and bits."""
    h = hashlib.sha256(b"cspace-planner self-collision table")
    h.update(np.int64(version).tobytes() + digest.encode())
    h.update(np.asarray(keys, dtype="<i4").tobytes() + np.asarray(bits, dtype=np.uint8).tobytes())
    h.update(repr((keys.shape, bits.shape)).encode())
    return h.hexdigest()


def _transform(fcl, m):
    return fcl.Transform(np.ascontiguousarray(m[:3, :3]), np.ascontiguousarray(m[:3, 3]))


# -- one table per content, shared --------------------------------------------------------------

_LIVE: weakref.WeakValueDictionary = weakref.WeakValueDictionary()  # (digest, folder) -> table some tree uses
_RECENT: OrderedDict = OrderedDict()  # (digest, folder) -> table: the KEEP_RECENT last asked for, kept alive
_LOCK = threading.Lock()


def table_digest(chain, k: int, j: int, pairs, lower, upper, res) -> str:
    """Content hash of what the table of body k against body j decides its bits from: the
    robot (geometry, DH table), the pairs checked, the grid of joints j+1 … k, the test's
    constants and TABLE_VERSION."""
    span = range(j, k)
    spec = {
        "robot": chain.digest(),
        "k": int(k),
        "j": int(j),
        "pairs": [[int(gi), np.asarray(mask, bool).astype(int).tolist()] for gi, mask in pairs],
        "lower": [float(lower[i]).hex() for i in span],
        "upper": [float(upper[i]).hex() for i in span],
        "res": [int(res[i]) for i in span],
        "test": [DISTANCE_TOLERANCE, CHUNK, CHUNK_FACES, MIN_CHUNK, REFINE_TESTS, REFINE_FROM, TABLE_VERSION],
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def shared_table(chain, k: int, j: int, pairs, lower, upper, res, folder=None) -> NearSelfTable:
    """The :class:`NearSelfTable` of these arguments and ``folder`` (a str or path of the folder
    of its file; None: no file), one per content hash and folder in this process: the one a
    tree made earlier when it is still alive, else a new one, which reads the rows of its file
    when there is one. (The table is made outside the registry's lock: another thread's tables
    are not held up by it.)"""
    digest = table_digest(chain, k, j, pairs, lower, upper, res)
    folder = None if folder is None else os.fspath(folder)
    key = (digest, folder)
    with _LOCK:
        table = _LIVE.get(key)
    fresh = table is None
    if fresh:
        made = NearSelfTable(chain, k, j, pairs, lower, upper, res, folder)
        with _LOCK:
            table = _LIVE.get(key)
            fresh = table is None
            if fresh:
                table = _LIVE[key] = made
    with _LOCK:
        _RECENT[key] = table
        _RECENT.move_to_end(key)
        while len(_RECENT) > KEEP_RECENT:
            _RECENT.popitem(last=False)
    if fresh and folder is not None:
        table.load()
    return table


def live_tables() -> list[NearSelfTable]:
    """The shared tables alive in this process (used by a tree, or among the KEEP_RECENT last)."""
    with _LOCK:
        return list(_LIVE.values())


def forget_tables() -> None:
    """Drop this process's shared tables (trees holding one keep it): the next
    :func:`shared_table` makes a new table, reading its file again — what a new process sees."""
    with _LOCK, _COMPUTING:
        _LIVE.clear()
        _RECENT.clear()
        _PACKS.clear()


def save_tables() -> int:
    """Write back every shared table with a folder that holds rows its file lacks
    (:meth:`NearSelfTable.save`); returns how many files were written. A folder that cannot
    be written is logged and skipped: the tables are still good."""
    tables = live_tables()
    written = 0
    for table in tables:
        try:
            written += table.save()
        except OSError as exc:
            log.warning("cannot write the self-collision table %s: %s", table.path, exc)
    return written
