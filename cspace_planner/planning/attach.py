"""Certified attachment of a start or goal that lies outside the certified-free cells.

The map is conservative: a collision-free configuration close to an obstacle can
sit in a cell that is not certified free. Such an endpoint is joined to a nearby
certified-free cell by a straight motion certified with clearance bubbles: if the
exact clearance at q is δ, every q' with Σ_j |q'_j - q_j| R_j < δ is collision-free,
where R_j bounds how far any point of the robot can be from joint j's axis (1 for a
prismatic joint) — moving the joints one at a time, no point moves further than
that sum, and no gap of δ can close. The motion is walked bubble by bubble.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from ..errors import PlanningError
from ..model.geometry import TWO_PI
from .ompl_adapter import finite_joint_values

log = logging.getLogger(__name__)


def _margin(margin) -> float:
    try:
        m = math.nan if isinstance(margin, bool) else float(margin)
    except (TypeError, ValueError, OverflowError):
        m = math.nan
    if not (math.isfinite(m) and m >= 0.0):
        raise PlanningError("margin must be a finite distance >= 0 m, got %r" % (margin,))
    return m


def _levers(levers, names) -> np.ndarray:
    arr = finite_joint_values(levers, names, "joint levers")
    if np.any(arr < 0):
        raise PlanningError("joint levers must be >= 0, got %s" % arr.tolist())
    return arr


def segment_clear(exact, levers, q0, q1, *, margin=0.0, min_step=1e-6, max_checks=20000) -> bool:
    """True when the straight motion q0 → q1 is certified collision-free (with ``margin``)
    by clearance bubbles of the exact checker.

    q0, q1 : (n,) float, joint values of ``exact.chain``; levers : (n,) float >= 0 (joint_levers);
    a non-finite value or a wrong length is a PlanningError naming the joint."""
    names = tuple(exact.chain.joint_names)
    q0 = finite_joint_values(q0, names, "motion start")
    q1 = finite_joint_values(q1, names, "motion end")
    return _segment_clear(exact, _levers(levers, names), q0, q1, _margin(margin), min_step, max_checks)


def _segment_clear(exact, levers, q0, q1, margin, min_step, max_checks) -> bool:
    d = q1 - q0
    cost = float(np.dot(np.abs(d), levers))  # workspace motion bound of the whole segment
    if cost == 0.0:
        return exact.distance(q0) > margin
    t = 0.0
    for _ in range(max_checks):
        q = q0 + t * d
        gap = exact.distance(q) - margin
        if gap <= 0.0:
            return False
        step = 0.99 * gap / cost
        if step < min_step:
            return False
        if t + step >= 1.0:
            # the bubble at t covers the rest; check the end itself too
            return exact.distance(q1) > margin
        t += step
    return False


@dataclass
class Attachment:
    """An endpoint joined to a certified-free cell: ``q`` → ``to`` (a cell centre)."""

    q: np.ndarray
    to: np.ndarray
    cell: tuple


def attach(cmap, exact, levers, q, *, margin=0.0, window=10, tries=96) -> Attachment | None:
    """The nearest certified-free cell centre joined to ``q`` by a bubble-certified motion, or None.

    Candidates are the free cells within ``window`` cells of q's cell on every axis,
    nearest first in the workspace-motion metric Σ_j R_j |Δq_j|. ``q`` must be finite (PlanningError
    naming the joint), of the map's joints, which must be the checker's.
    """
    names = tuple(cmap.joint_names)
    if tuple(exact.chain.joint_names) != names:
        raise PlanningError(
            "the exact checker's joints (%s) are not the map's (%s)"
            % (", ".join(exact.chain.joint_names), ", ".join(names))
        )
    q = finite_joint_values(q, names, "configuration to attach")
    levers = _levers(levers, names)
    margin = _margin(margin)
    for what, v, hi in (("window", window, 64), ("tries", tries, 10**6)):
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, np.integer))
            or not (what == "window" or v >= 1)
            or not 0 <= v <= hi
        ):
            raise PlanningError("attach: %s must be an integer in [%d, %d], got %r" % (what, what == "tries", hi, v))
    shape = np.asarray(cmap.shape)
    size = cmap.cell_size
    t = (q - cmap.lower) / size
    if cmap.wrap.any():
        t = np.where(cmap.wrap, np.mod(t, shape), t)
    base = np.clip(np.floor(t).astype(int), 0, shape - 1)
    ranges = [np.arange(b - window, b + window + 1) for b in base]
    grid = np.array(np.meshgrid(*ranges, indexing="ij")).reshape(len(base), -1).T
    wrapped = np.where(cmap.wrap, np.mod(grid, shape), grid)
    ok = np.all((wrapped >= 0) & (wrapped < shape), axis=1)
    grid, wrapped = grid[ok], wrapped[ok]
    free = cmap.free[tuple(wrapped.T)]
    grid, wrapped = grid[free], wrapped[free]
    if len(grid) == 0:
        return None
    # centres in q's own unwrapped coordinates (grid indices may run past the seam)
    centres = cmap.lower + (grid + 0.5) * size
    if cmap.wrap.any():
        turns = np.floor((q - cmap.lower) / TWO_PI) * TWO_PI
        centres = centres + np.where(cmap.wrap, turns, 0.0)
    cost = np.abs(centres - q) @ levers
    for i in np.argsort(cost, kind="stable")[:tries]:
        if _segment_clear(exact, levers, q, centres[i], margin, 1e-6, 20000):
            return Attachment(q=q, to=centres[i], cell=tuple(int(v) for v in wrapped[i]))
    return None
