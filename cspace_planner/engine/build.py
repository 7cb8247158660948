"""The deconstruction engine: certified C-obstacle bitmaps by per-link FFT correlation.

``build_cspace`` runs the paper's method level by level (docs/design.md): level k
evaluates body k in frame F_{k-1} for every prefix cell (q_1 … q_{k-1}) still free
after the earlier levels (pruning). For one prefix the whole row over q_k is a
circular cross-correlation along phi (linear along z for a prismatic joint) of the
obstacle occupancy of the bins with the link's swept occupancy, summed over the
cross-section bins: batches of FFTs. Obstacle points are culled per parent prefix to
the region link k can reach (the disk of interest), earlier non-adjacent bodies join
as obstacles, and every error source is covered by dilation (levels.py), so a cell
marked free is free throughout.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..errors import BuildError
from ..io.mapfile import BASE_LEVEL
from ..model.geometry import TWO_PI
from ..model.kinematics import joint_origins
from . import rasterise
from .cmap import CSpaceMap, memory_budget
from .envelope import Envelopes
from .levels import Level, Window, WorkBudget, build_profiles, plan_level, profile_work, set_bins
from .options import MAX_MARGIN, EngineOptions
from .rows import ClassSamples, LevelRows, estimate_row_points, row_points
from .selftable import NearSelfTable, shared_table
from .tree import LevelTree

if TYPE_CHECKING:  # for the annotations only
    from ..collision.selfcollision import SelfCollisionRules
    from ..model.chain import Chain
    from ..model.scene import Scene

log = logging.getLogger(__name__)

ENGINE_VERSION = "1.1"  # recorded in every map's meta
NEAR_GAP = 3  # a tree's deeper levels: pairs of bodies at most this many joints apart go to exact-distance tables
TREE_METHOD = 3  # a tree's rows: in its meta and cache key (2: exact-distance self tables; 3: envelope bits)
MAX_JOINTS = 4
DENSE_RESOLUTION = 64  # cells per joint of a dense map built without a resolution
MAX_AXIS_CELLS = 1 << 20  # cells on one joint (the memory check bounds the grid as a whole)
BYTES_PER_CELL = 24  # peak memory of a build per cell of the grid
BASE_BYTES = 256 << 20  # rows, samples and link profiles that do not grow with the grid


@dataclass
class _Class:
    """A class of obstacle points: the subset of body k's geometry they are checked against."""

    key: str
    mask: np.ndarray
    extra: float  # margin added to the dilation
    sources: list  # [(j or None, shape, pose in body j's frame / world)]


def count_arg(value, lo: int, hi: int | None, what: str) -> int:
    """``value`` as an int in [lo, hi] (no upper bound when hi is None); BuildError naming
    ``what`` otherwise (bools and non-integers included)."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not ok or value < lo or (hi is not None and value > hi):
        span = "from %d to %d" % (lo, hi) if hi is not None else "of at least %d" % lo
        raise BuildError("%s must be an integer %s, got %r" % (what, span, value))
    return int(value)


def resolution_of(chain, resolution) -> np.ndarray:
    """(n,) int cell counts from one int or one per joint ('auto' is resolved before, by
    auto.resolve); BuildError when unusable (not integers, bool, fewer than 2 or more than
    MAX_AXIS_CELLS cells on an axis)."""
    items = resolution if isinstance(resolution, (list, tuple)) else [resolution]
    if any(isinstance(v, (bool, np.bool_)) for v in items) or (
        isinstance(resolution, np.ndarray) and resolution.dtype.kind == "b"
    ):
        raise BuildError(
            "resolution must be 'auto', one integer or %d integers (one per joint: %s), got %r"
            % (chain.n, ", ".join(chain.joint_names), resolution)
        )
    try:
        res = np.atleast_1d(np.asarray(resolution))
    except (TypeError, ValueError):
        res = np.zeros(0)
    if res.size == 1:
        res = np.repeat(res.reshape(1), chain.n)
    with np.errstate(invalid="ignore"):
        integral = res.dtype.kind in "iuf" and bool(np.all(np.equal(np.mod(res, 1), 0)))
    if res.ndim != 1 or res.size != chain.n or not integral:
        raise BuildError(
            "resolution must be 'auto', one integer or %d integers (one per joint: %s), got %s"
            % (chain.n, ", ".join(chain.joint_names), resolution)
        )
    if np.any(res < 2):
        raise BuildError("resolution must be at least 2 cells per joint, got %s" % res.tolist())
    if np.any(res > MAX_AXIS_CELLS):
        raise BuildError("resolution must be at most %d cells per joint, got %s" % (MAX_AXIS_CELLS, res.tolist()))
    return res.astype(np.int64)


def margin_of(margin) -> float:
    """The margin as a float; BuildError unless a finite number of metres in [0, MAX_MARGIN]."""
    try:
        m = float("nan") if isinstance(margin, (bool, np.bool_, str, bytes)) else float(margin)
    except (TypeError, ValueError, OverflowError):
        m = float("nan")
    if not (np.isfinite(m) and 0.0 <= m <= MAX_MARGIN):
        raise BuildError(
            "margin must be a finite non-negative distance in metres (at most %g), got %r" % (MAX_MARGIN, margin)
        )
    return m


def _pairs_of(allowed_pairs) -> tuple:
    """``allowed_pairs`` as a tuple of (link, link) string pairs; BuildError otherwise."""
    try:
        pairs = tuple(tuple(p) for p in allowed_pairs)
    except TypeError:
        pairs = None
    if (
        isinstance(allowed_pairs, (str, bytes))
        or pairs is None
        or any(len(p) != 2 or not all(isinstance(x, str) for x in p) for p in pairs)
    ):
        raise BuildError("allowed_pairs must be pairs of link names, got %r" % (allowed_pairs,))
    return pairs


def _check_size(chain, res, dense=None) -> None:
    """BuildError when the dense grid (of all joints, or of the first ``dense`` joints of a
    level tree) has too many joints or needs more memory than the budget."""
    if dense is not None:
        res = res[:dense]
    elif chain.n > MAX_JOINTS:
        raise BuildError(
            "the dense C-space map supports up to %d active joints; %s has %d (%s). Lock joints with "
            "fixed={name: value} (CLI: --fix name=value) or choose joints=[...] (--joints a,b,c)"
            % (MAX_JOINTS, chain.source.name if chain.source else "the chain", chain.n, ", ".join(chain.joint_names))
        )
    cells = int(np.prod(res.astype(object)))
    need = cells * BYTES_PER_CELL + BASE_BYTES
    budget = memory_budget()
    if need > budget:
        raise BuildError(
            "a %s grid has %d cells and needs about %.1f GiB of memory (limit %.0f GiB); "
            "lower the resolution" % ("x".join(map(str, res)), cells, need / 2**30, budget / 2**30)
        )


def _canonical(chain, j, n_cells):
    """Cells of joint j that repeat an earlier cell mod 2 pi: (canon (N,), reps (U,))."""
    width = (chain.upper[j] - chain.lower[j]) / n_cells
    if chain.prismatic[j] or chain.upper[j] - chain.lower[j] <= TWO_PI + 1e-9:
        idx = np.arange(n_cells)
        return idx, idx
    per_turn = TWO_PI / width
    if abs(per_turn - round(per_turn)) > 1e-6 * per_turn:
        idx = np.arange(n_cells)  # cells are not aligned with the turn: no two are the same interval
        return idx, idx
    m = int(round(per_turn))
    canon = np.arange(n_cells) % m
    return canon, np.arange(min(m, n_cells))


def build_cspace(
    chain: Chain,
    scene: Scene,
    *,
    resolution: int | Sequence[int] | np.ndarray | str | None = None,
    margin: float = 0.0,
    self_collision: bool = True,
    allowed_pairs: Iterable[tuple[str, str]] = (),
    srdf: str | os.PathLike | None = None,
    progress: Callable[[int, int, int], object] | None = None,
    options: EngineOptions | None = None,
    tree: bool | None = None,
    dense_levels: int | None = None,
    eager_levels: int | None = None,
    memory_limit: int | None = None,
    table_cache: str | os.PathLike | None = None,
) -> CSpaceMap | LevelTree:
    """Build the certified C-space map of ``chain`` among ``scene``'s obstacles.

    Level k (k = 1 … n) evaluates body k for every prefix cell (q_1 … q_{k-1}) still free
    after the earlier levels; a cell left free is collision-free for every configuration
    inside it, closed box included (docs/design.md).

    Parameters
    ----------
    chain : Chain
        The robot; its limits (finite, lower < upper) are tiled by the cells. Up to
        MAX_JOINTS (4) active joints the map is one dense grid; with more (or ``tree=True``)
        it is a level tree (:class:`engine.tree.LevelTree`, see :func:`build_tree`).
    scene : Scene
        The obstacles, poses in the world frame (the URDF root link's), m.
    resolution : int, sequence of n int, (n,) int array, or "auto", optional
        Cells per joint (2 to MAX_AXIS_CELLS each; one int for every joint). "auto" (any
        case): the cells balanced by lever arm and, unless ``options`` are given, the
        bin budget that goes with them (auto.py; what the command line builds by
        default). Default: 64 for a dense map, "auto" for a level tree.
    margin : float
        Extra clearance around every obstacle of the scene, m, in [0, MAX_MARGIN]
        (self-collision pairs are checked without it).
    self_collision : bool
        Check non-adjacent bodies against each other.
    allowed_pairs : iterable of (str, str)
        URDF link pairs whose contact is allowed.
    srdf : str or os.PathLike, optional
        A MoveIt SRDF whose ``disable_collisions`` pairs are allowed too.
    progress : callable, optional
        Called as ``progress(level, rows_done, rows_total)`` while a level's rows are
        evaluated.
    options : EngineOptions, optional
        The engine's knobs (default ``EngineOptions()``, or the auto budget with
        ``resolution="auto"``).
    tree : bool, optional
        True: a level tree whatever the number of joints; False: a dense grid (BuildError
        beyond MAX_JOINTS joints); None (default): a tree beyond MAX_JOINTS joints.
    dense_levels, eager_levels, memory_limit : int, optional
        A level tree's dense levels, the levels computed eagerly, and the bytes of rows it
        keeps (:func:`build_tree`); ignored for a dense grid.
    table_cache : str or os.PathLike, optional
        A level tree's folder for the files of its self-collision tables (:func:`build_tree`);
        ignored for a dense grid.

    Returns
    -------
    CSpaceMap or LevelTree
        ``free`` ((N_1, …, N_n) bool): True where every configuration of the cell is
        collision-free; ``level`` ((N_1, …, N_n) uint8): 0 where free, else the first
        body found in collision (255: the fixed base touches an obstacle, and every
        cell collides); ``meta``: the build settings, content hashes of chain, scene
        and self-collision rules, and per-level statistics (``stats``).

    Raises
    ------
    BuildError
        ``resolution`` is not "auto", one int or n ints, or gives fewer than 2 or more
        than MAX_AXIS_CELLS cells on an axis; ``tree=False`` with more than MAX_JOINTS
        active joints; the grid needs more memory than half of this machine's; ``margin`` is
        not a finite number in [0, MAX_MARGIN]; ``self_collision`` is not a bool;
        ``allowed_pairs`` are not pairs of str; ``progress`` is not callable;
        ``options`` is not an EngineOptions; a joint's limits are not finite with lower
        < upper; an obstacle needs more surface samples than the engine allows.
    RobotModelError
        A chain geometry, DH value or base pose FCL cannot take (a Chain changed in
        code), an SRDF that is missing or malformed, an allowed pair naming an unknown
        link.
    SceneError
        An obstacle shape or pose FCL cannot take (a Scene changed in code).

    Examples
    --------
    >>> import numpy as np
    >>> from cspace_planner import ExactChecker, build_cspace, load_robot, load_scene
    >>> from cspace_planner.io.bundled import data_dir
    >>> chain = load_robot(data_dir("robots") / "planar_2r.urdf")
    >>> scene = load_scene(data_dir("scenes") / "planar_maze.yaml")
    >>> cmap = build_cspace(chain, scene, resolution=32)
    >>> cmap.shape, cmap.joint_names, cmap.free.dtype
    ((32, 32), ('joint_1', 'joint_2'), dtype('bool'))
    >>> bool(cmap.free.any()), cmap.meta["margin"], cmap.meta["self_collision"]
    (True, 0.0, True)

    Every free cell is free throughout; its centre, for one, passes the exact check:

    >>> centres = np.array([cmap.cell_center(i) for i in np.argwhere(cmap.free)])
    >>> bool(ExactChecker(chain, scene).in_collision_batch(centres).any())
    False
    >>> build_cspace(chain, scene, resolution=1)
    Traceback (most recent call last):
    ...
    cspace_planner.errors.BuildError: resolution must be at least 2 cells per joint, got [1, 1]
    """
    if tree is not None and not isinstance(tree, (bool, np.bool_)):
        raise BuildError("tree must be True, False or None, got %r" % (tree,))
    if tree or (tree is None and getattr(chain, "n", 0) > MAX_JOINTS):
        return build_tree(
            chain,
            scene,
            resolution="auto" if resolution is None else resolution,
            margin=margin,
            self_collision=self_collision,
            allowed_pairs=allowed_pairs,
            srdf=srdf,
            progress=progress,
            options=options,
            dense_levels=dense_levels,
            eager_levels=eager_levels,
            memory_limit=memory_limit,
            table_cache=table_cache,
        )
    t_start = time.perf_counter()
    resolution = DENSE_RESOLUTION if resolution is None else resolution
    settings = build_settings(chain, scene, resolution, margin, self_collision, allowed_pairs, srdf, progress, options)
    stats = {
        "levels": [],
        "engine_version": ENGINE_VERSION,
        "resolution": settings.res.tolist(),
        "margin": float(settings.margin),
        "self_collision": bool(self_collision),
        "obstacles": len(scene.obstacles),
        "options": asdict(settings.options),
    }
    base_hits = base_collisions(chain, scene, settings.margin)
    if base_hits:
        return _base_in_collision(chain, scene, settings, stats, base_hits, t_start)
    free, level_map = run_levels(chain, scene, settings, stats, progress)
    stats["time_s"] = time.perf_counter() - t_start
    stats["free_fraction"] = float(free.mean())
    free.flags.writeable = False  # handed over: the map adopts an array it owns without a copy
    return CSpaceMap(
        free,
        chain.joint_names,
        settings.lower,
        settings.upper,
        wrap=chain.wrap,
        level=level_map,
        meta=map_meta(chain, scene, settings.rules, stats),
    )


class Settings(NamedTuple):
    """The arguments of a build, checked and resolved (see :func:`_settings`)."""

    res: np.ndarray  # (n,) int64 cells per joint
    margin: float
    options: EngineOptions
    rules: SelfCollisionRules | None  # None: no self-collision checks
    lower: np.ndarray  # (n,) float joint limits the cells tile
    upper: np.ndarray
    dense: int  # the levels built as one dense grid (n for a dense map; fewer for a level tree)
    near_self: bool  # body k against body k - 2 by a NearSelfTable (a level tree), not by the rows
    tables: str | None = None  # the folder of the tables' files (selftable.shared_table), None: none


def build_settings(
    chain, scene, resolution, margin, self_collision, allowed_pairs, srdf, progress, options, dense=None, tables=None
) -> Settings:
    """The arguments of :func:`build_cspace` checked (BuildError, in the order its docstring
    lists them) and resolved: 'auto', the default options, the self-collision rules. ``dense``:
    the levels a level tree builds densely (``engine.tree``; None for a dense map); ``tables``:
    the folder of its self-collision tables' files (``table_cache``)."""
    from ..collision.exact import check_geometry
    from ..collision.selfcollision import SelfCollisionRules
    from .auto import resolve

    if options is not None and not isinstance(options, EngineOptions):
        raise BuildError("options must be an EngineOptions or None, got %r" % (options,))
    resolution, options = resolve(chain, resolution, options, dense=dense)
    options = options or EngineOptions()
    res = resolution_of(chain, resolution)
    _check_size(chain, res, dense)
    margin = margin_of(margin)
    if not isinstance(self_collision, (bool, np.bool_)):
        raise BuildError("self_collision must be True or False, got %r" % (self_collision,))
    allowed_pairs = _pairs_of(allowed_pairs)
    if progress is not None and not callable(progress):
        raise BuildError("progress must be a callable (level, done, total) or None, got %r" % (progress,))
    check_geometry(chain, scene)  # a Chain or Scene built or changed in code: what FCL and the rows will see
    rules = SelfCollisionRules(chain, allowed_pairs=allowed_pairs, srdf=srdf) if self_collision else None
    lower, upper = chain.lower.astype(float), chain.upper.astype(float)
    for name, lo, hi in zip(chain.joint_names, lower, upper):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise BuildError(
                "joint %s: the limits [%r, %r] must be finite with lower < upper" % (name, float(lo), float(hi))
            )
    return Settings(
        res=res,
        margin=margin,
        options=options,
        rules=rules,
        lower=lower,
        upper=upper,
        dense=chain.n if dense is None else dense,
        near_self=dense is not None and rules is not None,
        tables=_folder_of(tables),
    )


def _folder_of(folder) -> str | None:
    """``table_cache`` checked: None, or a str or os.PathLike naming a folder (which need not
    exist yet: it is made when a table is first written)."""
    if folder is None:
        return None
    try:
        path = os.fspath(folder)
    except TypeError:
        raise BuildError("table_cache must be a folder path or None, got %r" % (folder,)) from None
    if isinstance(path, bytes) or not path or "\0" in path or os.path.exists(path) and not os.path.isdir(path):
        raise BuildError("table_cache must name a folder, got %r" % (folder,))
    return path


def _base_in_collision(chain, scene, settings: Settings, stats, base_hits, t_start) -> CSpaceMap:
    """The map of a robot whose fixed base touches an obstacle: every cell collides (label BASE_LEVEL, 255)."""
    stats["base_in_collision"] = [list(p) for p in base_hits]
    stats["time_s"] = time.perf_counter() - t_start
    log.warning(
        "the robot's base touches %s: every configuration collides", ", ".join(sorted({b for _, b in base_hits}))
    )
    shape = tuple(settings.res)
    free = np.zeros(shape, dtype=bool)
    level_map = np.full(shape, BASE_LEVEL, dtype=np.uint8)
    return CSpaceMap(
        free,
        chain.joint_names,
        settings.lower,
        settings.upper,
        wrap=chain.wrap,
        level=level_map,
        meta=map_meta(chain, scene, settings.rules, stats),
    )


def run_levels(chain, scene, settings: Settings, stats, progress, stop=None) -> tuple[np.ndarray, np.ndarray]:
    """Levels 1 … ``stop`` (default n) in order, each on the prefix cells the earlier ones left
    free (pruning), with their statistics appended to ``stats["levels"]``. Returns the grid of
    joints 1 … stop: its ``free`` (bool) and ``level`` (uint8: the first colliding body, 0 where
    free)."""
    n, res, lower = chain.n if stop is None else stop, settings.res, settings.lower
    canon, reps = zip(*(_canonical(chain, j, int(res[j])) for j in range(n)))
    free_red = np.ones((), dtype=bool)  # free prefix cells on the reduced grid
    collided = []  # per level: (reduced prefix..., N_k) bool, newly colliding at that level
    sample_cache = {}
    for k in range(1, n + 1):
        t0 = time.perf_counter()
        near = _near_tables(chain, k, settings, gaps=(2,)) if settings.near_self else []
        classes = _point_classes(chain, k, settings.rules, settings.margin, skip_owners={t.j for t in near})
        rows_todo = int(free_red.sum())
        level = plan_level(chain, k, lower, settings.upper, res, settings.options)
        rows_total = int(np.prod(res[: k - 1])) if k > 1 else 1
        free_full_count = int(free_red.astype(np.int64)[np.ix_(*canon[: k - 1])].sum()) if k > 1 else 1
        hit, lstats = _evaluate_level(
            chain, scene, level, classes, free_red, reps, settings, sample_cache, rows_todo, progress
        )
        for table in near:  # body k against body k - 2, on the kept cells of joint k - 1
            hit = hit | table.rows(reps[k - 2])
        new_free = free_red[..., None] & ~hit
        collided.append(hit & free_red[..., None])
        lstats.update(
            {
                "level": k,
                "joint": chain.joint_names[k - 1],
                "body": chain.bodies[k].name,
                "rows_total": rows_total,
                "rows_pruned": rows_total - free_full_count,
                "rows_reused": free_full_count - lstats.get("rows_evaluated", 0),
                "fft_length": level.n_fft,
                "groups": level.n_groups,
                "bins": [level.n_a, level.n_b],
                "work_budget": None if level.budget is None else asdict(level.budget),
                "bin_size_m": level.size,
                "cover_m": level.cover,
                "sweep": level.sweep,
                "prefix_bound": [level.bound_c, level.bound_d],
                "time_s": time.perf_counter() - t0,
            }
        )
        stats["levels"].append(lstats)
        log.info("level %d (%s): %s", k, chain.joint_names[k - 1], lstats)
        if free_red.any() and not new_free.any():
            _note_all_colliding(stats, chain, k, any(c.key != "world" for c in classes))
        free_red = new_free if k == n else new_free[..., reps[k - 1]]
    return _expand(free_red, collided, canon, res[:n])


def _evaluate_level(
    chain, scene, level, classes, free_red, reps, settings: Settings, sample_cache, rows_todo, progress
) -> tuple[np.ndarray, dict]:
    """Level k on the free prefix cells: ``(hit (reduced prefix..., N_k) bool, statistics)``.
    A body without geometry collides nowhere; with no obstacle surface in its reach window the
    level is all free, or all colliding when the window's centre lies inside an obstacle."""
    res, options = settings.res, settings.options
    n_k = int(res[level.k - 1])
    if level.empty:
        return np.zeros(free_red.shape + (n_k,), dtype=bool), {"rows_evaluated": 0, "points": 0}
    masks = [(c.key, c.mask, c.extra) for c in classes]
    _choose_bins(chain, scene, level, classes, free_red, reps, settings, sample_cache, rows_todo)
    samples = _samples(classes, scene, level, sample_cache)
    if sum(len(s.points) for s in samples) == 0:
        # no obstacle surface anywhere body k can reach: free, unless the whole reach
        # ball lies inside an obstacle (then nothing of it is on a surface either)
        inside = any(
            rasterise.contains(ob.shape, ob.pose, level.window.centre[None])[0]
            for ob in scene.obstacles
            if rasterise.can_enclose(ob.shape)
        )
        hit = np.full(free_red.shape + (n_k,), inside, dtype=bool)
        return hit, {"rows_evaluated": 0, "points": 0, "no_obstacle_in_reach": True}
    build_profiles(level, chain, masks, options)
    rows = LevelRows(chain, scene, level, classes, samples, options)
    return rows.evaluate(free_red, reps, settings.lower, res, progress)


def _expand(free_red, collided, canon, res) -> tuple[np.ndarray, np.ndarray]:
    """The reduced prefix axes expanded back to the full grid: ``(free, level)``, ``level``
    the first level each cell collides at (0 where free)."""
    n = len(res)
    free = free_red[np.ix_(*canon[: n - 1], np.arange(int(res[n - 1])))] if n > 1 else free_red
    level_map = np.zeros(tuple(res), dtype=np.uint8)
    for k, hit in enumerate(collided, start=1):
        full = hit[np.ix_(*canon[: k - 1], np.arange(int(res[k - 1])))] if k > 1 else hit
        full = full.reshape(full.shape + (1,) * (n - k))
        level_map[np.broadcast_to(full, level_map.shape) & (level_map == 0)] = k
    return free, level_map


def _note_all_colliding(stats, chain, k, self_checked) -> None:
    """Level k left no free cell: say so, with what usually causes it."""
    body = chain.bodies[k].name
    hint = (
        "if parts of the robot sit this close by design (a UR5's upper arm passes within 6-17 mm of its "
        "base), pass the robot's SRDF (--srdf) or allowed pairs; otherwise raise the resolution"
        if self_checked
        else "raise the resolution, or check the scene"
    )
    msg = "every cell still free before level %d (%s, body %s) collides there: the map has no free cell; %s" % (
        k,
        chain.joint_names[k - 1],
        body,
        hint,
    )
    stats.setdefault("warnings", []).append(msg)
    log.warning("%s", msg)


def map_meta(chain, scene, rules, stats) -> dict:
    """What a map file records about how it was built (hashes checked when it is reused)."""
    return {
        "engine_version": ENGINE_VERSION,
        "robot": str(chain.source) if chain.source else None,
        "robot_digest": chain.digest(),
        "scene": str(scene.source) if getattr(scene, "source", None) else None,
        "scene_digest": scene.digest(),
        "resolution": stats["resolution"],
        "margin": stats["margin"],
        "self_collision": stats["self_collision"],
        "rules_digest": rules.digest() if rules is not None else None,
        # the allowed link pairs themselves (rules_digest is their hash): a map used without
        # --srdf/--allow applies its own (cli_commands.map_settings)
        "allowed_pairs": sorted(sorted(p) for p in rules.listed) if rules is not None else [],
        "locked": dict(chain.locked),
        "stats": stats,
    }


def base_collisions(chain, scene, margin) -> list:
    """Obstacles the fixed base (body 0) touches: every configuration collides then."""
    if not chain.bodies[0].collisions or not scene.obstacles:
        return []
    from ..collision.exact import ExactChecker

    checker = ExactChecker(chain, scene, self_collision=False, padding=margin)
    base_links = set(chain.bodies[0].links)
    q = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
    return [p for p in checker.colliding_pairs(q) if p[0] in base_links or p[1] in base_links]


def _point_classes(chain, k, rules, margin, skip_owners=frozenset()) -> list:
    """Obstacle point classes of level k: the world (with margin) and earlier bodies (but the
    bodies ``skip_owners``, whose pairs NearSelfTables answer)."""
    body = chain.bodies[k]
    nk = len(body.collisions)
    world = _Class("world", np.ones(nk, dtype=bool), float(margin), [])
    classes = {"world": world}
    if rules is not None:
        for j, gi, mask in rules.obstacle_geometries_for(k):
            if j in skip_owners:
                continue
            key = "self:" + "".join("1" if m else "0" for m in mask)
            cls = classes.setdefault(key, _Class(key, np.asarray(mask, bool), 0.0, []))
            g = chain.bodies[j].collisions[gi]
            cls.sources.append((j, g.shape, g.pose))
    return list(classes.values())


def _samples(classes, scene, level, cache) -> list[ClassSamples]:
    """Per class, its obstacle points and the body carrying each (-1: the world).

    World obstacles are sampled only inside the ball body k can reach at any
    configuration (``level.window``), at the level's cover radius.
    """
    out = []
    window = level.window
    wkey = None if window is None else (tuple(np.round(window.centre, 9)), round(window.radius, 9))
    for cls in classes:
        pts, owner = [], []
        if cls.key == "world":
            for ob in scene.obstacles:
                key = (id(ob), level.cover, wkey)
                if key not in cache:
                    cache[key] = rasterise.surface_samples(ob.shape, ob.pose, level.cover, window)
                pts.append(cache[key])
                owner.append(np.full(len(cache[key]), -1))
        for j, shape, pose in cls.sources:
            key = (id(shape), id(pose), level.cover)
            if key not in cache:
                cache[key] = rasterise.surface_samples(shape, pose, level.cover)
            pts.append(cache[key])
            owner.append(np.full(len(cache[key]), j))
        if pts:
            out.append(ClassSamples(np.concatenate(pts), np.concatenate(owner)))
        else:
            out.append(ClassSamples(np.zeros((0, 3)), np.zeros(0, dtype=np.int64)))
    return out


def _reach_window(chain, level: Level, margin: float) -> Window:
    """A world ball holding body k, and everything within its dilation and the margin, at
    every configuration — through the URDF joint origins P_1 … P_k."""
    origins = joint_origins(chain)
    radius = origins.link_sum(0, level.k - 1, start=level.reach)
    pad = level.bound_c + level.bound_d * level.reach + level.size + level.cover + margin
    return Window(origins.points[0].copy(), radius + pad + 2.0 * level.size)


def _choose_bins(chain, scene, level: Level, classes, free_red, reps, settings: Settings, cache, rows_todo) -> None:
    """Bin size and obstacle-sample cover for a level, as fine as its work budget allows.

    The defaults are fractions of the level's inherent slack (prefix motion plus the
    link's own cell sweep). The obstacle points one row sees are counted on a few
    sample rows at the default cover; bins and cover then scale by
    sqrt(rows * points / budget), within [finest, coarsest] of the defaults. Finer
    bins and denser samples only tighten the map: certification holds at any size.
    A bin budget r times the default's (r > 1) lifts the limits with it: pairs_max times r,
    finest over sqrt(r) (the work grows as 1 / scale²). grid_max, the cap on one link
    occupancy's distance evaluations, is not lifted: on mesh links those evaluations are costly.
    Sets ``level``'s bins and cover (:func:`set_bins`), its ``window`` and its ``budget``.
    """
    _default_bins(chain, level, settings)
    samples = _samples(classes, scene, level, cache)
    per_row = estimate_row_points(chain, level, samples, free_red, reps, settings.lower, settings.res)
    cells = float(np.prod(settings.res[: settings.dense].astype(float)))
    scale_bins(chain, level, settings, rows_todo, per_row, cells)


def _default_bins(chain, level: Level, settings: Settings) -> tuple[float, float]:
    """Set the level's default bins and cover (fractions of its inherent slack) and its window;
    returns them as ``(size, cover)``."""
    options = settings.options
    inherent = max(level.inherent, options.min_size)
    cover_t = max(options.min_size, options.cover_scale * inherent)
    size_t = max(options.min_size, options.bin_scale * inherent)
    set_bins(level, size_t, cover_t, settings.margin)
    level.window = _reach_window(chain, level, settings.margin)
    return size_t, cover_t


def scale_bins(chain, level: Level, settings: Settings, rows_todo: int, per_row: float, cells: float) -> None:
    """Bins and cover of a level for ``rows_todo`` rows of ``per_row`` obstacle points each (at
    the default cover), on a grid of ``cells`` cells: the defaults scaled by
    sqrt(rows * points / budget), within [finest, coarsest] (see :func:`_choose_bins`)."""
    margin, options = settings.margin, settings.options
    size_t, cover_t = _default_bins(chain, level, settings)
    raised = options.budget_ratio()  # a larger bin budget also lifts the limits of the work
    finest = options.finest / np.sqrt(raised)
    budget = float(np.clip(options.pairs_per_cell * cells, options.pairs_min, options.pairs_max * raised))
    scale = np.sqrt(max(rows_todo, 1) * per_row / budget) if per_row > 0 else finest
    scale = float(np.clip(scale, finest, options.coarsest))
    cover = max(options.min_size, cover_t * scale)
    size = max(options.min_size, size_t * scale)
    set_bins(level, size, cover, margin)
    while profile_work(level, options) > options.grid_max:
        size *= 1.25
        set_bins(level, size, cover, margin)
    level.window = _reach_window(chain, level, margin)
    level.budget = WorkBudget(pairs=budget, points_per_row=per_row, scale=scale)


# the rows a level tree's deeper level sizes its bins for (``scale_bins``): the same work per
# level as the last level of an 'auto' map of 3 joints, however few rows a query reaches
TREE_LEVEL_ROWS = 1_000
DEFAULT_DENSE_LEVELS = 3  # the dense levels of a level tree, unless asked otherwise
TREE_SAMPLE_PARENTS = 16  # parents the obstacle points per row are counted on, to size the bins


@dataclass
class DeepLevel:
    """A level below a level tree's dense part, planned once and evaluated row by row.

    ``rows`` evaluates the rows a query reaches (``LevelRows.evaluate_parents``); when it is
    None, every row of the level is ``constant``: False when body k has no geometry or no
    obstacle surface lies in its reach (free), True when its whole reach lies inside an
    obstacle (colliding).
    """

    k: int
    level: Level
    rows: LevelRows | None
    constant: bool = False
    near: tuple[NearSelfTable, ...] = ()  # body k against the earlier bodies the rules check it with


def deep_level(chain, scene, k: int, settings: Settings, sample_cache: dict) -> DeepLevel:
    """Plan level k of a level tree: bins sized for TREE_LEVEL_ROWS rows, from the obstacle
    points counted on TREE_SAMPLE_PARENTS parents spread over the prefix cells by a fixed
    sequence (so the level, and every row of it, is the same whichever rows are asked first),
    profiles and spectra built, ready for :meth:`LevelRows.evaluate_parents`."""
    res, options = settings.res, settings.options
    level = plan_level(chain, k, settings.lower, settings.upper, res, options)
    if level.empty:
        return DeepLevel(k, level, None, False)
    near = tuple(_near_tables(chain, k, settings, gaps=range(2, NEAR_GAP + 1)))
    classes = _point_classes(chain, k, settings.rules, settings.margin, skip_owners={t.j for t in near})
    _default_bins(chain, level, settings)
    samples = _samples(classes, scene, level, sample_cache)
    rng = np.random.default_rng(k)
    cells = rng.integers(0, res[: k - 2], size=(TREE_SAMPLE_PARENTS, k - 2)) if k > 2 else None
    widths = (settings.upper - settings.lower) / res
    parent_q = settings.lower[: k - 2] + (cells + 0.5) * widths[: k - 2] if cells is not None else np.zeros((1, 0))
    per_row = row_points(chain, level, samples, parent_q) if k >= 2 else 0.0
    scale_bins(chain, level, settings, TREE_LEVEL_ROWS, per_row, float(TREE_LEVEL_ROWS * int(res[k - 1])))
    samples = _samples(classes, scene, level, sample_cache)
    if sum(len(s.points) for s in samples) == 0:
        inside = any(
            rasterise.contains(ob.shape, ob.pose, level.window.centre[None])[0]
            for ob in scene.obstacles
            if rasterise.can_enclose(ob.shape)
        )
        return DeepLevel(k, level, None, bool(inside), near)
    build_profiles(level, chain, [(c.key, c.mask, c.extra) for c in classes], options)
    rows = LevelRows(chain, scene, level, classes, samples, options)
    rows.relative_self = True
    return DeepLevel(k, level, rows, False, near)


def build_tree(
    chain: Chain,
    scene: Scene,
    *,
    resolution: int | Sequence[int] | np.ndarray | str = "auto",
    margin: float = 0.0,
    self_collision: bool = True,
    allowed_pairs: Iterable[tuple[str, str]] = (),
    srdf: str | os.PathLike | None = None,
    progress: Callable[[int, int, int], object] | None = None,
    options: EngineOptions | None = None,
    dense_levels: int | None = None,
    eager_levels: int | None = None,
    memory_limit: int | None = None,
    table_cache: str | os.PathLike | None = None,
) -> LevelTree:
    """Build the level tree of ``chain`` among ``scene``'s obstacles.

    Parameters
    ----------
    chain, scene, resolution, margin, self_collision, allowed_pairs, srdf, progress, options
        As for ``build_cspace``; "auto" resolution is ``auto.tree_resolution``.
    dense_levels : int, optional
        The levels built as one dense grid (1 … min(n, MAX_JOINTS); default
        min(n, DEFAULT_DENSE_LEVELS)).
    eager_levels : int, optional
        Compute every node down to this level now (:meth:`LevelTree.deepen`).
    memory_limit : int, optional
        Bytes of memoised nodes (default: a quarter of ``memory_budget()``).
    table_cache : str or os.PathLike, optional
        A folder for the exact-distance self-collision tables (``engine.selftable``). They
        depend on the robot, its rules and the grid of the joints they span, not on the
        scene: every tree of the process shares them anyway; with a folder, a table's rows
        are also read from its file there and written back by ``selftable.save_tables()``
        (``cached_map`` and the command line keep them under the map cache).

    Returns
    -------
    LevelTree

    Raises
    ------
    BuildError
        As ``build_cspace`` for the shared arguments; ``dense_levels``, ``eager_levels`` or
        ``memory_limit`` out of range; ``table_cache`` not a folder path.
    """
    top = min(chain.n, MAX_JOINTS)
    dense_levels = min(chain.n, DEFAULT_DENSE_LEVELS) if dense_levels is None else dense_levels
    dense_levels = count_arg(dense_levels, 1, top, "dense_levels")
    memory_limit = memory_budget() // 4 if memory_limit is None else memory_limit
    memory_limit = count_arg(memory_limit, 0, None, "memory_limit (bytes)")
    if eager_levels is not None:  # checked before the dense levels are built
        eager_levels = count_arg(eager_levels, dense_levels, chain.n, "eager_levels")
    t_start = time.perf_counter()
    settings = build_settings(
        chain, scene, resolution, margin, self_collision, allowed_pairs, srdf, progress, options, int(dense_levels),
        table_cache,
    )  # fmt: skip
    stats = {
        "levels": [],
        "kind": "level_tree",
        "engine_version": ENGINE_VERSION,
        "tree_method": TREE_METHOD,
        "resolution": settings.res.tolist(),
        "dense_levels": int(dense_levels),
        "options": asdict(settings.options),
        "margin": float(settings.margin),
        "self_collision": bool(self_collision),
        "obstacles": len(scene.obstacles),
    }
    base_hits = base_collisions(chain, scene, settings.margin)
    if base_hits:
        stats["base_in_collision"] = [list(p) for p in base_hits]
        dense_free = np.zeros(tuple(settings.res[:dense_levels]), dtype=bool)
        labels = np.full(dense_free.shape, BASE_LEVEL, dtype=np.uint8)
    else:
        dense_free, labels = run_levels(chain, scene, settings, stats, progress, stop=int(dense_levels))
        dense_free = np.ascontiguousarray(dense_free)
    stats["time_s"] = time.perf_counter() - t_start
    meta = map_meta(chain, scene, settings.rules, stats)
    tree = make_tree(chain, scene, settings, dense_free, meta, memory_limit, labels)
    if eager_levels is not None:
        tree.deepen(eager_levels, progress)
    return tree


def _near_tables(chain, k: int, settings: Settings, gaps=None) -> list[NearSelfTable]:
    """The NearSelfTables of body k against each earlier body j the rules check it with, for
    k - j in ``gaps`` (default: every j <= k - 2), when body k has geometry. The deeper levels of
    a tree use them for k - j <= NEAR_GAP: bodies a few joints apart are the ones that sit close
    by design, where the FFT rows' dilation closes the gap; bodies farther apart rarely come
    close, and their table rows would cost exact tests wherever their reach overlaps."""
    if settings.rules is None or k < 2 or not chain.bodies[k].collisions:
        return []
    by_body: dict[int, list] = {}
    for j, gi, mask in settings.rules.obstacle_geometries_for(k):
        if j <= k - 2 and (gaps is None or k - j in gaps):
            by_body.setdefault(j, []).append((gi, mask))
    return [
        shared_table(chain, k, j, pairs, settings.lower, settings.upper, settings.res, settings.tables)
        for j, pairs in sorted(by_body.items())
    ]


def make_tree(chain, scene, settings: Settings, dense_free, meta, memory_limit: int, labels=None) -> LevelTree:
    """A LevelTree over these dense levels (and their ``labels``, when known), its deeper levels
    planned on first use by :func:`deep_level` with ``settings`` (one obstacle-sample cache
    for all of them)."""
    samples: dict = {}

    def plan(k):
        return deep_level(chain, scene, k, settings, samples)

    def envelopes():
        return make_envelopes(chain, scene, settings)

    return LevelTree(chain, scene, settings, dense_free, meta, memory_limit, plan, labels, envelopes)


def make_envelopes(chain, scene, settings: Settings) -> Envelopes:
    """The envelope bits of a tree with these settings (``engine.envelope``): per body m, the earlier
    bodies the deeper levels' FFT rows check it with are those more than NEAR_GAP joints before it
    (the nearer ones are the exact-distance tables', :func:`_near_tables`); every body is listed, so
    the bits of a level above the dense ones (which no row asks for) hold as well."""
    far = {}
    if settings.rules is not None:
        for m in range(1, chain.n + 1):
            if chain.bodies[m].collisions:
                far[m] = sorted({j for j, _, _ in settings.rules.obstacle_geometries_for(m) if m - j > NEAR_GAP})
    return Envelopes(chain, scene, settings.lower, settings.upper, settings.res, settings.margin, far)
