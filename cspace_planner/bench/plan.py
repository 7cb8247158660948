"""``cspace-plan bench plan``: what the map buys a planner, measured in one run.

1. Cost per check through ``si.isValid``: CSpaceValidityChecker against an empty Python
   checker subclass (the floor for any Python checker) and against ExactChecker.
2. ``CSpaceMap.is_free_batch`` throughput.
3. Planning on every bundled query with the same planner and seeds: (a) the map's
   validity checker and certified motion validator, on the auto-resolution map with the
   bin budget of an 'auto' map (what cspace-plan builds) and with 48, (b) ExactChecker with OMPL's own discrete
   motion validator, whose paths are re-checked ten times finer (how many collide between
   the states it checked). Median solve time, success rate, ratio.
4. Optionally (``--arena out.db``) an OMPL benchmark log of several planners on one
   problem and the Planner Arena SQLite database built from it.

``--interleaved SCENE`` instead compares the auto map's bin budget with the engine's default on
one scene's 3-joint queries, seeds interleaved (print_interleaved).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..errors import SceneError
from ..io.bundled import data_dir
from ..model.geometry import TWO_PI

if TYPE_CHECKING:
    from ..engine.cmap import CSpaceMap
    from ..engine.options import EngineOptions

PLANNER = "RRTConnect"
TIGHT_BIN_BUDGET = 48.0  # the second map column: 8x the engine's default bin budget, 2x the 3-joint auto one
SEEDS = 15  # seeds per query: solve times are heavy-tailed, and their medians need many seeds
CHECK_RESOLUTION = 0.005  # OMPL's discrete motion checks every 0.5 % of the space's extent


class ExactPlan(NamedTuple):
    """The outcome of :func:`plan_with_exact`."""

    status: str  # "exact" or "failed"
    solve_s: float  # OMPL's planner time
    path: np.ndarray  # (m, n) joint values; (0, n) when it failed


def plan_with_exact(chain, exact, start, goal, *, planner=PLANNER, time_limit=10.0, seed=None, step=None) -> ExactPlan:
    """Plan with ExactChecker as the validity checker and OMPL's default discrete motion
    validator (a state every 0.5 % of the space extent); ``step``: the planner's range, as
    the map planner's (planning.planner_range)."""
    from ompl import base as ob
    from ompl import geometric as og

    from ..planning.ompl_adapter import q_to_state, state_space, state_to_q
    from ..planning.planner import path_array, seed_ompl

    space = state_space(chain)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()

    def valid(state):
        return not exact.in_collision(state_to_q(space, state))

    ss.setStateValidityChecker(valid)
    si.setStateValidityCheckingResolution(CHECK_RESOLUTION)
    ss.setStartAndGoalStates(q_to_state(space, start), q_to_state(space, goal))
    obj = ob.PathLengthOptimizationObjective(si)
    obj.setCostThreshold(obj.infiniteCost())
    ss.setOptimizationObjective(obj)
    p = getattr(og, planner)(si)
    if step is not None and hasattr(p, "setRange"):
        p.setRange(step)
    ss.setPlanner(p)
    seed_ompl(seed)
    ss.setup()
    status = ss.solve(ob.timedPlannerTerminationCondition(float(time_limit)))
    t = ss.getLastPlanComputationTime()
    exact_sol = status.getStatus() == ob.PlannerStatus.EXACT_SOLUTION
    path = path_array(space, ss.getSolutionPath()) if exact_sol else np.zeros((0, chain.n))
    return ExactPlan("exact" if exact_sol else "failed", t, path)


DENSE_FRACTION = 0.0005  # re-check of the exact planner's paths: a tenth of its validator's step


def collides_between_checks(chain, exact, path, frac=DENSE_FRACTION) -> bool:
    """True when ``path`` (the exact planner's, (m, n)) hits an obstacle between the states its
    discrete motion validator checked: the path re-checked in steps of ``frac`` of every joint
    range (continuous joints the short way round, as OMPL's SO2 space interpolates)."""
    span = chain.upper - chain.lower
    span = np.where(np.isfinite(span), span, TWO_PI)
    for a, b in zip(path[:-1], path[1:]):
        d = b - a
        d[chain.wrap] = (d[chain.wrap] + np.pi) % TWO_PI - np.pi
        m = int(np.ceil(np.max(np.abs(d) / (frac * span)))) + 1
        if exact.in_collision_batch(a + np.linspace(0.0, 1.0, m)[:, None] * d).any():
            return True
    return False


def bundled_queries(max_joints=4):
    """(scene file, query) of every bundled query with at most ``max_joints`` active joints."""
    from ..io.robot import load_robot
    from ..io.scene_files import load_scene

    out = []
    for f in sorted(data_dir("scenes").glob("*.yaml")):
        scene = load_scene(f)
        for q in scene.queries:
            n = len(q.joints) if q.joints else load_robot(q.robot).n - len(q.fixed or {})
            if n <= max_joints:
                out.append((f, q))
    return out


def query_chain(query):
    """The chain of a bundled ``query``: its robot with its active joints and locked values."""
    from ..io.robot import load_robot

    full = load_robot(query.robot)
    names = query.check_against(full.joint_names)
    return load_robot(query.robot, joints=list(names), fixed=query.fixed)


def print_plan(out, repeats, quick, arena) -> None:
    """The tables of ``cspace-plan bench plan`` on ``out``: the cost per check, the batch
    throughput, planning with the map against the exact planner on every bundled query and,
    with ``arena`` (a database path), the Planner Arena run."""
    from ..engine.cache import cached_map
    from ..io.robot import load_robot
    from ..io.scene_files import load_scene

    # 1. per-check cost, on the paper arm's 3-joint map
    scene = load_scene(data_dir("scenes") / "paper_case.yaml")
    chain = load_robot(data_dir("robots") / "paper_arm.urdf")
    cmap, _, _ = cached_map(chain, scene, resolution="auto")
    print_check_costs(out, chain, scene, cmap, repeats, quick)
    # 2. batch throughput
    print_batch_rate(out, cmap, repeats, quick)
    # 3. planning, same planner and seeds; the map side on default maps and on tighter ones
    print_planning(out, quick)
    if arena:
        res = arena_database(arena, quick=quick)
        print(
            "\nOMPL benchmark log %s and Planner Arena database %s (%s)" % (res["log"], arena, res["summary"]), file=out
        )


def print_check_costs(out, chain, scene, cmap, repeats, quick) -> None:
    """The cost per check through ``si.isValid`` of the map's checkers and of ExactChecker,
    against the empty Python checker (bench_validity), as a table."""
    from ..collision.exact import ExactChecker
    from .ompl import bench_validity

    exact = ExactChecker(chain, scene)
    v = bench_validity(
        cmap, 200_000 if quick else 1_000_000, validity_fn=exact, n_calls_fn=2_000 if quick else 10_000, repeats=repeats
    )
    print(
        "Cost per check through si.isValid (paper_arm, %s map; median of %d)"
        % ("x".join(map(str, cmap.shape)), repeats),
        file=out,
    )
    print("| checker | µs per check | ratio to the empty Python checker |", file=out)
    print("|---|---|---|", file=out)
    # ratios: the median over the interleaved repeats of the ratio within a repeat (bench_validity)
    for label, key, ratio in (
        ("empty Python subclass (floor)", "floor", None),
        ("CSpaceValidityChecker", "cspace", "ratio"),
        ("the same test as a plain callable (used by plan)", "plain", "plain_ratio"),
        ("ExactChecker (python-fcl)", "fn", "fn_ratio"),
    ):
        if key + "_us" in v:
            print("| %s | %.3f | %.1fx |" % (label, v[key + "_us"], v[ratio] if ratio else 1.0), file=out)


def print_batch_rate(out, cmap, repeats, quick) -> None:
    """``CSpaceMap.is_free_batch`` throughput on uniform random states, median of ``repeats``."""
    rng = np.random.default_rng(0)
    Q = rng.uniform(cmap.lower, cmap.upper, size=(2_000_000 if not quick else 500_000, cmap.ndim))
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        cmap.is_free_batch(Q)
        rates.append(len(Q) / (time.perf_counter() - t))
    print(
        "\nis_free_batch: %.1f M states/s (3 joints, %d states, median of %d)"
        % (statistics.median(rates) / 1e6, len(Q), repeats),
        file=out,
    )
    one = Q[:2000]
    costs = {"list": [], "array": []}
    for _ in range(repeats):  # is_free of one configuration from Python, as a list and as an (n,) array
        for kind, states in (("list", one.tolist()), ("array", list(one))):
            t = time.perf_counter()
            for q in states:
                cmap.is_free(q)
            costs[kind].append((time.perf_counter() - t) / len(states))
    print(
        "is_free of one configuration: %.2f µs (list), %.2f µs ((n,) array), median of %d"
        % (1e6 * statistics.median(costs["list"]), 1e6 * statistics.median(costs["array"]), repeats),
        file=out,
    )


class Budget(NamedTuple):
    """One map column of the planning table: its label and the engine options of its maps
    (None: the auto map's own bin budget, auto.auto_options)."""

    label: str
    options: EngineOptions | None


class MapColumn(NamedTuple):
    """The map planner on one query with one bin budget."""

    cmap: CSpaceMap
    build_s: float
    times: list[float]  # solve s of its successful seeds


class QueryRow(NamedTuple):
    """One row of the planning table: the exact planner's solves and each map column's."""

    exact_times: list[float]  # solve s of the exact planner's successful seeds
    tunnels: int  # of its paths, those colliding between the states its validator checked
    maps: list[MapColumn]  # one per Budget
    map_paths: int  # the map planner's exact solutions
    certified: int  # of them, the certified ones


def print_planning(out, quick) -> None:
    """Planning with the map against the exact planner on every bundled query of at most 4
    joints (the same planner, seeds and range), one row per query, then the totals."""
    from ..engine.auto import budget_text
    from ..engine.options import EngineOptions

    budgets = (
        Budget("auto bins", None),
        Budget("bin budget %g" % TIGHT_BIN_BUDGET, EngineOptions(pairs_per_cell=TIGHT_BIN_BUDGET)),
    )
    seeds = list(range(1, 1 + (3 if quick else SEEDS)))
    print(
        "\nPlanning with %s, seeds %d-%d, the same range in both (8 map cell diagonals); solve time = OMPL's "
        "planner time; time limit 10 s; maps at the auto resolution, with the auto map's bin budget (%s, "
        "else %g) and with --bin-budget %g (finer link bins: a tighter map for a longer build)"
        % (PLANNER, seeds[0], seeds[-1], budget_text(), EngineOptions.pairs_per_cell, TIGHT_BIN_BUDGET),
        file=out,
    )
    print(
        "| robot | scene:query | map | exact: median ms (success), paths colliding between checks | "
        + " | ".join("%s: build s, median ms (success), speed-up" % b.label for b in budgets)
        + " |",
        file=out,
    )
    print("|---|---|---|---|" + "---|" * len(budgets), file=out)
    queries = bundled_queries()
    if quick:
        queries = queries[::4]
    maps = {}
    ratios = {b.label: [] for b in budgets}
    total_tunnels = total_exact = 0
    map_paths = certified = 0  # the map planner's paths, and of them the certified ones
    for f, q in queries:
        chain = query_chain(q)
        row = plan_query(f, q, chain, budgets, seeds, maps)
        e_med = statistics.median(row.exact_times) if row.exact_times else float("nan")
        parts = []
        for b, col in zip(budgets, row.maps):
            m_med = statistics.median(col.times) if col.times else float("nan")
            ratio = e_med / m_med if col.times and row.exact_times and m_med > 0 else float("nan")
            if chain.n == 3:
                ratios[b.label].append(ratio)
            parts.append(
                "%.2f, %.2f (%d/%d), %s"
                % (col.build_s, 1e3 * m_med, len(col.times), len(seeds), "%.0fx" % ratio if np.isfinite(ratio) else "-")
            )
        print(
            "| %s | %s:%s | %s | %.1f (%d/%d), %d | %s |"
            % (
                q.robot.stem,
                f.name,
                q.name,
                "x".join(map(str, row.maps[0].cmap.shape)),
                1e3 * e_med,
                len(row.exact_times),
                len(seeds),
                row.tunnels,
                " | ".join(parts),
            ),
            file=out,
        )
        total_tunnels += row.tunnels
        total_exact += len(row.exact_times)
        map_paths += row.map_paths
        certified += row.certified
    print(
        "exact planner: %d of its %d paths collide between the states its validator checked (re-checked at "
        "%g %% of every joint range); map planner: %d of its %d paths certified"
        % (total_tunnels, total_exact, 100 * DENSE_FRACTION, certified, map_paths),
        file=out,
    )
    for label, values in ratios.items():
        ok = [v for v in values if np.isfinite(v)]
        if ok:
            print(
                "3-joint problems, %s: speed-up >= 20x on %d of %d, median %.0fx"
                % (label, sum(v >= 20 for v in ok), len(values), statistics.median(ok)),
                file=out,
            )


def plan_query(scene_file, q, chain, budgets, seeds, maps) -> QueryRow:
    """Plan query ``q`` for every seed with the map of each budget and with the exact planner
    (the first map's range). ``maps`` caches (map, build s) by query and budget across calls."""
    from ..collision.exact import ExactChecker
    from ..engine.cache import cached_map
    from ..io.scene_files import load_scene
    from ..planning.planner import plan, planner_range

    scene = load_scene(scene_file)
    ex = ExactChecker(chain, scene)
    built = []  # (map, build s) per bin budget
    for b in budgets:
        key = (str(scene_file), str(q.robot), tuple(chain.joint_names), tuple(sorted((q.fixed or {}).items())), b.label)
        if key not in maps:
            t = time.perf_counter()
            cm, _, _ = cached_map(chain, scene, resolution="auto", options=b.options)
            maps[key] = (cm, cm.stats.get("time_s", time.perf_counter() - t))
        built.append(maps[key])
    times = [[] for _ in budgets]
    exact_times, tunnels, map_paths, certified = [], 0, 0, 0
    for seed in seeds:
        for i, (cm, _) in enumerate(built):
            try:
                r = plan(cm, q.start, q.goal, planner=PLANNER, time_limit=10.0, seed=seed, exact=ex)
                if r.status == "exact":
                    times[i].append(r.solve_time_s)
                    map_paths += 1
                    certified += bool(r.certified)
            except Exception as exc:  # an endpoint the map cannot take counts as a failure
                print("  (map: %s)" % exc, file=sys.stderr)
        # the exact planner takes the default map's range (both maps have the same cells)
        run = plan_with_exact(chain, ex, q.start, q.goal, time_limit=10.0, seed=seed, step=planner_range(built[0][0]))
        if run.status == "exact":
            exact_times.append(run.solve_s)
            tunnels += collides_between_checks(chain, ex, run.path)
    columns = [MapColumn(cm, build_s, t) for (cm, build_s), t in zip(built, times)]
    return QueryRow(exact_times, tunnels, columns, map_paths, certified)


def print_interleaved(out, scene_name, n_seeds=40) -> None:
    """The auto map's bin budget against the engine's default, on one scene's 3-joint queries:
    per seed in turn, RRTConnect on the auto map at the default budget, on the auto map at its
    own budget, and with ExactChecker (the range of the auto map in all three). Interleaving per
    seed lets the VM's drifts in speed fall on all three alike. Medians and speed-ups."""
    from ..collision.exact import ExactChecker
    from ..engine.auto import AUTO_BIN_BUDGET
    from ..engine.cache import cached_map
    from ..engine.options import EngineOptions
    from ..io.bundled import resolve
    from ..io.scene_files import load_scene
    from ..planning.planner import plan, planner_range

    scene_file = resolve(scene_name, "scenes").resolve()
    three = [(f, q, chain) for f, q, chain in ((f, q, query_chain(q)) for f, q in bundled_queries(3)) if chain.n == 3]
    queries = [(q, chain) for f, q, chain in three if f.resolve() == scene_file]
    if not queries:
        raise SceneError(
            "--interleaved: %s is not a bundled scene with 3-joint queries (%s)"
            % (scene_name, ", ".join(sorted({f.stem for f, _, _ in three})))
        )
    scene = load_scene(scene_file)
    default = EngineOptions.pairs_per_cell
    print(
        "RRTConnect on %s, seeds 1-%d interleaved: the auto map at the engine's default bin budget (%g) and at "
        "the auto one (%g), and the exact planner; median solve ms, speed-up against the exact planner"
        % (scene_file.name, n_seeds, default, AUTO_BIN_BUDGET[3]),
        file=out,
    )
    print(
        "| query | exact ms | budget %g: ms, speed-up | budget %g (auto): ms, speed-up |"
        % (default, AUTO_BIN_BUDGET[3]),
        file=out,
    )
    print("|---|---|---|---|", file=out)
    for q, chain in queries:
        ex = ExactChecker(chain, scene)
        maps = [
            cached_map(chain, scene, resolution="auto", options=EngineOptions())[0],
            cached_map(chain, scene, resolution="auto")[0],
        ]
        times = [[], [], []]
        for seed in range(1, n_seeds + 1):
            for i, cm in enumerate(maps):
                r = plan(cm, q.start, q.goal, planner=PLANNER, time_limit=10.0, seed=seed, exact=ex)
                times[i].append(r.solve_time_s if r.status == "exact" else float("inf"))
            status, t, _ = plan_with_exact(
                chain, ex, q.start, q.goal, time_limit=10.0, seed=seed, step=planner_range(maps[1])
            )
            times[2].append(t if status == "exact" else float("inf"))
        med = [1e3 * statistics.median(v) for v in times]
        print(
            "| %s | %.1f | %.2f, %.0fx | %.2f, %.0fx |"
            % (q.name, med[2], med[0], med[2] / med[0], med[1], med[2] / med[1]),
            file=out,
        )


_ARENA = r"""
import json, sys
from ompl import base as ob, geometric as og, tools as ot
from cspace_planner.io.bundled import data_dir
from cspace_planner.io.robot import load_robot
from cspace_planner.io.scene_files import load_scene
from cspace_planner.engine.cache import cached_map
from cspace_planner.planning.ompl_adapter import CSpaceMotionValidator, q_to_state, state_space, validity_function
spec = json.loads(sys.argv[1])
chain = load_robot(data_dir("robots") / "paper_arm.urdf")
scene = load_scene(data_dir("scenes") / "paper_case.yaml")
cmap, _, _ = cached_map(chain, scene, resolution="auto")
q = scene.query("around_the_pillar")
space = state_space(cmap)
ss = og.SimpleSetup(space)
si = ss.getSpaceInformation()
ss.setStateValidityChecker(validity_function(si, cmap))
si.setMotionValidator(CSpaceMotionValidator(si, cmap))
ss.setStartAndGoalStates(q_to_state(space, q.start), q_to_state(space, q.goal))
ss.setup()
b = ot.Benchmark(ss, "paper_arm paper_case around_the_pillar (certified map)")
for name in spec["planners"]:
    b.addPlanner(getattr(og, name)(si))
req = ot.Request()
req.maxTime = spec["max_time"]
req.runCount = spec["runs"]
req.displayProgress = False
b.benchmark(req)
b.saveResultsToFile(spec["log"])
ot.readBenchmarkLog(spec["db"], [spec["log"]], False)
"""


def arena_database(db, *, quick=False) -> dict:
    """Run an OMPL benchmark of several planners on one problem (in a child process: ompl's
    Benchmark object leaks at exit) and build the Planner Arena database from its log."""
    db = Path(db).absolute()
    log = db.with_suffix(".log")
    spec = {
        "planners": ["RRTConnect", "RRT", "PRM", "KPIECE1", "BITstar"] if not quick else ["RRTConnect", "RRT"],
        "max_time": 2.0,
        "runs": 10 if not quick else 3,
        "log": str(log),
        "db": str(db),
    }
    if db.exists():
        db.unlink()
    # the child imports this very package (wherever it is), in a temporary folder: ompl's
    # Benchmark writes a console log into the working folder
    env = dict(os.environ)
    here = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = here + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    with tempfile.TemporaryDirectory() as tmp:
        res = subprocess.run(
            [sys.executable, "-c", _ARENA, json.dumps(spec)], capture_output=True, text=True, cwd=tmp, env=env
        )
    if res.returncode != 0:
        raise RuntimeError("the OMPL benchmark run failed: %s" % res.stderr.strip().splitlines()[-1:])
    return {"log": str(log), "summary": "%d planners x %d runs" % (len(spec["planners"]), spec["runs"])}
