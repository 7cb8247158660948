"""Denavit–Hartenberg kinematics: the conversion from joint axes to DH frames, and FK.

Pure functions of arrays. Convention: standard (distal) DH,
``T_{k-1,k} = Rz(theta_k) Tz(d_k) Tx(a_k) Rx(alpha_k)``; joint k turns (or slides)
about the z axis of frame F_{k-1}. The DH variable of joint k is
``theta_k = sign_k * q_k + theta0_k`` (revolute) or ``d_k = sign_k * q_k + d0_k``
(prismatic), with q the URDF joint position.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from .geometry import readonly

# Two lines count as parallel when the sine of their angle is below this, and
# as intersecting when their common normal is shorter than LENGTH_TOL metres.
ANGLE_TOL = 1e-9
LENGTH_TOL = 1e-9


class JointKind(Enum):
    REVOLUTE = "revolute"
    CONTINUOUS = "continuous"
    PRISMATIC = "prismatic"

    @property
    def is_revolute(self) -> bool:
        return self is not JointKind.PRISMATIC


@dataclass(frozen=True)
class DHTable:
    """Standard DH parameters of n joints, each an (n,) float array.

    a, alpha, d, theta : the constant parts, m and rad. For a revolute joint
        ``theta`` is the offset added to ``sign * q``; for a prismatic joint ``d`` is.
    sign : (n,) float, +1 or -1 — DH z axis along (+1) or against (-1) the URDF axis
    prismatic : (n,) bool
    """

    a: np.ndarray
    alpha: np.ndarray
    d: np.ndarray
    theta: np.ndarray
    sign: np.ndarray
    prismatic: np.ndarray

    def __post_init__(self):  # read-only copies: a chain's content hash holds for its lifetime
        for name in ("a", "alpha", "d", "theta", "sign", "prismatic"):
            object.__setattr__(self, name, readonly(getattr(self, name), bool if name == "prismatic" else float))

    @property
    def n(self) -> int:
        return len(self.a)

    def variables(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """DH ``(theta, d)``, each (..., n), for URDF joint values ``q`` (..., n)."""
        q = np.asarray(q, dtype=float)
        sq = self.sign * q
        theta = np.where(self.prismatic, self.theta, self.theta + sq)
        d = np.where(self.prismatic, self.d + sq, self.d)
        return theta, d

    def joint_transform(self, j: int, value) -> np.ndarray:
        """(..., 4, 4) — ``T_{j,j+1}`` of joint j (0-based) with its DH variable at ``value``
        (theta of a revolute joint, d of a prismatic one; float or array, broadcast)."""
        if self.prismatic[j]:
            return dh_matrix(self.a[j], self.alpha[j], value, self.theta[j])
        return dh_matrix(self.a[j], self.alpha[j], self.d[j], value)

    def link_transforms(self, q: np.ndarray) -> np.ndarray:
        """(..., n, 4, 4) — ``T_{k-1,k}(q_k)`` for every joint, for ``q`` of shape (..., n)."""
        theta, d = self.variables(q)
        return dh_matrix(self.a, self.alpha, d, theta)


def dh_matrix(a, alpha, d, theta) -> np.ndarray:
    """(..., 4, 4) — ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, broadcast over all inputs."""
    a, alpha, d, theta = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (a, alpha, d, theta)))
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    t = np.zeros(a.shape + (4, 4))
    t[..., 0, 0] = ct
    t[..., 0, 1] = -st * ca
    t[..., 0, 2] = st * sa
    t[..., 0, 3] = a * ct
    t[..., 1, 0] = st
    t[..., 1, 1] = ct * ca
    t[..., 1, 2] = -ct * sa
    t[..., 1, 3] = a * st
    t[..., 2, 1] = sa
    t[..., 2, 2] = ca
    t[..., 2, 3] = d
    t[..., 3, 3] = 1.0
    return t


def forward(base: np.ndarray, table: DHTable, q: np.ndarray) -> np.ndarray:
    """DH frames F_0 … F_n in the world: (..., n + 1, 4, 4) for ``q`` (..., n).

    Vectorised over the leading axes; the only loop is over the n joints.
    """
    q = np.asarray(q, dtype=float)
    links = table.link_transforms(q)
    out = np.empty(q.shape[:-1] + (table.n + 1, 4, 4))
    out[..., 0, :, :] = base
    for k in range(table.n):
        out[..., k + 1, :, :] = out[..., k, :, :] @ links[..., k, :, :]
    return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _perpendicular(z: np.ndarray, hint: np.ndarray) -> np.ndarray:
    """A unit vector ⟂ z, as close to ``hint`` as possible (world x, then y, as fall-backs)."""
    for h in (hint, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        v = h - np.dot(h, z) * z
        if np.linalg.norm(v) > 1e-6:
            return _unit(v)
    raise AssertionError("unreachable")


def _signed_angle(u: np.ndarray, v: np.ndarray, axis: np.ndarray) -> float:
    return float(np.arctan2(np.dot(np.cross(u, v), axis), np.dot(u, v)))


def dh_from_axes(
    points: np.ndarray, dirs: np.ndarray, prismatic: np.ndarray, *, x0_hint: np.ndarray | None = None
) -> tuple[np.ndarray, DHTable, np.ndarray]:
    """Standard DH frames for a chain of joint axes given at the zero configuration.

    Choices where DH leaves freedom: F_0 sits on axis 1 at the foot of its common
    normal with axis 2, with x_0 = x_1 (so theta0_1 = 0). Between parallel axes the
    common normal passes through the next joint's URDF origin, so d stays finite
    and frames stay at the URDF origins. Between intersecting axes x_k = ±(z_{k-1} × z_k),
    pointing at the next joint origin. F_n = F_{n-1} moved by joint n alone (a_n = alpha_n = 0).

    Parameters
    ----------
    points : (n, 3) float
        A point on each joint axis (the URDF joint origin), world, m.
    dirs : (n, 3) float
        The directions the DH z axes take (already sign-chosen; normalised here).
    prismatic : (n,) bool
    x0_hint : (3,) float, optional
        Preferred direction of x_0 when it is free (default world x).

    Returns
    -------
    base : (4, 4) float
        World → F_0.
    table : DHTable
        With ``sign`` all +1.
    frames : (n + 1, 4, 4) float
        F_0 … F_n in the world at q = 0.

    Examples
    --------
    Two parallel vertical axes 1 m apart: a = 1 m between them, no twist.

    >>> base, table, frames = dh_from_axes([[0, 0, 0], [1, 0, 0]], [[0, 0, 1], [0, 0, 1]], [False, False])
    >>> table.a.tolist(), table.alpha.tolist(), frames[2][:3, 3].tolist()
    ([1.0, 0.0], [0.0, 0.0], [1.0, 0.0, 0.0])
    """
    points = np.asarray(points, dtype=float)
    dirs = np.asarray(dirs, dtype=float)
    n = len(points)
    z = [_unit(dirs[k]) for k in range(n)]
    origins = [None] * (n + 1)
    xs = [None] * (n + 1)
    feet = [None] * n  # foot of the common normal (k, k+1) on axis k
    for k in range(n - 1):  # origin O_k on axis k+1 and x_k, from the common normal of axes k, k+1
        feet[k], origins[k + 1], xs[k + 1] = _common_normal(points, z, k)
    # F_0 on axis 1: at the foot of the first common normal; x_0 = x_1
    origins[0] = feet[0] if n >= 2 else points[0]
    hint = np.asarray(x0_hint, dtype=float) if x0_hint is not None else np.array([1.0, 0.0, 0.0])
    x_first = xs[1] if n >= 2 else None
    xs[0] = x_first if x_first is not None else _perpendicular(z[0], hint)
    # coincident axes leave x free: carry the previous one over (theta0 = 0)
    for k in range(1, n):
        if xs[k] is None:
            xs[k] = _perpendicular(z[k], xs[k - 1])
    # F_n: joint n alone, so x_n = x_{n-1}, origin O_{n-1}
    origins[n] = origins[n - 1]
    xs[n] = xs[n - 1]
    zf = z + [z[n - 1]]
    table = _dh_table(origins, xs, zf, feet, prismatic)
    frames = _frame_matrices(origins, xs, zf)
    return frames[0].copy(), table, frames


def _common_normal(points, z, k):
    """``(foot on axis k, origin O_k on axis k+1, x_k or None)`` of consecutive axes k, k+1
    (0-based): x_k along their common normal, None where it is free (coincident axes)."""
    n = len(points)
    p, u, r, v = points[k], z[k], points[k + 1], z[k + 1]
    cross = np.cross(u, v)
    sin = np.linalg.norm(cross)
    if not sin > ANGLE_TOL:  # parallel: the normal through the next joint's origin
        other = r
        foot = p + np.dot(r - p, u) * u
        gap = other - foot
        return foot, other, (_unit(gap) if np.linalg.norm(gap) > LENGTH_TOL else None)
    # closest points p + t u and r + s v; the cross-product form stays
    # accurate for nearly parallel axes (1 - (u.v)^2 would cancel)
    w = r - p
    c2 = sin * sin
    t = np.dot(np.cross(w, v), cross) / c2
    s = np.dot(np.cross(w, u), cross) / c2
    foot, other = p + t * u, r + s * v
    # the common normal of non-parallel lines is along u x v; taking its
    # direction from the cross product (not from the foot points, which
    # are far away for nearly parallel axes) keeps the frames accurate
    x = cross / sin
    gap = np.dot(other - foot, x)
    if abs(gap) <= LENGTH_TOL:
        other = foot
        # intersecting axes leave the sign of x free: point it at the next joint's
        # origin (so an arm stretched out at q = 0 has theta offsets of 0, not pi)
        ahead = next((points[j] - foot for j in range(k + 2, n) if np.linalg.norm(points[j] - foot) > LENGTH_TOL), None)
        if ahead is not None and np.dot(ahead, x) < -LENGTH_TOL:
            x = -x
    elif gap < 0:
        x = -x
    return foot, other, x


def _dh_table(origins, xs, zf, feet, prismatic) -> DHTable:
    """The DH parameters between consecutive frames (origins, x and z axes of F_0 … F_n)."""
    n = len(feet)
    a = np.zeros(n)
    alpha = np.zeros(n)
    d = np.zeros(n)
    theta = np.zeros(n)
    for k in range(n):  # joint k + 1 (0-based k): F_k → F_{k+1}
        zk, zk1 = zf[k], zf[k + 1]
        xk, xk1 = xs[k], xs[k + 1]
        foot = feet[k] if k < n - 1 else origins[k]
        d[k] = np.dot(foot - origins[k], zk)
        a[k] = np.dot(origins[k + 1] - foot, xk1)
        alpha[k] = _signed_angle(zk, zk1, xk1)
        theta[k] = _signed_angle(xk, xk1, zk)
    return DHTable(a=a, alpha=alpha, d=d, theta=theta, sign=np.ones(n), prismatic=np.asarray(prismatic, bool))


def _frame_matrices(origins, xs, zf) -> np.ndarray:
    """(n + 1, 4, 4) — the frames with these origins and x, z axes (y = z × x)."""
    frames = np.empty((len(origins), 4, 4))
    for k in range(len(origins)):
        frames[k] = np.eye(4)
        frames[k, :3, 0] = xs[k]
        frames[k, :3, 2] = zf[k]
        frames[k, :3, 1] = np.cross(zf[k], xs[k])
        frames[k, :3, 3] = origins[k]
    return frames


# -- lever geometry: distance bounds from joint axes, at every configuration ----


@dataclass(frozen=True)
class JointOrigins:
    """A chain's URDF joint origins and the distance bounds between them that hold at
    every configuration (docs/design.md, section 6.2). Joints are 0-based here.

    points : (n, 3) float — joint j's origin P_j (on its axis) in the world at q = 0, m
    links : (n - 1,) float — ``links[i] >= |P_{i+1} - P_i|`` at every configuration: both
        origins are fixed in the body between joints i and i + 1 (P_i, on axis i, also in
        the body before it), so the distance at q = 0 holds, plus joint i's largest
        |travel| when it is prismatic (P_{i+1} then slides away from P_i)
    offsets : (n - 1,) float — the distance of P_{j+1} from joint j's axis (fixed across a
        revolute joint j: both lie in the body it turns)
    """

    points: np.ndarray
    links: np.ndarray
    offsets: np.ndarray

    def link_sum(self, first: int, stop: int, start: float = 0.0) -> float:
        """``start + links[first] + … + links[stop - 1]``, added left to right (``start``
        when ``stop <= first``): a bound on the path P_first → P_stop through the origins."""
        total = start
        for i in range(first, stop):
            total += self.links[i]
        return total

    def axis_to_origin(self, j: int, m: int) -> float:
        """A bound on the distance of P_m from joint j's axis at every configuration, for
        m >= j: 0 for m == j (P_j is on the axis), else
        ``offsets[j] + (links[j + 1] + … + links[m - 1])``."""
        if m == j:
            return 0.0
        return self.offsets[j] + self.link_sum(j + 1, m)


def joint_origins(chain) -> JointOrigins:
    """The :class:`JointOrigins` of a chain (a ``robot.Chain``: ``fk``, ``axis_points``,
    ``lower``, ``upper``, ``prismatic``), measured at q = 0."""
    frames = chain.fk(np.zeros(chain.n))
    pts = [(frames[i] @ np.append(chain.axis_points[i], 1.0))[:3] for i in range(chain.n)]
    dirs = [frames[i][:3, 2] for i in range(chain.n)]
    travel = np.maximum(np.abs(chain.lower), np.abs(chain.upper))
    prism = chain.prismatic
    links, offsets = [], []
    for i in range(chain.n - 1):
        links.append(float(np.linalg.norm(pts[i + 1] - pts[i])) + (travel[i] if prism[i] else 0.0))
        v = pts[i + 1] - pts[i]
        offsets.append(float(np.linalg.norm(v - np.dot(v, dirs[i]) * dirs[i])))
    points = np.array(pts, dtype=float).reshape(chain.n, 3)
    return JointOrigins(points=readonly(points), links=readonly(links), offsets=readonly(offsets))


def joint_levers(chain) -> np.ndarray:
    """(n,) float — R_j: the largest distance any point of bodies j+1 … n (the bodies joint
    j moves, 0-based j) can have from joint j's axis at any configuration, m; 1 for a
    prismatic joint (its motion is a translation). A motion dq moves no point of the robot
    farther than ``sum_j R_j |dq_j|``. The largest of :func:`body_levers` over the bodies.
    """
    return body_levers(chain).max(axis=1)


def body_levers(chain) -> np.ndarray:
    """(n, n + 1) float — R[j, b]: a bound on the distance of any point of body b from joint
    j's axis (0-based j) at any configuration, m, for the bodies joint j moves (b > j); 1 for
    a prismatic joint j; 0 for the bodies it does not move (b <= j). A motion dq moves no
    point of body b farther than ``sum_j R[j, b] |dq_j|``, and body b relative to an earlier
    body c by at most ``sum_{c <= j < b} R[j, b] |dq_j|`` (joints before c move both rigidly).

    Body b's collision geometry lies within ``reach[b]`` (:func:`body_reach`) of the origin of
    the joint that carries it; its distance from axis j is at most ``axis_to_origin(j, b - 1) +
    reach[b]`` (:class:`JointOrigins`).
    """
    origins = joint_origins(chain)
    reach = body_reach(chain, origins)
    out = np.zeros((chain.n, chain.n + 1))
    for b in range(1, chain.n + 1):
        r = reach[b]
        for j in range(b):
            out[j, b] = 1.0 if chain.prismatic[j] else origins.axis_to_origin(j, b - 1) + r
    return out


def body_reach(chain, origins: JointOrigins | None = None) -> list[float]:
    """(n + 1) floats — ``reach[b]``: how far body b's collision geometry extends from P_{b-1}, the
    origin of the joint that carries it (its shapes' bounding spheres at q = 0, fixed in the body),
    m; 0 for a body without geometry and for the base (``reach[0]``). P_{b-1} lies on the joint's
    axis, so a revolute joint keeps the bound; a prismatic one slides the body away from it, and
    its largest |travel| is not included (add it where P_{b-1} is taken fixed in body b - 1)."""
    origins = joint_origins(chain) if origins is None else origins
    frames = chain.fk(np.zeros(chain.n))
    reach = [0.0] * (chain.n + 1)
    for b in range(1, chain.n + 1):
        for g in chain.bodies[b].collisions:
            c = frames[b][:3, :3] @ g.pose[:3, 3] + frames[b][:3, 3]
            reach[b] = max(reach[b], float(np.linalg.norm(c - origins.points[b - 1])) + g.shape.bounding_radius())
    return reach
