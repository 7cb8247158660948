"""The robot as the engine sees it: a Denavit–Hartenberg ``Chain`` of rigid bodies.

``Chain`` is pure data plus forward kinematics: active joints with kinds and limits, the
DH table, the base transform, and the bodies (collision geometry in each body's DH frame).
:func:`cspace_planner.io.robot.load_robot` makes one from a URDF; it can be made in code too.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import RobotModelError
from .geometry import Shape, Visual, readonly
from .kinematics import DHTable, JointKind, forward


@dataclass(frozen=True, eq=False)
class Geometry:
    """One collision element of a body.

    link : str — the URDF link it belongs to
    shape : Shape
    pose : (4, 4) float — pose of the shape's frame in the body's DH frame
    """

    link: str
    shape: Shape
    pose: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "pose", readonly(self.pose))


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid body of the chain: body 0 is fixed to the world, body k moves with joint k.

    links : names of the URDF links it carries (the first is the one the joint enters)
    link_frames : {link name: (4, 4)} — each link's frame in the body's DH frame
    """

    index: int
    links: tuple[str, ...]
    link_frames: dict
    collisions: tuple[Geometry, ...] = ()
    visuals: tuple[Visual, ...] = ()

    @property
    def name(self) -> str:
        return self.links[0]


@dataclass(frozen=True, eq=False)
class Chain:
    """A serial chain in standard DH form.

    joint_names : n str — the active joints, in chain order
    kinds : n JointKind
    lower, upper : (n,) float — URDF limits (continuous joints: [-pi, pi]), rad or m
    dh : DHTable — a, alpha, d, theta offsets and signs of every joint
    base : (4, 4) float — the pose of F_0 in the world (the URDF root link's frame)
    bodies : n + 1 Body — body 0 fixed to the world, body k carried by joint k
    axis_points : (n, 3) float — each joint's URDF origin in F_{k-1} (on its z axis), m
    locked : {joint name: value} — every other movable joint, at its locked value
    source : Path of the URDF; root_link, tip_link : str
    """

    joint_names: tuple[str, ...]
    kinds: tuple[JointKind, ...]
    lower: np.ndarray
    upper: np.ndarray
    dh: DHTable
    base: np.ndarray
    bodies: tuple[Body, ...]
    axis_points: np.ndarray
    locked: dict = field(default_factory=dict)
    source: Path | None = None
    root_link: str = ""
    tip_link: str = ""

    def __post_init__(self):  # read-only copies: the content hash holds for the chain's lifetime
        for name in ("lower", "upper", "base", "axis_points"):
            object.__setattr__(self, name, readonly(getattr(self, name)))
        object.__setattr__(self, "locked", dict(self.locked))

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def wrap(self) -> np.ndarray:
        """(n,) bool — continuous joints (SO(2) topology)."""
        return np.array([k is JointKind.CONTINUOUS for k in self.kinds], dtype=bool)

    @property
    def prismatic(self) -> np.ndarray:
        return np.array([k is JointKind.PRISMATIC for k in self.kinds], dtype=bool)

    # -- kinematics -------------------------------------------------------
    def fk(self, q) -> np.ndarray:
        """DH frames F_0 … F_n in the world frame.

        q : (n,) or (m, n) float — URDF joint positions, rad or m
        returns (n + 1, 4, 4) or (m, n + 1, 4, 4) float
        """
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (self.n,):
            raise ValueError("q must have %d joint values, got shape %s" % (self.n, q.shape))
        return forward(self.base, self.dh, q)

    def body_of(self, link: str) -> int:
        """Index of the body that carries URDF link ``link``."""
        for body in self.bodies:
            if link in body.link_frames:
                return body.index
        raise RobotModelError(
            "%s: link '%s' is not part of the chain's bodies (%s)"
            % (self.source, link, ", ".join(b.name for b in self.bodies))
        )

    def link_pose(self, q, link: str) -> np.ndarray:
        """World pose of URDF link ``link`` through the DH model.

        q : (n,) or (m, n) float; returns (4, 4) or (m, 4, 4) float
        """
        k = self.body_of(link)
        frames = self.fk(q)
        return frames[..., k, :, :] @ self.bodies[k].link_frames[link]

    def sample(self, m: int, rng: np.random.Generator) -> np.ndarray:
        """(m, n) float — configurations drawn uniformly within the limits."""
        return rng.uniform(self.lower, self.upper, size=(m, self.n))

    def digest(self) -> str:
        """Content hash of the model: joints, limits, DH table, base, and every body's geometry
        (computed once per chain: its arrays are read-only; ``dataclasses.replace`` makes a new
        chain, with its own hash)."""
        known = self.__dict__.get("_content_digest")
        if known is None:
            known = _digest(self)
            object.__setattr__(self, "_content_digest", known)
        return known

    def describe(self) -> str:
        """Multi-line text: active joints, DH table, locked joints, base transform."""
        lines = [
            "robot %s (root %s, tip %s), %d active joints"
            % (self.source.name if self.source else "<memory>", self.root_link, self.tip_link, self.n)
        ]
        lines.append("  %-3s %-24s %-11s %12s %12s" % ("#", "joint", "kind", "lower", "upper"))
        for k, (name, kind) in enumerate(zip(self.joint_names, self.kinds)):
            unit = "m" if kind is JointKind.PRISMATIC else "rad"
            lines.append(
                "  %-3d %-24s %-11s %12.6g %12.6g %s" % (k + 1, name, kind.value, self.lower[k], self.upper[k], unit)
            )
        lines.append("DH table (standard, distal: T = Rz(theta) Tz(d) Tx(a) Rx(alpha); variable = sign * q + offset)")
        lines.append(
            "  %-3s %12s %12s %12s %12s %5s  %s"
            % ("#", "a [m]", "alpha [rad]", "d [m]", "theta [rad]", "sign", "variable")
        )
        t = self.dh
        clean = [np.where(np.abs(v) < 5e-13, 0.0, v) for v in (t.a, t.alpha, t.d, t.theta)]
        for k in range(self.n):
            var = "d" if t.prismatic[k] else "theta"
            lines.append(
                "  %-3d %12.6f %12.6f %12.6f %12.6f %+5d  %s"
                % (k + 1, clean[0][k], clean[1][k], clean[2][k], clean[3][k], int(t.sign[k]), var)
            )
        if self.locked:
            lines.append("locked joints:")
            for name, value in self.locked.items():
                lines.append("  %-24s %12.6g" % (name, value))
        else:
            lines.append("locked joints: none")
        lines.append("base transform (world -> F_0):")
        for row in np.where(np.abs(self.base) < 5e-13, 0.0, self.base):
            lines.append("  [%s]" % " ".join("%10.6f" % v for v in row))
        lines.append("bodies:")
        for b in self.bodies:
            lines.append(
                "  %d %-20s links: %s; %d collision shapes" % (b.index, b.name, ", ".join(b.links), len(b.collisions))
            )
        return "\n".join(lines)


# -- loading -------------------------------------------------------------------


def _digest(chain: Chain) -> str:
    h = hashlib.sha256(b"cspace-planner chain v1")
    for arr in (
        chain.lower,
        chain.upper,
        chain.dh.a,
        chain.dh.alpha,
        chain.dh.d,
        chain.dh.theta,
        chain.dh.sign,
        chain.base,
    ):
        h.update(np.round(np.asarray(arr, dtype=float), 12).tobytes())
    h.update(repr((chain.joint_names, [k.value for k in chain.kinds])).encode())
    for b in chain.bodies:
        h.update(repr(b.links).encode())
        for g in b.collisions:
            h.update(g.link.encode())
            h.update(g.shape.digest().encode())
            h.update(np.round(g.pose, 12).tobytes())
    return h.hexdigest()
