"""Planning on a ``CSpaceMap`` or a ``LevelTree`` with OMPL: ``plan`` and its ``PlanResult``.

Owns the planner registry (every geometric planner of the OMPL wheel, by name),
the start/goal checks, the millisecond infeasibility test (connected components
of the free cells, dense maps only), the covering-space formulation for planners
that need a RealVector space, the time limit of the whole call, the OMPL set-up kept
per dense map between calls, and the certification of the returned path. The state
space, validity checker and motion validator come from ``ompl_adapter``.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import numbers
import threading
import time
import weakref
from dataclasses import dataclass, field
from itertools import product
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from .. import backend
from ..engine.cmap import CSpaceMap
from ..engine.options import MAX_TIME_LIMIT
from ..errors import MapError, PlanningError
from .components import MAX_COVER_TURNS, Components, cover_lifts, free_components
from .ompl_adapter import (
    TWO_PI,
    CSpaceMotionValidator,
    cell_index,
    cell_is_free,
    finite_joint_values,
    is_lazy_map,
    joint_info,
    map_cached,
    path_array,
    path_is_certified,
    q_to_state,
    segment_is_free,
    state_slots,
    state_space,
    state_to_q,
    validity_function,
)

if TYPE_CHECKING:  # for the annotations only
    from ..collision.exact import ExactChecker
    from ..engine.tree import LevelTree

log = logging.getLogger(__name__)

PLANNERS = (
    "PRM",
    "PRMstar",
    "RRT",
    "RRTConnect",
    "RRTstar",
    "InformedRRTstar",
    "SORRTstar",
    "AORRTC",
    "BITstar",
    "FMT",
    "BFMT",
    "KPIECE1",
    "BKPIECE1",
    "LBKPIECE1",
)
_BY_LOWER = {name.lower(): name for name in PLANNERS}
# informed samplers support RealVector spaces only: planned in the covering space
_NEEDS_REAL_VECTOR = frozenset({"InformedRRTstar", "SORRTstar", "AORRTC", "BITstar"})
_NEEDS_PROJECTION = frozenset({"KPIECE1", "BKPIECE1", "LBKPIECE1"})
# with several goal states (wheel 2.0.1) AORRTC fails and PRM hangs in solve() past its time
# limit (with a Python validity checker). Only the cover formulation makes several.
_SINGLE_GOAL = frozenset({"AORRTC", "PRM"})
# AORRTC (wheel 2.0.1) reports "Invalid goal" when the straight start-goal motion is valid
_DIRECT_FIRST = frozenset({"AORRTC"})
_INFEASIBLE = "no certified path at this resolution"
_MAX_TURN_VALUE = 1e6  # rad: a continuous joint's value beyond this loses the precision of a cell
# turns of the cover a RealVector-only planner gets on a level tree (no components to choose them)
TREE_COVER_TURNS = 1
_NO_COMPONENTS = "not checked: a level tree has no dense grid of free cells to label"
_log_quiet = False
# OMPL seeds every random generator it creates from one process-wide generator (ou.RNG.setSeed
# reseeds it): the seeding and every use of OMPL that may create generators (planner, samplers,
# simplifier) happen under this lock, so concurrent plan() calls cannot interleave their draws.
_OMPL_LOCK = threading.Lock()


@dataclass
class PlanResult:
    """The outcome of :func:`plan`.

    Attributes
    ----------
    path : (m, n) float
        URDF joint values, rad or m; row 0 is the start and, for an exact result, the
        last row is the goal. Continuous joints are unwrapped: consecutive rows differ
        by less than π on them, so linear interpolation of the rows in R^n is the motion
        OMPL validated (the short way round), and the last row equals the goal modulo
        2π. Empty ((0, n)) when failed or infeasible.
    status : str
        "exact", "approximate" (the path ends short of the goal), "failed" or
        "infeasible" (start and goal in different components of the free cells).
    planner : str
        The OMPL planner's canonical name.
    solve_time_s : float
        Time in the planner's solve, s (0 when OMPL was not run).
    certified : bool
        Every segment of ``path``, linearly interpolated, lies in free closed cells
        (checked again on the returned rows by exact traversal); False for an empty path.
    reason : str
        Why it failed, is approximate or infeasible ("" otherwise).
    simplify_time_s, total_time_s : float
        Path simplification time and the whole call, s.
    formulation : str
        "real_vector", "so2", "cover(K)" (continuous joints unrolled K turns each way
        for a planner whose sampler needs a RealVector space), or "none" (infeasible:
        OMPL not run).
    meta : dict
        ``attached``: the endpoints joined to the certified cells by a
        clearance-certified motion (see ``plan(exact=...)``). ``components``, on a
        level tree only: why the connected-components pre-check was not run.
        ``simplification``, only when the simplifier was asked for and its path is not
        returned because of the time limit: why (not run, or stopped at the limit: the
        planner's own certified path is returned).
    """

    path: np.ndarray
    status: str
    planner: str
    solve_time_s: float
    certified: bool
    reason: str = ""
    simplify_time_s: float = 0.0
    total_time_s: float = 0.0
    formulation: str = ""
    meta: dict = field(default_factory=dict)

    @classmethod
    def without_path(cls, n: int, status: str, planner: str, reason: str, **kw) -> PlanResult:
        """A result with no path ((0, n)) and OMPL not run: failed or infeasible before planning."""
        return cls(np.zeros((0, n)), status, planner, 0.0, False, reason, formulation="none", **kw)


def planner_name(name: str) -> str:
    """The canonical OMPL name of planner ``name`` (case-insensitive); PlanningError if unknown."""
    canonical = _BY_LOWER.get(str(name).strip().lower())
    if canonical is None:
        raise PlanningError("unknown planner %r; available: %s" % (name, ", ".join(PLANNERS)))
    return canonical


# -- start / goal --------------------------------------------------------------


def _where(cmap) -> str:
    src = cmap.meta.get("file") if isinstance(getattr(cmap, "meta", None), dict) else None
    return "map %s: " % src if src else ""


def check_limits(joints, q, what: str, *, where: str = "") -> np.ndarray:
    """(n,) float — ``q`` as an array after checking it against a ``Chain`` or ``CSpaceMap``.

    PlanningError naming ``what`` ("start"/"goal"), prefixed by ``where``, for a wrong
    length, a non-finite value or a joint outside its limits (continuous joints have none,
    but their values must lie within +-1e6 rad, where a cell is still resolved).
    """
    names, lower, upper, wrap = joint_info(joints)
    try:
        arr = np.asarray(q, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise PlanningError("%s%s is not a vector of joint values: %r" % (where, what, q)) from None
    if arr.size != len(names):
        raise PlanningError(
            "%s%s has %d values; the %s has %d joints (%s)"
            % (where, what, arr.size, "map" if hasattr(joints, "cell_of") else "chain", len(names), ", ".join(names))
        )
    for k, v in enumerate(arr.tolist()):
        if not math.isfinite(v):
            raise PlanningError("%s%s: joint %r = %r is not finite" % (where, what, names[k], v))
        if wrap[k] and abs(v) > _MAX_TURN_VALUE:
            raise PlanningError(
                "%s%s: continuous joint %r = %.6g is beyond +-%g rad (take it mod 2 pi)"
                % (where, what, names[k], v, _MAX_TURN_VALUE)
            )
        if not wrap[k] and not (lower[k] <= v <= upper[k]):
            raise PlanningError(
                "%s%s: joint %r = %.6g is outside its limits [%.6g, %.6g]"
                % (where, what, names[k], v, lower[k], upper[k])
            )
    return arr


def check_clear(exact, q, what: str, margin: float, *, where: str = "") -> float:
    """The exact clearance of ``q``; PlanningError when it collides or is within ``margin``, or when
    ``q`` is not a vector of finite values of the checker's joints."""
    q = finite_joint_values(q, tuple(exact.chain.joint_names), "%s%s" % (where, what))
    pairs = exact.colliding_pairs(q) if hasattr(exact, "colliding_pairs") else []
    clearance = exact.distance(q)
    if pairs or clearance <= margin:
        what_hits = ", ".join("%s-%s" % p for p in pairs[:4]) or "clearance %.4f m <= margin %g m" % (clearance, margin)
        raise PlanningError("%s%s %s is in collision (%s)" % (where, what, np.array2string(q, precision=4), what_hits))
    return clearance


def check_state(cmap, q, what: str, *, require_free: bool = True) -> np.ndarray:
    """(n,) float — ``q`` after :func:`check_limits` against the map and, with
    ``require_free``, PlanningError when its cell is not certified free."""
    arr = check_limits(cmap, q, what, where=_where(cmap))
    if require_free:
        cell = cmap.cell_of(arr)
        if cell is None or not cell_is_free(cmap, cell):
            raise _not_free(cmap, arr, what, cell)
    return arr


def _not_free(cmap, q: np.ndarray, what: str, cell) -> PlanningError:
    return PlanningError(
        "%s%s %s is not in a certified-free cell (cell %s): it collides, or is too close "
        "to an obstacle for this resolution (pass exact= to attach it, or raise the resolution)"
        % (_where(cmap), what, np.array2string(q, precision=4), cell)
    )


def _short(v) -> str:
    return v[:16] + "..." if isinstance(v, str) and len(v) > 16 else repr(v)


def check_exact(cmap, exact) -> None:
    """PlanningError unless ``exact`` (an ExactChecker) answers the question the map was built for.

    Compared, each when the map records it (``cmap.meta``; joints and limits always): the joint
    names, the joint limits, the locked joint values, the robot model (``robot_digest``), the
    scene (``scene_digest``), self-collision on/off, the checked self-collision pairs
    (``rules_digest``: allowed pairs and SRDF rules) and the checker's padding against the map's
    margin (0 when the map records none). The message names the setting and both values.
    """
    where = _where(cmap)
    meta = cmap.meta if isinstance(getattr(cmap, "meta", None), dict) else {}

    def differ(setting, map_value, exact_value):
        raise PlanningError(
            "%sthe exact checker does not match the map: %s: the map's %s, the checker's %s"
            % (where, setting, map_value, exact_value)
        )

    chain = getattr(exact, "chain", None)
    if chain is None or not hasattr(exact, "distance"):
        raise PlanningError("%sexact= must be an ExactChecker (with .chain and .distance), got %r" % (where, exact))
    names, lower, upper, _ = joint_info(cmap)
    if tuple(chain.joint_names) != tuple(names):
        differ("joints", ", ".join(names), ", ".join(chain.joint_names))
    for k, name in enumerate(names):
        lo, hi = float(chain.lower[k]), float(chain.upper[k])
        if abs(lo - lower[k]) > 1e-12 or abs(hi - upper[k]) > 1e-12:
            differ("limits of joint %r" % name, "[%r, %r]" % (float(lower[k]), float(upper[k])), "[%r, %r]" % (lo, hi))
    locked = meta.get("locked")
    if isinstance(locked, dict):
        mine = dict(getattr(chain, "locked", {}) or {})
        for name in sorted(set(locked) | set(mine)):
            a, b = locked.get(name), mine.get(name)
            if a is None or b is None or not abs(float(a) - float(b)) <= 1e-12:
                differ("locked joint %r" % name, "none" if a is None else repr(a), "none" if b is None else repr(b))
    if meta.get("robot_digest") is not None and meta["robot_digest"] != chain.digest():
        differ("robot model (robot_digest)", _short(meta["robot_digest"]), _short(chain.digest()))
    if meta.get("scene_digest") is not None:
        scene = getattr(exact, "scene", None)
        got = scene.digest() if scene is not None else None
        if meta["scene_digest"] != got:
            differ("scene (scene_digest)", _short(meta["scene_digest"]), _short(got))
    if "self_collision" in meta:
        mine = getattr(exact, "self_collision", None)
        if bool(meta["self_collision"]) is not mine:
            differ(
                "self-collision",
                "on" if meta["self_collision"] else "off",
                {True: "on", False: "off"}.get(mine, repr(mine)),
            )
        if meta["self_collision"] and meta.get("rules_digest") is not None:
            rules = getattr(exact, "rules", None)
            got = rules.digest() if rules is not None else None
            if meta["rules_digest"] != got:
                differ(
                    "self-collision pairs (allowed pairs / SRDF, rules_digest)",
                    _short(meta["rules_digest"]),
                    _short(got),
                )
    margin = _map_margin(cmap)
    padding = getattr(exact, "padding", None)
    if not isinstance(padding, numbers.Real) or abs(float(padding) - margin) > 1e-12:
        differ("margin (the checker's padding)", "%r m" % margin, "%r m" % (padding,))


def _map_margin(cmap) -> float:
    """The map's margin (m, 0 when it records none); PlanningError when recorded but unusable."""
    meta = cmap.meta if isinstance(getattr(cmap, "meta", None), dict) else {}
    value = meta.get("margin", 0.0)
    try:
        margin = float(value)
    except (TypeError, ValueError):
        margin = math.nan
    if not (math.isfinite(margin) and margin >= 0.0) or isinstance(value, bool):
        raise PlanningError("%sthe map's margin %r is not a finite distance >= 0 m" % (_where(cmap), value))
    return margin


def _check_budget(time_limit, seed) -> tuple[float, int | None]:
    """``(time_limit, seed)`` checked: a finite time in (0, 1e6] s, an integer seed or None."""
    try:
        t = math.nan if isinstance(time_limit, bool) or not isinstance(time_limit, numbers.Real) else float(time_limit)
    except OverflowError:
        t = math.inf
    if not 0.0 < t <= MAX_TIME_LIMIT:
        raise PlanningError(
            "time_limit must be a finite number of seconds in (0, %g], got %r" % (MAX_TIME_LIMIT, time_limit)
        )
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, numbers.Integral)):
        raise PlanningError("seed must be an integer or None, got %r" % (seed,))
    return t, None if seed is None else int(seed)


class _TimeUp(Exception):
    """The time limit ran out before ``plan`` could start its planner (its message says where)."""


def _endpoint(cmap, q, what, exact, levers, margin, deadline: float, time_limit: float):
    """``(q_plan, attachment or None, cell of q_plan)`` for ``q`` checked by :func:`check_state`:
    q itself and its cell when the cell is certified free (else, without ``exact``, the error
    of ``check_state``), or the certified-free cell centre it is joined to by a bubble-certified
    motion (attach.py), searched until ``deadline`` (a ``time.perf_counter()`` value; past it,
    :class:`_TimeUp`)."""
    from .attach import attach

    cell = cell_index(cmap, q)
    if cell is not None and cell_is_free(cmap, cell):
        return q, None, cell
    if exact is None:
        raise _not_free(cmap, q, what, cell)
    clearance = check_clear(exact, q, what, margin, where=_where(cmap))
    a = attach(cmap, exact, levers, q, margin=margin, deadline=deadline)
    if a is None and time.perf_counter() >= deadline:
        raise _TimeUp(
            "%sthe time limit of %g s ran out while attaching the %s %s (collision-free, clearance %.3f m, "
            "not in a certified-free cell) to a certified-free cell"
            % (_where(cmap), time_limit, what, np.array2string(q, precision=4), clearance)
        )
    if a is None:
        raise PlanningError(
            "%s%s %s is collision-free (clearance %.3f m) but no certified-free cell nearby can be "
            "reached by a certified straight motion; raise the resolution"
            % (_where(cmap), what, np.array2string(q, precision=4), clearance)
        )
    return a.to, a, a.cell


# -- OMPL setup helpers ----------------------------------------------------


class _JointProjection(ob.ProjectionEvaluator):
    """KPIECE projection onto the first joints' values (SO2 angles as they are)."""

    def __init__(self, space, slots):
        super().__init__(space)
        self._slots = tuple(slots)

    def getDimension(self):
        return len(self._slots)

    def defaultCellSizes(self):
        pass  # OMPL infers cell sizes by sampling the projection

    def project(self, state, out):
        for i, (c, j, so2) in enumerate(self._slots):
            out[i] = state[j] if c is None else (state[c].value if so2 else state[c][j])


def seed_ompl(seed) -> None:
    """Quiet OMPL's log to warnings and, unless ``seed`` is None, seed its random numbers."""
    global _log_quiet
    if not _log_quiet:
        ou.setLogLevel(ou.LOG_WARN)
        _log_quiet = True
    if seed is None:
        return
    ou.noOutputHandler()  # silences "random number generation already started" (it still reseeds)
    try:
        ou.RNG.setSeed(int(seed) % 0xFFFFFFFF + 1)  # OMPL ignores 0
    finally:
        ou.restorePreviousOutputHandler()


def _unwrapped_rows(raw: np.ndarray, start: np.ndarray, wrap: np.ndarray) -> np.ndarray:
    """Rows of an SO2-space path made continuous from ``start`` on continuous joints."""
    out = raw.copy()
    out[0] = start
    if wrap.any():
        delta = np.diff(raw[:, wrap], axis=0)
        # as OMPL's SO2 interpolation: keep |Δ| <= π, else go round the short way
        delta = np.where(delta > math.pi, delta - TWO_PI, np.where(delta < -math.pi, delta + TWO_PI, delta))
        out[1:, wrap] = start[wrap] + np.cumsum(delta, axis=0)
    return _split_long(out, wrap)


def _split_long(path: np.ndarray, wrap: np.ndarray) -> np.ndarray:
    """Insert points on segments that move a continuous joint by π or more (same line)."""
    if not wrap.any() or len(path) < 2:
        return path
    rows = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        m = float(np.max(np.abs(b[wrap] - a[wrap])))
        k = int(math.ceil(m / (0.9 * math.pi))) if m >= 0.99 * math.pi else 1
        for i in range(1, k):
            rows.append(a + (b - a) * (i / k))
        rows.append(b)
    return np.array(rows)


# -- plan ---------------------------------------------------------------------


def plan(
    cmap: CSpaceMap | LevelTree,
    start: ArrayLike,
    goal: ArrayLike,
    *,
    planner: str = "RRTConnect",
    time_limit: float = 5.0,
    seed: int | None = None,
    simplify: bool = True,
    improve: bool = False,
    exact: ExactChecker | None = None,
) -> PlanResult:
    """Plan a certified path on a ``CSpaceMap`` or a ``LevelTree`` with an OMPL geometric planner.

    Parameters
    ----------
    cmap : CSpaceMap or LevelTree
        The map; its free cells are the valid states, and a motion is valid when it
        lies in free closed cells (exact voxel traversal). A level tree computes the
        rows the planner reaches on first use (see Notes).
    start, goal : (n,) float
        URDF joint values of ``cmap.joint_names``, rad or m: finite; continuous joints
        within ±1e6 rad, the others within their limits.
    planner : str
        One of ``PLANNERS``, case-insensitive.
    time_limit : float
        The budget of the whole call, s, finite in (0, 1e6]: attaching the endpoints,
        the planner's solve and the simplification share it (see Notes, "Time limit").
    seed : int, optional
        Seeds OMPL's random numbers (as ``seed mod (2**32-1) + 1``); see Notes.
    simplify : bool
        Run OMPL's path simplifier; the simplified path is kept only if every segment
        still passes the exact motion check, else the planner's path is returned.
    improve : bool
        Let anytime (optimising) planners use the whole budget; by default every
        planner stops at its first exact solution.
    exact : ExactChecker, optional
        For a start or goal that is collision-free but not in a certified-free cell
        (too close to an obstacle for the map's resolution): it is joined to a nearby
        certified-free cell by a straight motion certified with exact clearance bubbles
        (attach.py), and the path begins or ends with that motion (``meta["attached"]``
        names the endpoints). Without it such an endpoint is an error. The checker must
        answer the map's own question (:func:`check_exact`): same joints and limits,
        locked joint values, robot model, scene, self-collision setting and pairs
        (allowed pairs / SRDF), and padding equal to the map's margin.

    Returns
    -------
    PlanResult
        ``status`` "exact", "approximate", "failed" or "infeasible"; ``path`` (m, n)
        float, rad or m, from the start (to the goal when exact), empty (0, n) when
        failed or infeasible; ``certified`` True when every segment of ``path`` lies in
        free closed cells (checked again on the returned rows).

    Raises
    ------
    PlanningError
        ``planner`` is unknown; ``time_limit`` is not a finite number in (0, 1e6] or
        ``seed`` not an integer; the map's recorded margin is unusable; start or goal
        has the wrong length, a non-finite value, a joint outside its limits (a
        continuous joint beyond ±1e6 rad), or (without ``exact``) lies outside the
        certified-free cells; with ``exact``: the checker does not match the map
        (naming the setting and both values), the endpoint collides or is within the
        margin, or no certified-free cell nearby can be reached; a RealVector-only
        planner on a map with continuous joints whose free cells join start and goal
        only with more than 3 turns of winding.
    MapError
        With ``exact``: the certified path collides at some configuration of a dense
        re-check (:func:`first_collision`, steps of at most ``VERIFY_STEP`` of every
        joint's range, the checker's rules without its padding): the map's bits do not
        hold what its header says (an edited and resealed file, or a map made in code
        for other inputs). A path certified by a genuine map always passes.

    Notes
    -----
    Start and goal are checked first. When they lie in different face-connected
    components of the free cells the result is "infeasible" at once, without OMPL.
    Planners whose sampler needs a RealVector space (InformedRRTstar, SORRTstar,
    BITstar, AORRTC) plan, when the map has continuous joints, in the covering space
    that unrolls them K turns each way (K the smallest in 1..3 for which the components
    reach a lift of the goal), towards every reachable lift of the goal (AORRTC: the one
    nearest the start, as it accepts a single goal state). That is equivalent to
    planning on the circle for every path that winds at most K turns. AORRTC is not run
    when the straight start-goal motion is certified (the wheel's AORRTC fails on
    exactly that case); the straight path is returned.

    Time limit. ``time_limit`` counts from the call. Attachment searches until it runs out
    (then the result is "failed", its ``reason`` saying that the time ran out while
    attaching that endpoint); the planner gets what is left (with ``improve`` and
    ``simplify``, nine tenths of it: the simplifier gets the rest), and the simplifier what
    is left after the solve. A simplification that is not run or is stopped by the limit
    returns the planner's own certified path (``meta["simplification"]`` says so): a path
    simplified up to the limit is not returned. Past the limit the call finishes the work in
    hand: one exact distance of the attachment, one round of the simplifier on a dense map,
    the check of a level tree in hand (below), then the re-check of the returned path (on a
    tree its rows are all computed by then) and, with ``exact``, its dense exact re-check
    (which grows with the path's length). The start's and goal's own cells are always
    answered (on a tree, up to one row per deeper level each).

    Level trees. A tree has no dense grid to label, so that pre-check is skipped
    (``meta["components"]`` says so): a problem without a certified path is not
    reported "infeasible" but runs until ``time_limit`` and "failed". The validity
    checker and the motion validator answer each cell through the tree, which computes
    its rows the first time a state or a motion reaches them; that is where most of the
    time of a plan on a fresh tree goes. Within ``plan`` they ask the tree until the time
    limit only: past it no row is computed, and a cell is free only when the rows the
    tree holds already certify it (a conservative answer, never kept). The solve runs
    within ``LevelTree.rows_until(deadline)``, so a check in hand at the limit (the
    compiled one too) stops at its next missing row, which counts as not free. (A lazy
    map of another kind, without ``rows_until``, is asked through wrappers that switch to
    a cell-by-cell walk reading the clock once a motion check has taken a millisecond.)
    Attachment,
    simplification and the re-check of the returned path keep the certificate exactly as
    on a dense map. A RealVector-only planner on a tree with continuous joints plans in the
    cover unrolled ``TREE_COVER_TURNS`` (1) turn each way, towards every lift of the goal
    in it (AORRTC: the one nearest the start).

    Set-up kept per map. On a ``CSpaceMap`` the state space, its space information, the
    validity checker, the motion validator and OMPL's ``SimpleSetup`` are made once per map,
    formulation and backend (compiled or Python checkers, :mod:`cspace_planner.backend`) and
    reused by later calls; :func:`clear_setups` drops them. The planner, the objective and
    the problem's start and goal are made afresh in every call, and the space information is
    set up again, so that every call draws the same random seeds in the same order as one on
    fresh objects: a seeded plan returns the same path either way (a kept planner would not:
    its own generator is seeded when it is made). A level tree, a map of another type and
    the KPIECE planners on a map with continuous joints (whose projection keeps what it
    sampled at its first set-up) get fresh objects in every call. The kept objects are used
    only under the lock below, so plans from several threads may share a map.

    Reproducibility. OMPL draws the seed of every random generator it creates (planner,
    samplers, path simplifier) from one process-wide generator, which ``seed`` resets.
    Every plan() holds a process-wide lock from that reset (or, unseeded, from its first
    OMPL object) to the end of simplification, so plans from several threads never
    interleave their draws: a seeded plan gives the same path in any thread, alongside
    any other plan() calls, as it does alone. Plans from threads run one solve at a
    time; the OMPL binding holds the GIL through ``solve()``, so they could not run
    side by side anyway. Not reproducible, seeded or not: a result reached by
    hitting ``time_limit`` (anytime planners with ``improve=True``, a timeout, a
    simplification cut short) depends on the machine's speed; PRM and PRMstar search
    their roadmap for a solution in a second thread while it grows, so where they stop
    depends on thread timing; OMPL objects created outside plan() by other code in the
    process while a plan runs draw from the same generator.

    Examples
    --------
    >>> import numpy as np
    >>> from cspace_planner import build_cspace, load_robot, load_scene, plan
    >>> from cspace_planner.io.bundled import data_dir
    >>> chain = load_robot(data_dir("robots") / "planar_2r.urdf")
    >>> scene = load_scene(data_dir("scenes") / "planar_maze.yaml")
    >>> cmap = build_cspace(chain, scene, resolution=128)
    >>> query = scene.query("2r_south_to_west")
    >>> result = plan(cmap, query.start, query.goal, seed=1)
    >>> result.status, result.certified, result.planner, result.path.shape[1]
    ('exact', True, 'RRTConnect', 2)
    >>> bool(np.allclose(result.path[0], query.start)), bool(np.allclose(result.path[-1], query.goal))
    (True, True)

    A start outside the joint limits:

    >>> plan(cmap, [5.0, 0.0], query.goal)
    Traceback (most recent call last):
    ...
    cspace_planner.errors.PlanningError: start: joint 'joint_1' = 5 is outside its limits [-2.9, 2.9]
    """
    t_call = time.perf_counter()
    name = planner_name(planner)
    names, lower, upper, wrap = joint_info(cmap)
    time_limit, seed = _check_budget(time_limit, seed)
    deadline = t_call + time_limit
    margin = _map_margin(cmap)
    levers = None
    if exact is not None:
        from ..model.kinematics import joint_levers

        check_exact(cmap, exact)
        levers = joint_levers(exact.chain)
    q_start_user = check_state(cmap, start, "start", require_free=False)
    q_goal_user = check_state(cmap, goal, "goal", require_free=False)
    attached = []
    try:
        q_start, att_start, cell_start = _endpoint(
            cmap, q_start_user, "start", exact, levers, margin, deadline, time_limit
        )
        if att_start is not None:
            attached.append("start")
        q_goal, att_goal, cell_goal = _endpoint(cmap, q_goal_user, "goal", exact, levers, margin, deadline, time_limit)
    except _TimeUp as out:
        return PlanResult.without_path(
            len(names), "failed", name, str(out), total_time_s=time.perf_counter() - t_call, meta={"attached": attached}
        )
    result = _plan_cells(
        cmap, name, q_start, q_goal, cell_start, cell_goal, seed, time_limit, deadline, simplify, improve
    )
    if att_start is not None or att_goal is not None:
        attach_endpoints(
            result, q_start_user if att_start is not None else None, q_goal_user if att_goal is not None else None, wrap
        )
    result.total_time_s = time.perf_counter() - t_call
    return result if exact is None else _verified(cmap, result, exact)


def _plan_cells(
    cmap, name: str, q_start, q_goal, cell_start, cell_goal, seed, time_limit, deadline, simplify, improve
) -> PlanResult:
    """The plan between two configurations in the certified-free cells ``cell_start`` and
    ``cell_goal``: the components pre-check (dense maps), the formulation, the search until
    ``deadline`` and the re-check of the returned path. ``total_time_s`` is set by the caller."""
    meta = {}
    if is_lazy_map(cmap):  # no dense grid to label: the planner runs without the pre-check
        comp, ls, lg = None, 0, 0
        meta["components"] = _NO_COMPONENTS
    else:
        comp = free_components(cmap)
        ls = int(comp.labels[cell_start])
        lg = int(comp.labels[cell_goal])
    if comp is not None and comp.merged[ls] != comp.merged[lg]:
        return PlanResult.without_path(
            len(q_start),
            "infeasible",
            name,
            _INFEASIBLE + ": start and goal lie in different face-connected components of the free cells",
        )
    form = _formulate(cmap, comp, ls, lg, name, q_start, q_goal)
    until = getattr(cmap, "rows_until", None)  # a level tree: past the deadline a check ends at a missing row
    with until(deadline) if until is not None else contextlib.nullcontext():
        solved = _search(cmap, name, form, seed, time_limit, deadline, simplify, improve)
    path, certified = _returned_path(cmap, solved.rows, q_start, form, solved.walked)
    reason = solved.reason
    if len(path) and not certified:
        reason = (reason + "; " if reason else "") + "a segment of the returned path failed the exact motion check"
    if solved.simplification:
        meta["simplification"] = solved.simplification
    return PlanResult(
        path,
        solved.status,
        name,
        solved.solve_time_s,
        certified,
        reason,
        simplify_time_s=solved.simplify_time_s,
        formulation=form.formulation,
        meta=meta,
    )


def _search(cmap, name: str, form: _Formulation, seed, time_limit, deadline, simplify, improve) -> _Solved:
    """The straight motion to a goal when the planner takes it first and it is certified (it
    is optimal: no planner is needed), else the seeded OMPL solve, until ``deadline``."""
    if name in _DIRECT_FIRST:
        short_way = form.cover_turns is None
        lazy = is_lazy_map(cmap) and not hasattr(cmap, "rows_until")
        seen = _UntilDeadline(cmap, deadline) if lazy else cmap  # walked cell by cell
        direct = next((g for g in form.goals if segment_is_free(seen, form.start, g, short_way=short_way)), None)
        if direct is not None:
            return _Solved(np.array([form.start, direct]), "exact", "", 0.0, 0.0)
    with _OMPL_LOCK:  # the seeding and every random draw of this plan, undisturbed by other threads
        seed_ompl(seed)
        return _solve(cmap, name, form, time_limit, deadline, simplify, improve)


def attach_endpoints(
    inner: PlanResult, start_row: np.ndarray | None, goal_row: np.ndarray | None, wrap: np.ndarray
) -> None:
    """Extend ``inner`` (the plan between the attached endpoints) to the user's endpoints, in place.

    Parameters
    ----------
    inner : PlanResult
        The plan between the attached cell centres; its ``path``, ``reason`` and ``meta`` are
        updated.
    start_row, goal_row : (n,) float or None
        The user's start and goal where they were attached, None for an endpoint that was
        not. They are put before and after the path (the goal on the same turn of the
        continuous joints as the path's last row). The goal's attachment starts at its
        attached cell centre, so it is put after an exact path only: an approximate path
        ends short of that centre and stays approximate, the goal not attached (and not named
        in ``meta["attached"]``; ``reason`` says the distance is to that cell). An empty path
        stays empty.
    wrap : (n,) bool
        The continuous joints.

    Notes
    -----
    ``meta["attached"]`` names the attached endpoints ("start", "goal").
    """
    rows = [inner.path]
    if goal_row is not None and len(inner.path) and inner.status != "exact":
        goal_row = None
        inner.reason += " (from the certified-free cell the goal would be attached to)"
    if len(inner.path):
        if start_row is not None:
            rows.insert(0, start_row[None])
        if goal_row is not None:
            goal_row = goal_row.copy()
            if wrap.any():  # the goal on the same turn as the path's last row
                last = inner.path[-1]
                goal_row[wrap] = last[wrap] + np.mod(goal_row[wrap] - last[wrap] + np.pi, TWO_PI) - np.pi
            rows.append(goal_row[None])
    inner.path = np.vstack(rows)
    inner.meta["attached"] = [w for w, row in (("start", start_row), ("goal", goal_row)) if row is not None]


class _Formulation(NamedTuple):
    """What OMPL is asked to solve: the state space, the start and the goal state(s)."""

    formulation: str  # PlanResult.formulation: "real_vector", "so2" or "cover(K)"
    start: np.ndarray  # (n,) float, the start as planned (continuous joints in [lower, lower + 2π) in the cover)
    goals: list  # of (n,) float: the goal, or the reachable lifts of the goal in the cover
    cover_turns: int | None  # K for the covering space, None for the map's own space


def _formulate(
    cmap, comp: Components | None, ls: int, lg: int, name: str, q_start: np.ndarray, q_goal: np.ndarray
) -> _Formulation:
    """The formulation of planner ``name``: the covering space for a RealVector-only planner on a
    map with continuous joints (start and goal in components ``ls`` and ``lg`` of ``comp``),
    else the map's own space. PlanningError when the components join start and goal only
    with more than ``MAX_COVER_TURNS`` turns of winding. Without components (``comp`` None, a
    level tree) the cover unrolls ``TREE_COVER_TURNS`` turns and every lift of the goal in it
    is a goal."""
    _, lower, _, wrap = joint_info(cmap)
    if not (wrap.any() and name in _NEEDS_REAL_VECTOR):
        return _Formulation("so2" if wrap.any() else "real_vector", q_start.copy(), [q_goal.copy()], None)
    if comp is None:
        K = TREE_COVER_TURNS
        lifts = list(product(range(-K, K + 1), repeat=int(wrap.sum())))
    else:
        K, lifts = cover_lifts(comp, ls, lg, int(wrap.sum()))
    if not lifts:
        raise PlanningError(
            "%splanner %s needs a RealVector space; with continuous joints it plans with them "
            "unrolled up to %d turns, but the free cells join start and goal only with more "
            "winding; use another planner (e.g. RRTConnect)" % (_where(cmap), name, MAX_COVER_TURNS)
        )
    start_plan = q_start.copy()
    start_plan[wrap] = lower[wrap] + np.mod(q_start[wrap] - lower[wrap], TWO_PI)
    base_goal = q_goal.copy()
    base_goal[wrap] = lower[wrap] + np.mod(q_goal[wrap] - lower[wrap], TWO_PI)
    goals = []
    for w in lifts:
        g = base_goal.copy()
        g[wrap] += TWO_PI * np.asarray(w, dtype=float)
        goals.append(g)
    if name in _SINGLE_GOAL:
        goals = [min(goals, key=lambda g: float(np.linalg.norm(g - start_plan)))]
    return _Formulation("cover(%d)" % K, start_plan, goals, K)


def _returned_path(
    cmap, raw: np.ndarray, q_start: np.ndarray, form: _Formulation, walked: bool = False
) -> tuple[np.ndarray, bool]:
    """``(path, certified)``: the rows OMPL returned ((m, n), as planned) as the user's path, from
    ``q_start``, continuous on continuous joints, and whether every segment passes the exact
    motion check again. An empty ``raw`` gives an empty (0, n) path, not certified. ``walked``:
    ``raw`` passed that check already; without continuous joints (where the motion between two
    rows does not depend on the formulation) a path equal to ``raw`` is not walked again."""
    _, _, _, wrap = joint_info(cmap)
    if len(raw) == 0:
        return np.zeros((0, len(wrap))), False
    if len(raw) == 1:  # a one-state solution (FMT when start == goal): list start and goal
        raw = np.vstack([raw, raw])
    if form.cover_turns is None:
        path = _unwrapped_rows(raw, q_start, wrap)
    else:  # rows are continuous in the cover already: move them to the start's turn
        path = raw.copy()
        path[:, wrap] += q_start[wrap] - form.start[wrap]
        path[0] = q_start
        path = _split_long(path, wrap)
    if walked and not wrap.any() and np.array_equal(path, raw):
        return path, True
    return path, path_is_certified(cmap, path, short_way=False)


VERIFY_STEP = 0.002  # dense re-check of a certified path: steps of at most this share of every joint range


def first_collision(exact: ExactChecker, path, *, step: float = VERIFY_STEP) -> np.ndarray | None:
    """The first configuration along ``path`` ((m, n) float, rows joined by straight lines)
    that ``exact`` finds colliding, sampled at most ``step`` of every joint's range apart;
    None when every sample is free. A dense check, not a proof: it is the independent
    reference a certified path is held to."""
    path = np.asarray(path, dtype=float)
    span = exact.chain.upper - exact.chain.lower
    for a, b in zip(path[:-1], path[1:]):
        m = int(np.ceil(np.max(np.abs(b - a) / (step * span)))) + 1
        Q = a + np.linspace(0.0, 1.0, m)[:, None] * (b - a)
        hit = exact.in_collision_batch(Q)
        if hit.any():
            return Q[int(np.argmax(hit))]
    if len(path) == 1 and exact.in_collision(path[0]):
        return path[0]
    return None


_UNPADDED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # exact checker -> its unpadded twin


def _verified(cmap, result: PlanResult, exact: ExactChecker) -> PlanResult:
    """``result`` once its certified path passes a dense exact check (with ``exact``'s
    robot, scene and pair rules, without its padding: the margin is the map's own business).

    A map's file is protected against accidental change by its checksum, but a file whose
    header or bits were edited and resealed on purpose reads as any other; a certified path
    that collides exposes such a map (or one built for other inputs): MapError.
    """
    if not result.certified or not len(result.path):
        return result
    plain = exact
    if exact.padding > 0.0:
        plain = _UNPADDED.get(exact)
        if plain is None:
            from ..collision.exact import ExactChecker

            plain = ExactChecker(
                exact.chain,
                exact.scene,
                self_collision=exact.self_collision,
                allowed_pairs=[tuple(sorted(p)) for p in exact.rules.listed],
            )
            _UNPADDED[exact] = plain
    bad = first_collision(plain, result.path)
    if bad is not None:
        raise MapError(
            "%sthe map certifies a path that the exact checker finds colliding at %s: the map does not "
            "hold what its header describes (an edited or forged map file or cache entry, or one built "
            "for another robot or scene); rebuild it"
            % (_where(cmap), np.array2string(bad, precision=4, separator=", "))
        )
    return result


RANGE_CELLS = 8.0


def planner_range(cmap) -> float:
    """Longest extension step for planners that take one: RANGE_CELLS cell diagonals.

    OMPL's default (a fifth of the space's extent) is far longer than the certified
    straight motions that fit between C-obstacles, so extensions mostly fail. Computed
    once per ``CSpaceMap``.
    """
    if isinstance(cmap, CSpaceMap):
        return map_cached(cmap, "planner_range", lambda: _planner_range(cmap))
    return _planner_range(cmap)


def _planner_range(cmap) -> float:
    return RANGE_CELLS * float(np.linalg.norm(cmap.cell_size))


class _Solved(NamedTuple):
    """What one OMPL run returned."""

    rows: np.ndarray  # (m, n) float, the path's states as planned ((0, n) when it failed)
    status: str  # "exact", "approximate" or "failed"
    reason: str  # why it failed or is approximate ("" otherwise)
    solve_time_s: float
    simplify_time_s: float
    walked: bool = False  # ``rows`` passed path_is_certified as planned (the simplified path, kept)
    simplification: str = ""  # why the simplifier's path is not returned, when the time limit is why


SIMPLIFY_SHARE = 0.1  # of the time left, kept for the simplifier when an anytime planner may use its budget


SLOW_CHECK_S = 0.001  # s: a motion check of a level tree that took this long computed rows


class _UntilDeadline:
    """A level tree as one ``plan`` may ask it: the tree's answers until ``deadline`` (a
    ``time.perf_counter()`` value, read before each cell); after it, no row is computed any more:
    a cell is free when the rows the tree holds already certify it, and not free when they do
    not or when it would need a row not computed yet (every cell, for a map without ``rows``).

    The answer after the deadline is conservative (a free cell may be refused, a blocked one is
    never accepted) and is never kept: the tree itself is unchanged. A lookup begun before the
    deadline computes at most one row per deeper level after it.
    """

    def __init__(self, tree, deadline: float) -> None:
        self._tree = tree
        self._deadline = deadline
        self._rows = getattr(tree, "rows", None)  # LevelTree.rows(k): the rows it holds
        self.joint_names = tree.joint_names
        self.lower, self.upper, self.wrap = tree.lower, tree.upper, tree.wrap
        self.shape, self.ndim, self.cell_size = tree.shape, tree.ndim, tree.cell_size
        self.meta = getattr(tree, "meta", {})

    def cell_of(self, q) -> tuple[int, ...] | None:
        return self._tree.cell_of(q)

    def cell_center(self, index) -> np.ndarray:
        return self._tree.cell_center(index)

    def is_free(self, q) -> bool:
        if time.perf_counter() < self._deadline:
            return bool(self._tree.is_free(q))
        try:
            cell = self._tree.cell_of(q)
        except ValueError:
            return False
        return cell is not None and self._held_free(cell)

    def cell_free(self, cell) -> bool:
        if time.perf_counter() < self._deadline:
            return bool(self._tree.cell_free(cell))
        return self._held_free(cell)

    def _held_free(self, cell) -> bool:
        """Whether the rows the tree holds certify ``cell`` (False where a row is missing)."""
        if self._rows is None:
            return False
        cell = tuple(int(i) for i in cell)
        d = self._tree.dense
        if not self._tree.dense_free[cell[:d]]:
            return False
        for k in range(d + 1, len(cell) + 1):
            row = self._rows(k).get(cell[: k - 1])
            if row is None or not row[cell[k - 1]]:
                return False
        return True


def _timed_checkers(space, si, tree, deadline: float) -> tuple:
    """``(is_valid, motion validator)`` of a level tree for one ``plan``, answering until
    ``deadline`` (a ``time.perf_counter()`` value) as the adapter's checkers on the tree do and
    after it as :class:`_UntilDeadline` does (the rows held, nothing computed).

    A state check begun before the deadline computes at most one row per deeper level. A motion
    is checked by the adapter's walk on the tree (compiled when built: a warm check runs no
    Python frame but this one) until one check takes ``SLOW_CHECK_S`` or more, which means it
    computed rows: from then on, and after the deadline, this plan's motions are decided by
    ``segment_is_free`` on :class:`_UntilDeadline` (the same exact traversal), which reads the
    clock before each cell. So the motion check that straddles the deadline computes at most one
    cell's rows after it, unless it is the plan's first to compute rows.
    """
    seen = _UntilDeadline(tree, deadline)
    fast_valid = validity_function(si, tree)
    short_way = any(slot.so2 for slot in state_slots(space))  # as the space interpolates
    clock = time.perf_counter

    def is_valid(s):
        if clock() < deadline:
            return fast_valid(s)
        return seen.is_free(state_to_q(space, s))

    def walk(s1, s2):
        try:
            return segment_is_free(seen, state_to_q(space, s1), state_to_q(space, s2), short_way=short_way)
        except PlanningError:  # a state that is not finite: not a certified motion
            return False

    return is_valid, _TimedMotionValidator(si, CSpaceMotionValidator(si, tree), walk, deadline)


class _TimedMotionValidator(ob.MotionValidator):
    """The motion validator of :func:`_timed_checkers`: ``fast`` (the adapter's validator on the
    tree) until one of its checks takes ``SLOW_CHECK_S`` or the deadline passes, ``walk(s1, s2)``
    after. Holds ``fast`` (no ``SpaceInformation``)."""

    def __init__(self, si, fast, walk, deadline: float) -> None:
        super().__init__(si)
        self._fast = fast  # the adapter's validator, whose compiled walk ``fast_check`` is
        fast_check, clock = fast.checkMotion, time.perf_counter
        walked = [False]  # a check has computed rows: every later one is walked cell by cell

        def check_motion(s1, s2):
            if walked[0]:
                return walk(s1, s2)
            t = clock()
            if t >= deadline:
                return walk(s1, s2)
            ok = fast_check(s1, s2)
            if clock() - t >= SLOW_CHECK_S:
                walked[0] = True
            return ok

        self._check = check_motion
        self.checkMotion = check_motion  # found first by the trampoline: no bound-method call

    def checkMotion(self, s1, s2) -> bool:  # noqa: D102 (as the instance attribute)
        return self._check(s1, s2)


class _Setup(NamedTuple):
    """The OMPL objects of one map and formulation (on a dense map, kept from call to call)."""

    space: ob.StateSpace
    ss: og.SimpleSetup  # with the validity checker and motion validator set
    si: ob.SpaceInformation
    start: object  # a state of ``space``, rewritten by each call
    goal: object  # another


def _make_setup(cmap, cover_turns: int | None, projection: bool, deadline: float) -> _Setup:
    """Fresh OMPL objects for ``cmap`` planned as ``cover_turns`` says, with the map's validity
    checker and motion validator (on a lazy map without ``rows_until``, :func:`_timed_checkers`
    until ``deadline``);
    with ``projection``, the KPIECE projection on the first joints registered on the space."""
    space = state_space(cmap, cover_turns=cover_turns)
    slots = state_slots(space)
    if projection:
        space.registerDefaultProjection(_JointProjection(space, slots[: min(2, len(slots))]))
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    if is_lazy_map(cmap) and not hasattr(cmap, "rows_until"):
        is_valid, motions = _timed_checkers(space, si, cmap, deadline)
    else:  # a LevelTree bounds its own rows by the deadline within the solve (LevelTree.rows_until)
        is_valid, motions = validity_function(si, cmap), CSpaceMotionValidator(si, cmap)
    ss.setStateValidityChecker(is_valid)  # a plain function: no subclass trampoline
    si.setMotionValidator(motions)
    return _Setup(space, ss, si, space.allocState(), space.allocState())


# CSpaceMap -> {(cover turns, compiled checkers): _Setup}. Read and filled only under _OMPL_LOCK.
_SETUPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def clear_setups() -> None:
    """Drop the OMPL objects ``plan`` keeps per map (the next call on a map makes them afresh).

    Also run at interpreter exit, so that no OMPL object outlives Python's own clean-up (the
    bindings would report it as leaked)."""
    with _OMPL_LOCK:
        _SETUPS.clear()


def _clear_at_exit() -> None:
    # a thread still planning at exit holds the lock: its objects are left to the bindings
    if _OMPL_LOCK.acquire(timeout=1.0):
        try:
            _SETUPS.clear()
        finally:
            _OMPL_LOCK.release()


atexit.register(_clear_at_exit)


def _setup(cmap, name: str, cover_turns: int | None, deadline: float) -> tuple[_Setup, bool]:
    """``(setup, kept)``: the kept OMPL objects of a ``CSpaceMap`` and formulation (made on first
    use; ``kept`` True), or fresh ones for any other map (a level tree's checkers are timed by
    ``deadline``) and for a KPIECE planner on a compound space (its projection's set-up samples
    the space once, so a kept one would not draw what a fresh one draws). Keyed by the
    formulation and by whether the compiled checkers are switched on; a ``CSpaceMap`` never
    changes, so nothing else can go stale."""
    _, _, _, wrap = joint_info(cmap)
    projection = name in _NEEDS_PROJECTION and cover_turns is None and bool(wrap.any())
    if projection or type(cmap) is not CSpaceMap:
        return _make_setup(cmap, cover_turns, projection, deadline), False
    key = (cover_turns, backend.active("gridcheck") is not None)
    kept = _SETUPS.get(cmap)
    if kept is None:
        kept = _SETUPS[cmap] = {}
    setup = kept.get(key)
    if setup is None:
        setup = kept[key] = _make_setup(cmap, cover_turns, False, deadline)
    return setup, True


def _solve(
    cmap, name: str, form: _Formulation, time_limit: float, deadline: float, simplify: bool, improve: bool
) -> _Solved:
    """Run OMPL's planner ``name`` from ``form.start`` to ``form.goals`` (see :class:`_Formulation`)
    until ``deadline`` (a ``time.perf_counter()`` value; ``time_limit`` is the call's, for the
    messages). Called under ``_OMPL_LOCK``, after seeding."""
    n = len(form.start)
    left = deadline - time.perf_counter()
    if left <= 0.0:
        reason = "%s not run: the time limit of %g s ran out before it started" % (name, time_limit)
        return _Solved(np.zeros((0, n)), "failed", reason, 0.0, 0.0)
    setup, kept = _setup(cmap, name, form.cover_turns, deadline)
    try:
        return _run(setup, cmap, name, form, time_limit, deadline, simplify, improve)
    finally:
        if kept:
            setup.ss.clear()  # a kept set-up holds no planner data or solution between calls


def _run(setup: _Setup, cmap, name, form, time_limit, deadline, simplify, improve) -> _Solved:
    """The OMPL run of :func:`_solve` on ``setup``."""
    n = len(form.start)
    space, ss, si = setup.space, setup.ss, setup.si
    s0 = q_to_state(space, form.start, setup.start, check=False)  # start and goals are finite (check_limits)
    if len(form.goals) == 1:
        ss.setStartAndGoalStates(s0, q_to_state(space, form.goals[0], setup.goal, check=False))
    else:
        pdef = ss.getProblemDefinition()
        pdef.clearStartStates()
        pdef.clearSolutionPaths()
        ss.addStartState(s0)
        gs = ob.GoalStates(si)
        for g in form.goals:
            gs.addState(q_to_state(space, g, setup.goal, check=False))  # copied by GoalStates
        ss.setGoal(gs)
    obj = ob.PathLengthOptimizationObjective(si)
    if not improve:
        obj.setCostThreshold(obj.infiniteCost())  # the first solution satisfies it
    ss.setOptimizationObjective(obj)
    planner = getattr(og, name)(si)
    if hasattr(planner, "setRange"):
        planner.setRange(planner_range(cmap))
    ss.setPlanner(planner)
    if si.isSetup():  # a kept one: set up again, as setup() does a fresh one (it draws seeds: projections)
        si.setup()
    ss.setup()
    budget = deadline - time.perf_counter()
    if improve and simplify:
        budget *= 1.0 - SIMPLIFY_SHARE
    ptc = ob.timedPlannerTerminationCondition(max(budget, 0.0))
    if not improve:  # also stops planners that ignore the cost threshold (AORRTC)
        ptc = ob.plannerOrTerminationCondition(ptc, ob.exactSolnPlannerTerminationCondition(ss.getProblemDefinition()))
    status = ss.solve(ptc)
    t_solve = ss.getLastPlanComputationTime()
    kind = status.getStatus()
    if kind == ob.PlannerStatus.EXACT_SOLUTION:
        label, reason = "exact", ""
    elif kind == ob.PlannerStatus.APPROXIMATE_SOLUTION:
        label = "approximate"
        gap = ss.getProblemDefinition().getSolutionDifference()
        reason = "approximate solution: the path ends %.4g from the goal" % gap
    else:
        reason = "%s: %s within %g s" % (name, status.asString(), time_limit)
        return _Solved(np.zeros((0, n)), "failed", reason, t_solve, 0.0)
    raw = path_array(space, ss.getSolutionPath())
    if not simplify or len(raw) <= 2:
        return _Solved(raw, label, reason, t_solve, 0.0)
    left = deadline - time.perf_counter()
    if left <= 0.0:  # OMPL's simplifier runs one round even when its condition is already met
        return _Solved(raw, label, reason, t_solve, 0.0, False, "not run: the time limit ran out in the solve")
    ss.simplifySolution(ob.timedPlannerTerminationCondition(left))
    t_simp = ss.getLastSimplificationTime()
    if time.perf_counter() >= deadline:
        return _Solved(raw, label, reason, t_solve, t_simp, False, _SIMPLIFY_STOPPED)
    cand = path_array(space, ss.getSolutionPath())
    # keep the certificate: every simplified segment must pass the exact check again
    if (
        len(cand) >= 2
        and np.array_equal(cand[0], raw[0])
        and path_is_certified(cmap, cand, short_way=form.cover_turns is None)
    ):
        return _Solved(cand, label, reason, t_solve, t_simp, True)
    log.warning("%s: simplified path failed the exact motion check; keeping the planner's path", name)
    return _Solved(raw, label, reason, t_solve, t_simp)


_SIMPLIFY_STOPPED = "stopped at the time limit: the planner's path is returned, not simplified"
