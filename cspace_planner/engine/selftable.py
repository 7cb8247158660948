"""Near self-collision pairs of a level tree's deeper levels: body k against body k - 2.

The relative pose of body k in the frame of body k - 2 depends on q_{k-1} and q_k alone
(the joints before them move both rigidly), so whether the two touch anywhere in a cell is
one table over (i_{k-1}, i_k), the same for every prefix. Such bodies sit close together by
design (a wrist's links, a hand and the link before its flange): the FFT rows, whose bins
and obstacle cover are sized for the level's whole prefix motion, would dilate the gap shut.
The table certifies each cell instead by the exact distance at its centre. Move joint k - 1
from the centre within its half-width h_{k-1} (joint k at its centre), then joint k within
h_k: a point x of body k moves relative to body k - 2 by at most h_{k-1} r_{k-1}(x) +
h_k r_k(x), r_{k-1}(x) its distance from axis k - 1 at the centre configuration and r_k(x)
from axis k (which joint k - 1 does not change); a prismatic joint moves it by h. Body k's
geometry is cut into chunks of about CHUNK metres (a mesh's faces by their centroids; a
primitive is one chunk), each with its own bound (the largest r of its vertices, or of its
box's corners: a distance to a line is largest at a vertex of a convex hull), so the part of
a link next to the other body is dilated by its own small motion, not by the motion of the
link's far end. A cell is free for the pair when every chunk's distance at the centre
exceeds its bound plus DISTANCE_TOLERANCE (docs/design.md, "The level tree"). Rows of the
table are computed on first use, per cell of joint k - 1.
"""

from __future__ import annotations

import numpy as np

from ..collision.exact import fcl_geometry, import_fcl
from ..model.geometry import Shape, ShapeKind
from .levels import cell_centres, cell_widths

DISTANCE_TOLERANCE = 1e-4  # m: FCL's distance for separated pairs is accurate to well below this
CHUNK = 0.05  # m: the size of the pieces body k's meshes are cut into, each with its own motion bound


class Chunk:
    """A piece of one of body k's geometries: its FCL object, its points in the geometry's frame
    (vertices, or a primitive's box corners) and a ball holding them."""

    def __init__(self, fcl, shape: Shape, points: np.ndarray):
        self.obj = fcl.CollisionObject(fcl_geometry(shape), fcl.Transform())
        self.points = np.c_[points, np.ones(len(points))]  # homogeneous
        lo, hi = points.min(axis=0), points.max(axis=0)
        self.centre = (lo + hi) / 2.0
        self.radius = float(np.linalg.norm(points - self.centre, axis=1).max())


def chunks_of(fcl, shape: Shape, size: float = CHUNK) -> list[Chunk]:
    """``shape`` cut into chunks: a mesh's faces grouped by the cube of ``size`` their centroid
    lies in, each group a mesh of its own; a primitive whole, with its box's 8 corners."""
    if shape.kind is not ShapeKind.MESH:
        lo, hi = shape.aabb(np.eye(4))
        corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T
        return [Chunk(fcl, shape, corners)]
    v, f = np.asarray(shape.vertices, float), np.asarray(shape.faces, np.int64)
    if len(f) == 0:
        return []
    cube = np.floor(v[f].mean(axis=1) / size).astype(np.int64)
    _, group = np.unique(cube, axis=0, return_inverse=True)
    out = []
    for g in range(int(group.max()) + 1):
        faces = f[group.reshape(-1) == g]
        used, local = np.unique(faces, return_inverse=True)
        out.append(Chunk(fcl, Shape.mesh(v[used], local.reshape(-1, 3)), v[used]))
    return out


class _Pack:
    """One geometry's chunks as arrays: their points (V, 4) homogeneous, where each chunk's
    points start, their balls' centres (C, 3) and radii (C,), and r2 (C,): each chunk's largest
    distance from axis k (``t_ref``: the geometry's frame in F_{k-1}, at any q_k)."""

    def __init__(self, chunks: list[Chunk], t_ref: np.ndarray):
        if not chunks:
            return
        self.points = np.concatenate([c.points for c in chunks])
        self.starts = np.cumsum([0] + [len(c.points) for c in chunks[:-1]])
        self.centres = np.array([c.centre for c in chunks])
        self.radii = np.array([c.radius for c in chunks])
        self.r2 = np.array([np.hypot(*(t_ref[:2] @ c.points.T)).max() for c in chunks])


class NearSelfTable:
    """The cells (i_{k-1}, i_k) where body k may touch body k - 2 (see the module's docstring).

    Parameters
    ----------
    chain : Chain
    k : int
        The level (2 … n): body k against body k - 2.
    pairs : list of (int, (n_k,) bool)
        Geometry ``gi`` of body k - 2 and the mask of body k's geometries it is checked
        against (``SelfCollisionRules.obstacle_geometries_for``).
    lower, upper, res : (n,) arrays
        The grid.
    """

    def __init__(self, chain, k: int, pairs, lower, upper, res):
        self.k = k
        self.chain = chain
        fcl = self._fcl = import_fcl()
        widths = cell_widths(lower, upper, res)
        j1, j2 = k - 2, k - 1  # 0-based joints k - 1 and k
        self.n_a, self.n_b = int(res[j1]), int(res[j2])
        dh = chain.dh
        qa = cell_centres(lower[j1], widths[j1], np.arange(self.n_a))
        qb = cell_centres(lower[j2], widths[j2], np.arange(self.n_b))
        self._va = dh.sign[j1] * qa + (dh.d[j1] if dh.prismatic[j1] else dh.theta[j1])
        self._vb = dh.sign[j2] * qb + (dh.d[j2] if dh.prismatic[j2] else dh.theta[j2])
        self._h1, self._h2 = widths[j1] / 2.0, widths[j2] / 2.0
        self._prismatic = bool(dh.prismatic[j1]), bool(dh.prismatic[j2])
        earlier, body = chain.bodies[k - 2].collisions, chain.bodies[k].collisions
        self._chunks = [chunks_of(fcl, g.shape) for g in body]
        self._whole = [fcl.CollisionObject(fcl_geometry(g.shape), fcl.Transform()) for g in body]
        self._poses_k = [g.pose for g in body]
        t_ref = dh.joint_transform(k - 1, self._vb[0])  # F_k in F_{k-1}: r_k does not depend on q_k
        self._packs = [_Pack(chunks, t_ref @ pose) for pose, chunks in zip(self._poses_k, self._chunks)]
        self._pairs = []
        for gi, mask in pairs:
            g = earlier[gi]
            obj = fcl.CollisionObject(fcl_geometry(g.shape), _transform(fcl, g.pose))
            lo, hi = g.shape.aabb(g.pose)
            self._pairs.append((obj, (lo + hi) / 2.0, float(np.linalg.norm(hi - lo) / 2.0), np.flatnonzero(mask)))
        self._creq = fcl.CollisionRequest()
        self._dreq = fcl.DistanceRequest()
        self._rows: dict[int, np.ndarray] = {}

    def rows(self, cells) -> np.ndarray:
        """(len(cells), N_k) bool — True where the cell (i_{k-1}, i_k) may touch, for the cells
        ``cells`` of joint k - 1 (each row computed once)."""
        out = np.empty((len(cells), self.n_b), dtype=bool)
        for r, a in enumerate(cells):
            row = self._rows.get(int(a))
            if row is None:
                row = self._rows[int(a)] = self._row(int(a))
            out[r] = row
        return out

    def _bound(self, r1, r2):
        """The motion bound of points at distances ``r1``, ``r2`` (arrays) from axes k - 1, k."""
        p1, p2 = self._prismatic
        return (self._h1 if p1 else self._h1 * r1) + (self._h2 if p2 else self._h2 * r2) + DISTANCE_TOLERANCE

    def _row(self, a: int) -> np.ndarray:
        """Row ``a`` of the table: every cell of joint k for cell ``a`` of joint k - 1. The chunks'
        bounds and ball tests are vectorised over the row; FCL is asked only about the chunks
        whose ball comes within their bound of a checked geometry's ball."""
        fcl, dh = self._fcl, self.chain.dh
        t_a = dh.joint_transform(self.k - 2, self._va[a])  # F_{k-1} in F_{k-2}
        t_ab = t_a @ dh.joint_transform(self.k - 1, self._vb)  # (N_k, 4, 4): F_k in F_{k-2}
        hit = np.zeros(self.n_b, dtype=bool)
        for gk, (pose, chunks) in enumerate(zip(self._poses_k, self._chunks)):
            targets = [(obj, c, rad) for obj, c, rad, ks in self._pairs if gk in ks]
            if not targets or not chunks:
                continue
            pack = self._packs[gk]
            m = t_ab @ pose  # (N_k, 4, 4): the geometry's frame in F_{k-2}
            xy = np.einsum("bij,vj->bvi", m[:, :2], pack.points)  # x, y in F_{k-2}
            r1 = np.maximum.reduceat(np.hypot(xy[..., 0], xy[..., 1]), pack.starts, axis=1)  # (N_k, C)
            need = self._bound(r1, pack.r2[None, :])
            centres = np.einsum("bij,cj->bci", m[:, :3, :3], pack.centres) + m[:, None, :3, 3]  # (N_k, C, 3)
            whole = self._whole[gk]
            for obj, c, rad in targets:
                near = np.linalg.norm(centres - c, axis=2) - rad - pack.radii[None, :] <= need
                for b in np.flatnonzero(near.any(axis=1) & ~hit):
                    cand = np.flatnonzero(near[b])
                    place = _transform(fcl, m[b])
                    whole.setTransform(place)
                    if fcl.distance(whole, obj, self._dreq) > need[b, cand].max():
                        continue  # the whole geometry is farther than any candidate chunk's bound
                    hit[b] = self._chunks_touch(chunks, cand, place, obj, need[b])
        return hit

    def _chunks_touch(self, chunks, cand, place, obj, need) -> bool:
        """Whether one of the chunks ``cand``, placed at ``place``, is within its bound of ``obj``."""
        fcl = self._fcl
        for ci in cand:
            o = chunks[ci].obj
            o.setTransform(place)
            if fcl.collide(o, obj, self._creq) or fcl.distance(o, obj, self._dreq) <= need[ci]:
                return True
        return False


def _transform(fcl, m):
    return fcl.Transform(np.ascontiguousarray(m[:3, :3]), np.ascontiguousarray(m[:3, 3]))
