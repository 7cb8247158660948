"""Envelope bits of a level tree: a prefix cell whose distal bodies, swept over every value of
their joints, reach no obstacle (docs/design.md, "The level tree").

For a prefix cell (i_1 … i_l) of level l, the bodies l+1 … n are moved by joints l+1 … n. Every
point of them lies, at every configuration, within ``radius[l]`` of the origin P_l of joint l+1
on its axis (``kinematics.JointOrigins``: P_{b-1} is within ``links[l] + … + links[b-2]`` of P_l,
and body b's geometry within its reach of P_{b-1}). P_l is fixed in body l, so it moves with
joints 1 … l only: within the cell, by at most ``sum_j h_j axis_to_origin(j, l)`` from where it
is at the cell's centre (h_j the half-widths; h_j itself for a prismatic joint). So when a ball
about P_l at the centre, of that radius plus that motion plus the build's margin, touches no
obstacle (FCL: primitives are solid, meshes are surfaces, as for the exact checker), no distal
body can touch one anywhere below the cell.

What the bit does. The rows of the deeper levels under such a cell need no FFT evaluation: their
obstacle part is free. Self-collision stays: pairs of bodies a few joints apart are the exact-
distance tables' (``engine.selftable``), evaluated as for any row; the pairs the FFT rows cover
(a distal body against an earlier body more than NEAR_GAP joints before it, the base included)
are checked by the same ball against that body's geometry at the centre, its relative motion
bounded by the same sum. A level whose distal bodies have an FFT pair with another distal body
has no envelope bits (none for up to 7 joints: such a pair is at least NEAR_GAP + 2 joints apart
below level 3).

The bits are computed when a row asks for them and kept per prefix (one FCL ball test each, one at a
time: the tests move the same FCL objects, so threads sharing a tree wait for each other); they depend
on the chain, scene, grid and rules alone, so lazy and eager rows are the same.
"""

from __future__ import annotations

import threading

import numpy as np

from ..collision.exact import fcl_geometry, import_fcl, obstacle_boxes
from ..model.kinematics import body_reach, joint_origins

TOLERANCE = 1e-6  # m added to every ball: FCL's narrow phase is exact to about this


class Envelopes:
    """The envelope bits of one level tree's prefix cells (see the module docstring).

    ``free(l, prefix)``: whether the prefix cell ``prefix`` (l ints) of level l has an envelope
    (dense <= l < n); memoised. ``levels``: the levels that have them."""

    def __init__(self, chain, scene, lower, upper, res, margin: float, far_owners: dict) -> None:
        """``far_owners``: per body m (> dense), the earlier bodies j its FFT rows check it with
        (the rules' pairs not in its near tables)."""
        self.chain = chain
        self._fcl = import_fcl()
        n = chain.n
        self._lower = np.asarray(lower, dtype=float)
        self._width = (np.asarray(upper, dtype=float) - self._lower) / np.asarray(res, dtype=float)
        origins = joint_origins(chain)
        zero = chain.fk(np.zeros(n))
        self._axis = [np.linalg.solve(zero[lv], np.append(origins.points[lv], 1.0)) for lv in range(n)]
        reach = body_reach(chain, origins)
        for b in range(1, n + 1):
            if chain.prismatic[b - 1]:  # body b slides along joint b's axis, away from P_{b-1}
                reach[b] += float(max(abs(chain.lower[b - 1]), abs(chain.upper[b - 1])))
        self._radius = {}
        self._motion = {}
        self._owners = {}
        for lv in range(1, n):
            distal = range(lv + 1, n + 1)
            owners = set()
            for m in distal:
                owners |= set(far_owners.get(m, ()))
            if any(j > lv for j in owners):
                continue  # an FFT pair between two distal bodies: no ball covers it
            self._radius[lv] = margin + TOLERANCE + max(origins.link_sum(lv, b - 1) + reach[b] for b in distal)
            half = self._width[:lv] / 2.0
            self._motion[lv] = sum(
                float(half[j]) * (1.0 if chain.prismatic[j] else origins.axis_to_origin(j, lv)) for j in range(lv)
            )
            self._owners[lv] = sorted(owners)
        self._obstacles = [
            (self._fcl.CollisionObject(fcl_geometry(ob.shape), self._transform(ob.pose)), ob) for ob in scene.obstacles
        ]
        self._obs_c, self._obs_e = obstacle_boxes(scene.obstacles)
        self._bodies = {}  # body j -> its fcl objects (placed per test)
        self._req = self._fcl.CollisionRequest()
        self._memo = {lv: {} for lv in self._radius}
        self._lock = threading.Lock()  # the memo: each bit tested once
        self._test_lock = threading.Lock()  # one test at a time: the tests move the same FCL objects
        self.tested = {lv: 0 for lv in self._radius}
        self.free_count = {lv: 0 for lv in self._radius}

    @property
    def levels(self) -> tuple[int, ...]:
        """The levels l whose prefix cells have envelope bits."""
        return tuple(sorted(self._radius))

    def radius(self, lv: int) -> float:
        """The ball's radius at level l before the prefix motion: every distal point's bound plus
        the margin and TOLERANCE, m."""
        return self._radius[lv]

    def known(self, lv: int) -> dict:
        """The bits of level ``lv`` tested so far: a copy ``{prefix (lv ints): bool}``."""
        return dict(self._memo.get(lv, {}))

    def held(self, lv: int, prefix: tuple) -> bool:
        """The bit of ``prefix`` at level ``lv`` if it has been tested, else False (nothing is
        computed)."""
        return bool(self._memo.get(lv, {}).get(prefix, False))

    def free(self, lv: int, prefix: tuple) -> bool:
        """Whether no distal body of the prefix cell ``prefix`` (l cell indices) can touch an
        obstacle, or an earlier body the FFT rows check it with, anywhere below it."""
        memo = self._memo.get(lv)
        if memo is None:
            return False
        out = memo.get(prefix)
        if out is None:
            with self._lock:
                out = memo.get(prefix)
                if out is None:
                    out = memo[prefix] = self._test(lv, prefix)
                    self.tested[lv] += 1
                    self.free_count[lv] += int(out)
        return out

    def _test(self, lv: int, prefix: tuple) -> bool:
        with self._test_lock:  # free() holds the memo's lock; this one guards the FCL objects
            return self._ball_test(lv, prefix)

    def ball(self, lv: int, prefix: tuple) -> tuple[np.ndarray, float, np.ndarray]:
        """``(centre (3,), radius, frames)``: the ball the bit of ``prefix`` (level ``lv``) is tested
        with — about P_l at the cell's centre, holding every point of the distal bodies at every
        configuration of the cell (the radius, the prefix motion, the margin and TOLERANCE) —
        and the chain's frames at that centre (distal joints at 0)."""
        q = np.zeros(self.chain.n)
        q[:lv] = self._lower[:lv] + (np.asarray(prefix, dtype=float) + 0.5) * self._width[:lv]
        frames = self.chain.fk(q)
        return (frames[lv] @ self._axis[lv])[:3], self._radius[lv] + self._motion[lv], frames

    def _ball_test(self, lv: int, prefix: tuple) -> bool:
        centre, radius, frames = self.ball(lv, prefix)
        if len(self._obs_c):
            gap = np.maximum(np.abs(self._obs_c - centre) - self._obs_e - radius, 0.0)
            near = np.flatnonzero(~gap.any(axis=1))  # obstacles whose box the ball's box meets
        else:
            near = ()
        fcl = self._fcl
        ball = fcl.CollisionObject(fcl.Sphere(radius), fcl.Transform(np.eye(3), centre))
        for i in near:
            if fcl.collide(ball, self._obstacles[i][0], self._req):
                return False
        for j in self._owners[lv]:
            pose = self.chain.base if j == 0 else frames[j]
            for g, obj in self._body(j):
                world = pose @ g.pose
                obj.setTransform(self._transform(world))
                if fcl.collide(ball, obj, self._req):
                    return False
        return True

    def _body(self, j: int) -> list:
        objs = self._bodies.get(j)
        if objs is None:
            objs = self._bodies[j] = [
                (g, self._fcl.CollisionObject(fcl_geometry(g.shape), self._transform(np.eye(4))))
                for g in self.chain.bodies[j].collisions
            ]
        return objs

    def _transform(self, pose):
        return self._fcl.Transform(pose[:3, :3], pose[:3, 3])
