"""The exact reference collision checker: FCL on the chain's own geometry.

``ExactChecker`` answers, for one configuration at a time, whether the robot
touches an obstacle or itself, how far it is from contact, and which pairs
touch. It is the ground truth the C-space maps are tested against and the
baseline their speed is measured against, so it works on exactly the geometry
the rest of the pipeline sees: the :class:`~cspace_planner.model.chain.Chain`'s bodies
(URDF primitives as FCL primitives, not tessellated; meshes as ``fcl.BVHModel``)
placed by ``chain.fk`` (body k's geometry at ``fk[k] @ geometry.pose``; body 0 at
``chain.base``), and the :class:`~cspace_planner.model.scene.Scene`'s obstacles.

Which robot pairs count is decided by :class:`~cspace_planner.collision.selfcollision.SelfCollisionRules`.

Conventions and limits
----------------------
* ``distance`` is the minimum over every checked pair (robot–obstacle, fixed base
  included, and self pairs). Separated pairs get FCL's distance; penetrating pairs
  of primitives get FCL's signed distance, minus the penetration depth (as FCL's
  GJK/EPA estimates it). FCL has no signed distance for meshes: a colliding pair
  with a mesh counts as 0.
* Meshes are surfaces, as in FCL and MoveIt: a link wholly inside a closed mesh,
  without touching its triangles, is not a collision.
* With ``padding`` p > 0 a configuration collides when some checked pair is
  closer than p; ``distance`` still reports the plain geometric distance.
* Touching counts as colliding where FCL's narrow phase says so; within about
  1e-6 m of contact the answer is FCL's, not exact arithmetic.
* python-fcl crashes the process (SIGSEGV) on a NaN, infinite or absurdly large
  number, so nothing unchecked reaches it: the constructor checks every shape and
  pose of the chain (RobotModelError) and the scene (SceneError) and the padding,
  and every query checks its joint values, finite and within +-1e6 (PlanningError
  naming the joint). Those checks cost one ``np.abs(q) <= bound`` per call.
"""

from __future__ import annotations

import enum
import logging
import math
import os
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import PlanningError, RobotModelError, SceneError
from ..model.geometry import MAX_OFFSET, ShapeKind, pose_problem, shape_problem
from .selfcollision import SelfCollisionRules

if TYPE_CHECKING:  # for the annotations only
    from ..model.chain import Chain
    from ..model.scene import Scene

log = logging.getLogger(__name__)

__all__ = ["ExactChecker"]

_OT_BVH = 1  # fcl.OBJECT_TYPE.OT_BVH
_PRUNE = 1e-12  # distance traversals keep visiting pairs whose AABBs are closer than this
_CHUNK = 2048  # configurations per vectorised FK block in in_collision_batch
# Joint values (rad or m) a query accepts: far beyond any joint's range, far inside
# what keeps the placed geometry finite for FCL.
Q_BOUND = 1e6


class _Task(enum.Enum):
    """How a self-collision task of the broadphase is run: which sides are managers."""

    MANAGERS = "manager vs manager"  # two bodies checked in full
    OBJECT_MANAGER = "object vs manager"  # one element of a body against a whole body
    OBJECTS = "object vs object"  # two elements


def import_fcl():
    """The ``fcl`` module (python-fcl); PlanningError when it cannot be imported."""
    try:
        import fcl
    except ImportError:
        raise PlanningError(
            "the exact checker needs the 'python-fcl' package, which cannot be imported (pip install python-fcl)"
        ) from None
    return fcl


def fcl_geometry(shape):
    """An FCL collision geometry for a :class:`~cspace_planner.model.geometry.Shape` (a new object each call).

    ValueError for a shape FCL cannot take safely (see ``geometry.shape_problem``,
    with dimensions up to MAX_OFFSET): python-fcl would crash on it.
    """
    problem = shape_problem(shape, max_length=MAX_OFFSET)
    if problem is not None:
        raise ValueError(problem)
    fcl = import_fcl()
    k = shape.kind
    if k is ShapeKind.BOX:
        return fcl.Box(*shape.size)
    if k is ShapeKind.SPHERE:
        return fcl.Sphere(shape.radius)
    if k is ShapeKind.CYLINDER:
        return fcl.Cylinder(shape.radius, shape.length)
    if k is ShapeKind.CONE:  # FCL's cone: along z, centred, apex at +z — the project's convention
        return fcl.Cone(shape.radius, shape.length)
    bvh = fcl.BVHModel()
    bvh.beginModel(len(shape.faces), len(shape.vertices))
    bvh.addSubModel(np.asarray(shape.vertices, dtype=float), np.asarray(shape.faces, dtype=np.int64))
    bvh.endModel()
    return bvh


def local_box(shape) -> tuple[np.ndarray, np.ndarray]:
    """``(centre, half)``, each (3,) float: an axis-aligned box in the shape's frame holding it, m."""
    if shape.kind is ShapeKind.MESH:
        v = np.asarray(shape.vertices)
        lo, hi = v.min(axis=0), v.max(axis=0)
        return 0.5 * (lo + hi), 0.5 * (hi - lo)
    return np.zeros(3), np.asarray(shape.half_extents(), dtype=float)


def obstacle_boxes(obstacles) -> tuple[np.ndarray, np.ndarray]:
    """World AABB centres and half extents, each (o, 3), of the obstacles (``Scene.obstacles``)."""
    if not obstacles:
        return np.zeros((0, 3)), np.zeros((0, 3))
    poses = np.array([ob.pose for ob in obstacles])
    lc, lh = (np.array(v) for v in zip(*(local_box(ob.shape) for ob in obstacles)))
    return poses[:, :3, 3] + np.einsum("oij,oj->oi", poses[:, :3, :3], lc), np.einsum(
        "oij,oj->oi", np.abs(poses[:, :3, :3]), lh
    )


def _quaternion_map() -> tuple[np.ndarray, np.ndarray]:
    """The affine map ``vec(R) -> vec(4 q q^T)``: (9, 16) float matrix and (16,) offset."""
    m = np.zeros((4, 4, 3, 3))
    m[0, 0] = np.eye(3)  # 4 ww = 1 + r00 + r11 + r22
    m[1, 1] = np.diag([1.0, -1.0, -1.0])  # 4 xx = 1 + r00 - r11 - r22
    m[2, 2] = np.diag([-1.0, 1.0, -1.0])
    m[3, 3] = np.diag([-1.0, -1.0, 1.0])
    for (i, j), (a, b), sign in (
        ((0, 1), (2, 1), -1.0),
        ((0, 2), (0, 2), -1.0),
        ((0, 3), (1, 0), -1.0),
        ((1, 2), (0, 1), 1.0),
        ((1, 3), (0, 2), 1.0),
        ((2, 3), (1, 2), 1.0),
    ):
        m[i, j, a, b] += 1.0  # 4 w x = r21 - r12, 4 x y = r01 + r10, ...
        m[i, j, b, a] += sign
        m[j, i] = m[i, j]
    return m.reshape(16, 9).T.copy(), np.diag([1.0, 1.0, 1.0, 1.0]).reshape(16)


_QMAP, _QOFF = _quaternion_map()
_DIAG = np.array([0, 5, 10, 15])


def quaternions_wxyz(rot: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) of (..., 3, 3) rotations.

    Forms ``A = 4 q q^T`` (an affine function of the matrix entries) and takes q
    from the row of A with the largest diagonal entry (Shepperd's method), which
    keeps full precision for every rotation, including those by nearly pi.
    """
    r = np.asarray(rot, dtype=float)
    lead = r.shape[:-2]
    a = r.reshape(-1, 9) @ _QMAP + _QOFF  # (N, 16): rows of 4 q q^T
    rows = np.arange(len(a))
    k = np.argmax(a[:, _DIAG], axis=1)
    big = a[rows, 5 * k]  # 4 q_k^2
    q = a.reshape(-1, 4, 4)[rows, k] / (2.0 * np.sqrt(big))[:, None]
    return q.reshape(lead + (4,))


class _Flag:
    """A mutable cell the FCL callbacks write their verdict into."""

    __slots__ = ("hit", "min")

    def __init__(self):
        self.hit = False
        self.min = math.inf


class ExactChecker:
    """Exact collision checks of a chain in a scene (python-fcl).

    Joint values are the URDF positions of ``chain.joint_names`` (rad or m). The checker
    keeps FCL objects and moves them in place: one instance is not safe to share between
    threads.

    Parameters
    ----------
    chain : Chain
        The robot; its geometry is checked before FCL sees it.
    scene : Scene
        The obstacles, world frame.
    self_collision : bool
        Check the chain against itself (pairs chosen by
        :class:`~cspace_planner.collision.selfcollision.SelfCollisionRules`).
    allowed_pairs : iterable of (str, str)
        URDF link pairs never checked.
    srdf : str or os.PathLike, optional
        A MoveIt SRDF whose ``disable_collisions`` pairs are allowed.
    padding : float
        Extra clearance, m, in [0, MAX_OFFSET]: a configuration collides when a checked
        pair (obstacle or self pair) is closer than this.

    Raises
    ------
    PlanningError
        python-fcl cannot be imported; ``padding`` is not a finite number in
        [0, MAX_OFFSET]. The queries raise it for joint values that are not n finite
        numbers within ±Q_BOUND (naming the joint).
    RobotModelError
        A chain geometry, DH value or base pose FCL cannot take; an SRDF that is
        missing or malformed; an allowed pair naming an unknown link.
    SceneError
        An obstacle shape or pose FCL cannot take.

    Examples
    --------
    >>> from cspace_planner import ExactChecker, load_robot, load_scene
    >>> from cspace_planner.io.bundled import data_dir
    >>> chain = load_robot(data_dir("robots") / "planar_2r.urdf")
    >>> scene = load_scene(data_dir("scenes") / "planar_maze.yaml")
    >>> exact = ExactChecker(chain, scene)
    >>> exact.in_collision([0.0, 0.0]), exact.colliding_pairs([0.0, 0.0])
    (True, [('link_2', 'wall_east')])
    >>> exact.in_collision([-2.36, -2.17]), exact.distance([-2.36, -2.17]) > 0
    (False, True)
    >>> exact.in_collision_batch([[0.0, 0.0], [-2.36, -2.17]]).tolist()
    [True, False]
    """

    def __init__(
        self,
        chain: Chain,
        scene: Scene,
        *,
        self_collision: bool = True,
        allowed_pairs: Iterable[tuple[str, str]] = (),
        srdf: str | os.PathLike | None = None,
        padding: float = 0.0,
    ) -> None:
        fcl = import_fcl()
        padding = checked_padding(padding)
        check_geometry(chain, scene)
        self.chain, self.scene, self.padding = chain, scene, padding
        self.rules = SelfCollisionRules(chain, allowed_pairs=allowed_pairs, srdf=srdf)
        self.self_collision = bool(self_collision)
        self._fcl = fcl
        self._creq = fcl.CollisionRequest()
        self._dreq = fcl.DistanceRequest(enable_signed_distance=True)
        self._ureq = fcl.DistanceRequest()
        self._make_callbacks()

        index = self._add_robot(fcl, chain)
        self._add_obstacles(fcl, scene)
        # self pairs (flat indices) and the broadphase tasks that cover them
        pairs = self.rules.checked_geometry_pairs() if self.self_collision else []
        self._pa = np.array([index[a] for a, _ in pairs], dtype=int)
        self._pb = np.array([index[b] for _, b in pairs], dtype=int)
        self._pair_objs = [(self._objs[i], self._objs[j]) for i, j in zip(self._pa, self._pb)]
        self._tasks, self._task_mgrs = self._self_tasks(fcl, pairs, index)
        self._decide_base()
        self._gap_index = None  # body_gaps' entries, made on first use

    def _add_robot(self, fcl, chain) -> dict:
        """Every robot geometry, flattened: body index, pose in the body frame, link, local box, fcl
        object (the fixed base's placed once). Returns ``{(body, geometry): flat index}``."""
        flat, index = [], {}
        for body in chain.bodies:
            for gi, g in enumerate(body.collisions):
                index[(body.index, gi)] = len(flat)
                flat.append((body.index, g))
        self._body = np.array([b for b, _ in flat], dtype=int)
        self._local = np.array([g.pose for _, g in flat], dtype=float).reshape(-1, 4, 4)
        self._links = [g.link for _, g in flat]
        boxes = [local_box(g.shape) for _, g in flat]
        self._lc = np.array([c for c, _ in boxes]).reshape(-1, 3)
        self._lh = np.array([h for _, h in boxes]).reshape(-1, 3)
        self._objs = []
        for (b, g), pose in zip(flat, self._local):
            world = chain.base @ pose if b == 0 else np.eye(4)
            self._objs.append(fcl.CollisionObject(fcl_geometry(g.shape), fcl.Transform(world[:3, :3], world[:3, 3])))
        self._moving = np.flatnonzero(self._body > 0)
        self._moving_objs = [self._objs[i] for i in self._moving]
        self._moving_body, self._moving_local = self._body[self._moving], self._local[self._moving]
        self._static = np.flatnonzero(self._body == 0)
        return index

    def _add_obstacles(self, fcl, scene) -> None:
        """The obstacles: static fcl objects in one broadphase manager (the moving robot geometries
        in another), and their world boxes."""
        self._obs_objs = [
            fcl.CollisionObject(fcl_geometry(ob.shape), fcl.Transform(ob.pose[:3, :3], ob.pose[:3, 3]))
            for ob in scene.obstacles
        ]
        self._obs_names = [ob.name for ob in scene.obstacles]
        self._obs_c, self._obs_e = obstacle_boxes(scene.obstacles)
        self._scene_mgr = self._robot_mgr = None
        if self._obs_objs and len(self._moving):
            self._scene_mgr = _manager(fcl, self._obs_objs)
            self._robot_mgr = _manager(fcl, self._moving_objs)

    def _decide_base(self) -> None:
        """The fixed base against the obstacles never changes: its distance and touching pairs, once."""
        self._base_pairs, self._base_min = [], math.inf
        for i in self._static:
            for o, name in zip(self._obs_objs, self._obs_names):
                self._base_min = min(self._base_min, self._pair_distance(self._objs[i], o))
                if self._touches(self._objs[i], o):
                    self._base_pairs.append((self._links[i], name))
        if self._base_pairs:
            log.warning(
                "%s: the fixed base touches obstacle(s) %s; every configuration collides",
                self.scene.source or "<scene>",
                ", ".join(sorted({n for _, n in self._base_pairs})),
            )

    def _self_tasks(self, fcl, pairs, index):
        """Broadphase work covering the self pairs: ``(kind, a, b)`` with kind a :class:`_Task`."""
        bodies = self.chain.bodies
        by_body_pair: dict = {}
        for (j, gi), (k, gk) in pairs:
            by_body_pair.setdefault((j, k), []).append((gi, gk))
        mgrs: dict = {}

        def body_mgr(b):
            if b not in mgrs:
                mgrs[b] = _manager(fcl, [self._objs[index[(b, g)]] for g in range(len(bodies[b].collisions))])
            return mgrs[b]

        tasks = []
        for (j, k), gpairs in sorted(by_body_pair.items()):
            nj, nk = len(bodies[j].collisions), len(bodies[k].collisions)
            if len(gpairs) == nj * nk and nj * nk > 1:
                tasks.append((_Task.MANAGERS, body_mgr(j), body_mgr(k)))
                continue
            per = {}
            for gi, gk in gpairs:
                per.setdefault(gi, []).append(gk)
            for gi, gks in sorted(per.items()):
                a = self._objs[index[(j, gi)]]
                if len(gks) == nk and nk > 1:
                    tasks.append((_Task.OBJECT_MANAGER, a, body_mgr(k)))
                else:
                    tasks.extend((_Task.OBJECTS, a, self._objs[index[(k, gk)]]) for gk in gks)
        moving = [m for b, m in sorted(mgrs.items()) if b > 0]
        return tasks, moving

    # -- public queries ----------------------------------------------------------------
    def in_collision(self, q: ArrayLike) -> bool:
        """Whether one configuration collides.

        Parameters
        ----------
        q : (n,) float
            URDF joint values of the chain's active joints, rad or m.

        Returns
        -------
        bool
            True when a checked pair touches or is closer than the padding (or the fixed base
            touches an obstacle).

        Raises
        ------
        PlanningError
            ``q`` is not n finite numbers within ±Q_BOUND (the message names the joint).
        """
        q = self._config(q)
        if self._base_pairs:
            return True
        # one configuration: FK of the 1-D q is cheaper than a batch of one
        frames = self.chain.fk(q)[self._moving_body] @ self._moving_local
        for obj, rot, t in zip(self._moving_objs, frames[:, :3, :3], frames[:, :3, 3]):
            obj.setRotation(rot)
            obj.setTranslation(t)
        return self._check()

    def in_collision_batch(self, Q: ArrayLike) -> np.ndarray:
        """:meth:`in_collision` of many configurations.

        Parameters
        ----------
        Q : (m, n) float
            URDF joint values, one configuration per row, rad or m.

        Returns
        -------
        (m,) bool

        Raises
        ------
        PlanningError
            ``Q`` is not of shape (m, n), or a value is not finite or beyond ±Q_BOUND (the
            message names the row and the joint).
        """
        Q = self._configs(Q)
        if self._base_pairs:
            return np.ones(len(Q), dtype=bool)
        out = np.zeros(len(Q), dtype=bool)
        if len(Q) == 0 or not len(self._moving):
            return out
        objs, check = self._moving_objs, self._check
        for lo in range(0, len(Q), _CHUNK):  # FK and quaternions vectorised per chunk
            mv = self._frames(Q[lo : lo + _CHUNK])[:, self._moving]
            quats = quaternions_wxyz(mv[..., :3, :3]).tolist()
            trans = np.ascontiguousarray(mv[..., :3, 3])
            for i in range(len(mv)):
                for obj, qr, t in zip(objs, quats[i], trans[i]):
                    obj.setQuatRotation(qr)
                    obj.setTranslation(t)
                out[lo + i] = check()
        return out

    def distance(self, q: ArrayLike) -> float:
        """The minimum distance over all checked pairs at one configuration.

        Parameters
        ----------
        q : (n,) float
            URDF joint values, rad or m.

        Returns
        -------
        float
            m; <= 0 when touching: signed (minus the penetration depth) for pairs of
            primitives, 0 for a colliding pair that involves a mesh; +inf when nothing is
            checked. The padding is not subtracted.

        Raises
        ------
        PlanningError
            As :meth:`in_collision`.
        """
        frames = self._frames(self._config(q)[None])[0]
        self._place_matrices(frames)
        best = self._base_min
        if self._scene_mgr is not None:
            self._robot_mgr.update()
            flag = _Flag()
            self._scene_mgr.distance(self._robot_mgr, flag, self._distance_cb)
            best = min(best, flag.min)
        if len(self._pa):
            c, e = self._boxes(frames)
            gap = np.maximum(np.abs(c[self._pa] - c[self._pb]) - e[self._pa] - e[self._pb], 0.0)
            lower = np.linalg.norm(gap, axis=1)  # AABB distance: a lower bound of the pair's distance
            for p in np.argsort(lower, kind="stable"):
                if lower[p] >= best:
                    break
                best = min(best, self._pair_distance(*self._pair_objs[p]))
        return float(best)

    @property
    def gap_pairs(self) -> np.ndarray:
        """(E, 2) int — the body pairs ``(b, c)`` that :meth:`body_gaps` measures: every moving
        body with geometry against the obstacles (c = 0; joints 1 … b move body b against them),
        every pair of bodies with a checked self pair (b > c; joints c + 1 … b move body b
        against body c, the fixed base being body 0), and (0, 0), the fixed base against the
        obstacles, the same at every configuration, when there are both. Sorted; fixed per
        checker."""
        if self._gap_index is None:
            self._make_gap_index()
        return self._gap_index[0]

    def body_gaps(self, q: ArrayLike, caps: ArrayLike | None = None) -> np.ndarray:
        """(E,) float — for each body pair of :attr:`gap_pairs`, a lower bound on its distance at
        ``q``, m: the exact distance of its closest checked geometry pair (as :meth:`distance`
        measures a pair: signed for primitives, 0 for a touching mesh), or, where that exceeds
        ``caps`` ((E,) float, optional), some bound of at least the cap (the pairs' bounding
        boxes are not measured further). The minimum over the entries is :meth:`distance`
        when no cap is given. PlanningError as :meth:`in_collision`."""
        pairs = self.gap_pairs
        _, rob, obs, entry_of, base_entry = self._gap_index
        frames = self._frames(self._config(q)[None])[0]
        self._place_matrices(frames)
        best = np.full(len(pairs), np.inf)
        bound = np.full(len(pairs), np.inf)
        cap = np.full(len(pairs), np.inf) if caps is None else np.asarray(caps, dtype=float).reshape(len(pairs))
        c, e = self._boxes(frames)
        lows, who, objs = [], [], []
        if len(rob):  # moving geometry against obstacle: their world boxes' distance bounds the pair's
            gap = np.maximum(np.abs(c[rob] - self._obs_c[obs]) - e[rob] - self._obs_e[obs], 0.0)
            lows.append(np.linalg.norm(gap, axis=1))
            who.append(entry_of[: len(rob)])
            objs.extend((self._objs[i], self._obs_objs[o]) for i, o in zip(rob, obs))
        if len(self._pa):
            gap = np.maximum(np.abs(c[self._pa] - c[self._pb]) - e[self._pa] - e[self._pb], 0.0)
            lows.append(np.linalg.norm(gap, axis=1))
            who.append(entry_of[len(rob) :])
            objs.extend(self._pair_objs)
        if lows:
            low, ent = np.concatenate(lows), np.concatenate(who)
            for p in np.argsort(low, kind="stable"):
                k = ent[p]
                if low[p] >= best[k]:
                    continue  # cannot be closer than the pair already measured
                if low[p] >= cap[k]:
                    bound[k] = min(bound[k], low[p])
                    continue
                best[k] = min(best[k], self._pair_distance(*objs[p]))
        out = np.minimum(best, bound)
        if base_entry is not None:  # the fixed base against the obstacles, the same at every q
            out[base_entry] = min(out[base_entry], self._base_min)
        return out

    def _make_gap_index(self) -> None:
        """The entries of :meth:`body_gaps` and, per geometry pair it measures, its entry."""
        rob = np.repeat(self._moving, len(self._obs_objs)) if self._obs_objs else np.zeros(0, int)
        obs = np.tile(np.arange(len(self._obs_objs)), len(self._moving)) if self._obs_objs else np.zeros(0, int)
        world = [(int(self._body[i]), 0) for i in rob]
        own = [
            (int(max(self._body[i], self._body[j])), int(min(self._body[i], self._body[j])))
            for i, j in zip(self._pa, self._pb)
        ]
        base = self._obs_objs and len(self._static)
        keys = sorted(set(world) | set(own) | ({(0, 0)} if base else set()))
        index = {key: i for i, key in enumerate(keys)}
        entry_of = np.array([index[key] for key in world + own], dtype=int)
        base_entry = index[(0, 0)] if base else None
        self._gap_index = (np.array(keys, dtype=int).reshape(-1, 2), rob, obs, entry_of, base_entry)

    def colliding_pairs(self, q: ArrayLike) -> list[tuple[str, str]]:
        """The pairs in collision (or closer than the padding) at one configuration.

        Parameters
        ----------
        q : (n,) float
            URDF joint values, rad or m.

        Returns
        -------
        list of (str, str)
            Sorted, unique: robot–obstacle pairs as (URDF link, obstacle name), self pairs as
            (link, link) with the link of the lower body first.

        Raises
        ------
        PlanningError
            As :meth:`in_collision`.
        """
        frames = self._frames(self._config(q)[None])[0]
        self._place_matrices(frames)
        c, e = self._boxes(frames)
        pad = self.padding
        found = set(self._base_pairs)
        mv = self._moving
        if len(self._obs_objs) and len(mv):
            near = np.all(
                np.abs(c[mv, None, :] - self._obs_c[None]) <= e[mv, None, :] + self._obs_e[None] + pad, axis=2
            )
            for gi, oi in zip(*np.nonzero(near)):
                if self._touches(self._objs[mv[gi]], self._obs_objs[oi]):
                    found.add((self._links[mv[gi]], self._obs_names[oi]))
        if len(self._pa):
            near = np.all(np.abs(c[self._pa] - c[self._pb]) <= e[self._pa] + e[self._pb] + pad, axis=1)
            for p in np.flatnonzero(near):
                if self._touches(*self._pair_objs[p]):
                    found.add((self._links[self._pa[p]], self._links[self._pb[p]]))
        return sorted(found)

    def __repr__(self) -> str:
        return "ExactChecker(%d robot geometries, %d obstacles, %d self pairs, padding %g m)" % (
            len(self._objs),
            len(self._obs_objs),
            len(self._pa),
            self.padding,
        )

    # -- internals ---------------------------------------------------------------------
    def _config(self, q) -> np.ndarray:
        """``q`` as an (n,) float array; PlanningError unless it is n finite values within +-Q_BOUND."""
        names = self.chain.joint_names
        try:
            arr = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raise PlanningError(
                "joint values must be %d numbers (%s), got %r" % (len(names), ", ".join(names), q)
            ) from None
        if arr.shape != (len(names),):
            raise PlanningError(
                "joint values must be %d numbers (%s), got shape %s" % (len(names), ", ".join(names), arr.shape)
            )
        if not all(-Q_BOUND <= v <= Q_BOUND for v in arr.tolist()):  # False for NaN too
            self._refuse(arr[None])
        return arr

    def _configs(self, Q) -> np.ndarray:
        """``Q`` as an (m, n) float array, every value checked as in :meth:`_config`."""
        names = self.chain.joint_names
        try:
            arr = np.asarray(Q, dtype=float)
        except (TypeError, ValueError):
            raise PlanningError("Q must be an (m, %d) array of joint values, got %r" % (len(names), Q)) from None
        if arr.ndim != 2 or arr.shape[1] != len(names):
            raise PlanningError(
                "Q must be (m, %d) joint values (%s), got shape %s" % (len(names), ", ".join(names), arr.shape)
            )
        if not (np.abs(arr) <= Q_BOUND).all():
            self._refuse(arr)
        return arr

    def _refuse(self, Q: np.ndarray) -> None:
        """Raise PlanningError naming the first joint value of ``Q`` (m, n) that is not finite or too large."""
        i, k = (int(v[0]) for v in np.nonzero(~(np.abs(Q) <= Q_BOUND)))
        row = "" if len(Q) == 1 else "configuration %d: " % i
        value = float(Q[i, k])
        why = "is not finite" if not math.isfinite(value) else "is beyond +-%g" % Q_BOUND
        raise PlanningError(
            "%sjoint '%s' = %r %s (the exact checker takes finite joint values, rad or m)"
            % (row, self.chain.joint_names[k], value, why)
        )

    def _frames(self, Q: np.ndarray) -> np.ndarray:
        """(m, g, 4, 4) world poses of every robot geometry for configurations ``Q`` (m, n)."""
        return self.chain.fk(Q)[:, self._body] @ self._local

    def _place_matrices(self, frames) -> None:
        """Move the moving fcl objects to ``frames`` (g, 4, 4) (one configuration)."""
        mv = frames[self._moving]
        for obj, rot, t in zip(self._moving_objs, mv[:, :3, :3], mv[:, :3, 3]):
            obj.setRotation(rot)
            obj.setTranslation(t)

    def _boxes(self, frames) -> tuple[np.ndarray, np.ndarray]:
        """World AABB centres and half extents, each (g, 3), of every robot geometry at ``frames``."""
        rot = frames[:, :3, :3]
        c = frames[:, :3, 3] + np.einsum("gij,gj->gi", rot, self._lc)
        e = np.einsum("gij,gj->gi", np.abs(rot), self._lh)
        return c, e

    def _check(self) -> bool:
        """Collision verdict with the moving objects already placed."""
        flag = _Flag()
        padded = self.padding > 0.0
        if self._scene_mgr is not None:
            self._robot_mgr.update()
            if padded:
                self._scene_mgr.distance(self._robot_mgr, flag, self._padded_cb)
            else:
                self._scene_mgr.collide(self._robot_mgr, flag, self._collide_cb)
            if flag.hit:
                return True
        if not self._tasks:
            return False
        for m in self._task_mgrs:
            m.update()
        objects, managers = _Task.OBJECTS, _Task.MANAGERS
        if padded:
            cb, pad, dist = self._padded_cb, self.padding, self._pair_distance
            for kind, a, b in self._tasks:
                if kind is objects:
                    if dist(a, b) < pad:
                        return True
                else:
                    a.distance(b, flag, cb) if kind is managers else b.distance(a, flag, cb)
                    if flag.hit:
                        return True
            return False
        cb, collide, creq = self._collide_cb, self._fcl.collide, self._creq
        for kind, a, b in self._tasks:
            if kind is objects:
                if collide(a, b, creq):
                    return True
            else:
                a.collide(b, flag, cb) if kind is managers else b.collide(a, flag, cb)
                if flag.hit:
                    return True
        return False

    def _pair_distance(self, o1, o2) -> float:
        """Distance between two placed fcl objects, m: signed for primitives, 0 for a touching mesh.

        FCL's plain distance is the accurate one for separated pairs (its signed
        variant runs a looser GJK, off by up to ~1e-4 m); it reports -1 for
        intersecting primitives, which then get the signed (EPA) depth.
        """
        fcl = self._fcl
        if o1.getObjectType() == _OT_BVH or o2.getObjectType() == _OT_BVH:
            if fcl.collide(o1, o2, self._creq):
                return 0.0
            return float(fcl.distance(o1, o2, self._ureq))
        d = fcl.distance(o1, o2, self._ureq)
        if d > 0.0:
            return float(d)
        return min(float(fcl.distance(o1, o2, self._dreq)), 0.0)

    def _touches(self, o1, o2) -> bool:
        """Whether two placed objects collide (padding 0) or are closer than the padding."""
        if self.padding == 0.0:
            return self._fcl.collide(o1, o2, self._creq) > 0
        return self._pair_distance(o1, o2) < self.padding

    def _make_callbacks(self) -> None:
        """The broadphase callbacks: plain closures over the request objects, for speed."""
        collide, creq, pad, pair_distance = self._fcl.collide, self._creq, self.padding, self._pair_distance

        def collide_cb(o1, o2, flag):
            if collide(o1, o2, creq):
                flag.hit = True
                return True
            return False

        def padded_cb(o1, o2, flag):
            # returning ``pad`` as the running distance prunes pairs whose AABBs are farther apart
            if pair_distance(o1, o2) < pad:
                flag.hit = True
                return True, 0.0
            return False, pad

        def distance_cb(o1, o2, flag):
            d = pair_distance(o1, o2)
            if d < flag.min:
                flag.min = d
            # keep visiting every pair whose AABBs overlap: with a negative minimum
            # (penetration) another pair may still penetrate deeper
            return False, max(flag.min, _PRUNE)

        self._collide_cb, self._padded_cb, self._distance_cb = collide_cb, padded_cb, distance_cb


def checked_padding(padding) -> float:
    """``padding`` as a float, m; PlanningError unless it is a number in [0, MAX_OFFSET]."""
    try:
        if isinstance(padding, (str, bytes)):
            raise TypeError(padding)
        value = float(padding)
    except (TypeError, ValueError):
        raise PlanningError("padding must be a number of metres, got %r" % (padding,)) from None
    if not (math.isfinite(value) and 0.0 <= value <= MAX_OFFSET):
        raise PlanningError(
            "padding must be a finite number of metres, >= 0 and at most %g, got %r" % (MAX_OFFSET, value)
        )
    return value


def check_geometry(chain, scene) -> None:
    """Every number of ``chain`` and ``scene`` that reaches FCL must be one it can take.

    RobotModelError naming the link (or the DH table, or the base), SceneError naming
    the obstacle. The loaders already keep such values out; this covers a Chain or
    Scene built or changed in code.
    """
    src = chain.source or "<chain>"
    dh = chain.dh
    for what, arr in (("a", dh.a), ("alpha", dh.alpha), ("d", dh.d), ("theta", dh.theta), ("sign", dh.sign)):
        arr = np.asarray(arr, dtype=float)
        if not (np.all(np.isfinite(arr)) and np.all(np.abs(arr) <= MAX_OFFSET)):
            raise RobotModelError(
                "%s: the DH table's %s values are not finite and within %g: %s" % (src, what, MAX_OFFSET, arr)
            )
    problem = pose_problem(chain.base)
    if problem is not None:
        raise RobotModelError("%s: the chain's base transform: %s" % (src, problem))
    for body in chain.bodies:
        for g in body.collisions:
            problem = shape_problem(g.shape, max_length=MAX_OFFSET) or pose_problem(g.pose)
            if problem is not None:
                raise RobotModelError("%s: link '%s' collision geometry: %s" % (src, g.link, problem))
    for ob in scene.obstacles:
        problem = shape_problem(ob.shape, max_length=MAX_OFFSET) or pose_problem(ob.pose)
        if problem is not None:
            raise SceneError("%s: obstacle '%s': %s" % (scene.source or "<scene>", ob.name, problem))


def _manager(fcl, objects):
    """A set-up DynamicAABBTreeCollisionManager over ``objects``."""
    mgr = fcl.DynamicAABBTreeCollisionManager()
    mgr.registerObjects(list(objects))
    mgr.setup()
    return mgr
