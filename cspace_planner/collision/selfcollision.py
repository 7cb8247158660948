"""Which pairs of robot geometries a self-collision check looks at.

This module owns the rules, shared by the exact checker and the C-space engine:

* bodies ``j`` and ``k`` of a :class:`~cspace_planner.model.chain.Chain` are *adjacent*
  when ``|j - k| == 1`` (body 0 is the fixed base); a body is never checked
  against itself or against an adjacent body;
* a geometry of body ``j`` and one of a non-adjacent body ``k`` are checked
  unless their URDF links form an *allowed pair*, given explicitly or as the
  ``<disable_collisions link1=".." link2=".."/>`` entries of a MoveIt SRDF.

It also reads those SRDF entries (:func:`parse_srdf`).
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path
from typing import NamedTuple
from xml.parsers import expat

import numpy as np

from ..errors import RobotModelError
from ..io.urdf import is_file

log = logging.getLogger(__name__)

__all__ = ["parse_srdf", "SelfCollisionRules", "GeometryRef", "GeometryPair", "EarlierGeometry"]


class GeometryRef(NamedTuple):
    """One collision geometry of a chain: ``chain.bodies[body].collisions[index]``."""

    body: int
    index: int


class GeometryPair(NamedTuple):
    """A checked self-collision pair; ``first.body < second.body - 1``."""

    first: GeometryRef
    second: GeometryRef


class EarlierGeometry(NamedTuple):
    """A geometry of an earlier body that a later body's geometries are checked against."""

    body: int
    index: int  # into ``chain.bodies[body].collisions``
    mask: np.ndarray  # (geometries of the later body,) bool: which of them it is checked against


def parse_srdf(path) -> frozenset:
    """The ``disable_collisions`` pairs of a MoveIt SRDF.

    path : str or Path — the SRDF file

    Returns a frozenset of frozensets ``{link1, link2}`` (URDF link names). An
    entry naming the same link twice says nothing and is skipped with a warning.
    Raises RobotModelError naming the file (and the line, for XML errors and for
    an entry without both link attributes) when the file is missing or malformed.
    """
    try:
        path = Path(path)
    except TypeError:
        raise RobotModelError("an SRDF must be given as a path, got %r" % (path,)) from None
    if not is_file(path):
        raise RobotModelError("%s: SRDF file not found" % path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RobotModelError("%s: cannot read SRDF: %s" % (path, exc)) from None
    parser = expat.ParserCreate()
    tags = []  # (tag, attributes, line) of every start tag, in document order

    def start(tag, attrs):
        tags.append((tag, attrs, parser.CurrentLineNumber))

    parser.StartElementHandler = start
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise RobotModelError(
            "%s:%d: SRDF is not well-formed XML: %s" % (path, exc.lineno, expat.ErrorString(exc.code))
        ) from None
    if tags[0][0] != "robot":
        raise RobotModelError("%s:%d: SRDF root element must be <robot>, got <%s>" % (path, tags[0][2], tags[0][0]))
    pairs = set()
    for tag, attrs, line in tags:
        if tag != "disable_collisions":
            continue
        a, b = attrs.get("link1"), attrs.get("link2")
        if not a or not b:
            raise RobotModelError("%s:%d: <disable_collisions> needs both link1 and link2" % (path, line))
        if a == b:
            log.warning("%s:%d: <disable_collisions> names link '%s' twice; skipped", path, line, a)
            continue
        pairs.add(frozenset((a, b)))
    return frozenset(pairs)


class SelfCollisionRules:
    """The checked geometry pairs of a chain.

    chain : Chain
    allowed_pairs : iterable of (link_a, link_b) — URDF link names whose contact is
        allowed; an unknown name raises RobotModelError
    srdf : str or Path, optional — a MoveIt SRDF whose ``disable_collisions`` pairs
        are allowed too; pairs naming links the chain does not have are skipped
        with a warning (SRDFs often cover parts of the robot outside the chain)
    """

    def __init__(self, chain, *, allowed_pairs=(), srdf=None):
        self.chain = chain
        self._body_of = {ln: b.index for b in chain.bodies for ln in b.links}
        listed = set()
        try:
            allowed_pairs = list(allowed_pairs or ())
        except TypeError:
            raise RobotModelError(
                "%s: allowed_pairs must be a list of (link, link) pairs, got %r" % (chain.source, allowed_pairs)
            ) from None
        for pair in allowed_pairs:
            try:
                a, b = pair
            except (TypeError, ValueError):
                raise RobotModelError("%s: allowed pair %r must be two link names" % (chain.source, pair)) from None
            for ln in (a, b):
                if not isinstance(ln, str):
                    raise RobotModelError("%s: allowed pair %r must be two link names" % (chain.source, pair))
                if ln not in self._body_of:
                    raise RobotModelError(
                        "%s: allowed pair (%s, %s) names unknown link '%s' (links: %s)"
                        % (chain.source, a, b, ln, ", ".join(self._body_of))
                    )
            if a != b:
                listed.add(frozenset((a, b)))
        if srdf is not None:
            for pair in parse_srdf(srdf):
                unknown = sorted(ln for ln in pair if ln not in self._body_of)
                if unknown:
                    log.warning(
                        "%s: disable_collisions pair (%s) names link(s) %s that the chain of %s does not have; skipped",
                        srdf,
                        ", ".join(sorted(pair)),
                        ", ".join(unknown),
                        chain.source,
                    )
                    continue
                listed.add(pair)
        self.listed = frozenset(listed)
        self._pairs = self._compute_pairs()

    # -- queries ------------------------------------------------------------------
    def allowed(self, link_a: str, link_b: str) -> bool:
        """True when contact between the two URDF links is never reported.

        That is when they are the same link, ride on the same or adjacent bodies,
        or form an allowed pair. RobotModelError for a link the chain does not have.
        """
        for ln in (link_a, link_b):
            if not isinstance(ln, str) or ln not in self._body_of:
                raise RobotModelError(
                    "%s: unknown link '%s' (links: %s)" % (self.chain.source, ln, ", ".join(self._body_of))
                )
        if abs(self._body_of[link_a] - self._body_of[link_b]) <= 1:
            return True
        return frozenset((link_a, link_b)) in self.listed

    def checked_geometry_pairs(self) -> list[GeometryPair]:
        """Every checked pair ``((j, gi), (k, gk))`` with ``j < k - 1``, as :class:`GeometryPair`.

        j, k : body indices; gi, gk : indices into ``chain.bodies[j].collisions``
        and ``chain.bodies[k].collisions``; sorted by ``(j, gi, k, gk)``.
        """
        return list(self._pairs)

    def obstacle_geometries_for(self, k: int) -> list[EarlierGeometry]:
        """Earlier geometries that body ``k`` must be checked against.

        Returns ``[(j, gi, mask), ...]`` (:class:`EarlierGeometry`) for bodies ``j < k - 1``: geometry ``gi``
        of body ``j`` with ``mask`` (len(chain.bodies[k].collisions),) bool saying
        which geometries of body k it is checked against. Entries whose mask would
        be all False are left out.
        """
        if not 0 <= k < len(self.chain.bodies):
            raise IndexError("body index %d out of range 0..%d" % (k, len(self.chain.bodies) - 1))
        nk = len(self.chain.bodies[k].collisions)
        masks: dict = {}
        for (j, gi), (kk, gk) in self._pairs:
            if kk == k:
                masks.setdefault((j, gi), np.zeros(nk, dtype=bool))[gk] = True
        return [EarlierGeometry(j, gi, masks[(j, gi)]) for (j, gi) in sorted(masks)]

    def digest(self) -> str:
        """Content hash (hex SHA-256) of the checked pairs, with their link names."""
        h = hashlib.sha256(b"cspace-planner self-collision rules v1")
        bodies = self.chain.bodies
        for (j, gi), (k, gk) in self._pairs:
            h.update(repr((j, gi, bodies[j].collisions[gi].link, k, gk, bodies[k].collisions[gk].link)).encode())
        return h.hexdigest()

    def __repr__(self) -> str:
        return "SelfCollisionRules(%s: %d checked geometry pairs, %d allowed link pairs)" % (
            self.chain.source.name if self.chain.source else "<chain>",
            len(self._pairs),
            len(self.listed),
        )

    # -- internals ----------------------------------------------------------------
    def _compute_pairs(self) -> tuple:
        bodies = self.chain.bodies
        out = []
        for j, bj in enumerate(bodies):
            for k in range(j + 2, len(bodies)):
                for gi, a in enumerate(bj.collisions):
                    for gk, b in enumerate(bodies[k].collisions):
                        if frozenset((a.link, b.link)) not in self.listed:
                            out.append(GeometryPair(GeometryRef(j, gi), GeometryRef(k, gk)))
        return tuple(sorted(out))
