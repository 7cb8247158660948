"""Timing of ``plan()`` against the planning code of another commit, in one run (docs/benchmarks.md).

    python tests/planning/plan_timing.py calls [--calls 200] [--baseline REV] [--queries NAME,...] [--no-simplify]
    python tests/planning/plan_timing.py limit [--limits 1,3,10] [--baseline REV]
    python tests/planning/plan_timing.py bubbles [--segments 40] [--baseline REV]

``calls``: warm ``plan()`` on every bundled query of 3 joints (RRTConnect, seeds 0 … calls - 1,
the auto-resolution maps of the cache, no exact checker), the baseline's call and this
checkout's interleaved seed by seed; per query the median wall time per call of each, their
ratio, whether every path is the same, and this checkout's breakdown (medians): the OMPL solve
and simplification (``PlanResult.solve_time_s`` and ``simplify_time_s``), the path conversion
and re-check (every ``path_array`` and ``path_is_certified`` call of ``plan()``, timed in a
separate pass) and the set-up (the rest: checks, formulation, OMPL objects).

``limit``: ``plan()`` with each time limit on arm6's three six-joint shelf queries, each call on a
fresh level tree (auto grid, the SRDF) with the exact checker for attachment; wall time, status
and reason of each, the baseline's and this checkout's.

``bubbles``: ``segment_clear`` (the bubble walk of endpoint attachment) on straight motions of
0.1 rad (normal per joint, seeded) from the start and goal of the bundled MotionBenchMaker UR5
problem (tests/data/mbm, its SRDF), the baseline's and this checkout's on the same segments:
segments certified, exact queries per segment and wall time per segment (medians), and whether
the two certify the same segments.

The baseline is this checkout's ``cspace_planner/planning/planner.py`` and ``attach.py`` as of
commit REV (``git show``), run with everything else of this checkout; ``--baseline none`` runs
this checkout only.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
BASELINE = "e427916"  # the planning code before the whole-call time limit and the kept OMPL set-up


def load_baseline(rev: str):
    """The module ``planner`` of commit ``rev``, inside this checkout's package (its relative imports
    resolve here), with ``attach`` of the same commit."""
    import cspace_planner.planning  # noqa: F401  (the package the modules join)

    def source(path):
        return subprocess.run(
            ["git", "-C", str(ROOT), "show", "%s:%s" % (rev, path)], capture_output=True, text=True, check=True
        ).stdout

    modules = {}
    for name in ("attach", "planner"):
        text = source("cspace_planner/planning/%s.py" % name).replace(
            "from .attach import", "from .baseline_attach import"
        )
        full = "cspace_planner.planning.baseline_%s" % name
        spec = importlib.util.spec_from_loader(full, loader=None)
        module = importlib.util.module_from_spec(spec)
        module.__file__ = "%s:%s" % (rev, name)
        sys.modules[full] = module
        exec(compile(text, module.__file__, "exec"), module.__dict__)
        modules[name] = module
    return modules["planner"]


def three_joint_queries(names=None):
    """``(name, map, start, goal)`` of every bundled query of 3 active joints, its auto map from the cache."""
    from cspace_planner.bench.plan import bundled_queries, query_chain
    from cspace_planner.engine.cache import cached_map
    from cspace_planner.io.scene_files import load_scene

    out = []
    for scene_file, q in bundled_queries(3):
        chain = query_chain(q)
        if chain.n != 3 or (names and q.name not in names):
            continue
        cmap, _, _ = cached_map(chain, load_scene(scene_file), resolution="auto")
        out.append((q.name, cmap, np.array(q.start), np.array(q.goal)))
    return out


def breakdown(pl, cmap, start, goal, calls, simplify=True):
    """Medians (s) of this checkout's ``plan()``: solve, simplify, conversion, set-up, wall."""
    spent = [0.0]

    def timed(fn):
        def run(*args, **kwargs):
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - t

        return run

    original = pl.path_array, pl.path_is_certified
    pl.path_array, pl.path_is_certified = timed(original[0]), timed(original[1])
    rows = []
    try:
        for seed in range(calls):
            spent[0] = 0.0
            t = time.perf_counter()
            r = pl.plan(cmap, start, goal, seed=seed, simplify=simplify)
            wall = time.perf_counter() - t
            rows.append(
                (r.solve_time_s, r.simplify_time_s, spent[0], wall - r.solve_time_s - r.simplify_time_s - spent[0])
            )
    finally:
        pl.path_array, pl.path_is_certified = original
    return [statistics.median(col) for col in zip(*rows)]


def run_calls(args) -> None:
    from cspace_planner.planning import planner as pl

    base = None if args.baseline == "none" else load_baseline(args.baseline)
    names = set(args.queries.split(",")) if args.queries else None
    queries = three_joint_queries(names)
    simplify = not args.no_simplify
    print(
        "plan(simplify=%s) per call, warm map, RRTConnect, seeds 0-%d, medians; baseline %s; this checkout %s"
        % (simplify, args.calls - 1, args.baseline, _head())
    )
    # the last row: the median of each column (of the ratios too, not the ratio of the medians)
    print("| query | baseline ms | this ms | ratio | same paths | set-up ms | solve ms | simplify ms | conversion ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    columns = []
    for name, cmap, start, goal in queries:
        for seed in range(10):  # warm: the map's tables, walkers, components and kept set-ups
            pl.plan(cmap, start, goal, seed=seed, simplify=simplify)
            if base is not None:
                base.plan(cmap, start, goal, seed=seed, simplify=simplify)
        mine, theirs, same = [], [], True
        for seed in range(args.calls):
            if base is not None:
                t = time.perf_counter()
                b = base.plan(cmap, start, goal, seed=seed, simplify=simplify)
                theirs.append(time.perf_counter() - t)
            t = time.perf_counter()
            r = pl.plan(cmap, start, goal, seed=seed, simplify=simplify)
            mine.append(time.perf_counter() - t)
            if base is not None:
                same &= b.status == r.status and np.array_equal(b.path, r.path)
        solve, simp, conv, setup = breakdown(pl, cmap, start, goal, args.calls, simplify)
        m = statistics.median(mine)
        t_base = statistics.median(theirs) if theirs else float("nan")
        columns.append((t_base, m, t_base / m, setup, solve, simp, conv))
        print(
            "| %s | %s | %.3f | %s | %s | %.3f | %.3f | %.3f | %.3f |"
            % (
                name,
                _ms(t_base),
                1e3 * m,
                _ratio(t_base, m),
                "-" if base is None else "yes" if same else "NO",
                *(1e3 * v for v in (setup, solve, simp, conv)),
            )
        )
    med = [statistics.median(c) for c in zip(*columns)]
    print(
        "| median over the %d queries | %s | %.3f | %s | | %.3f | %.3f | %.3f | %.3f |"
        % (len(columns), _ms(med[0]), 1e3 * med[1], _ratio(med[2], 1.0), *(1e3 * v for v in med[3:]))
    )


def _ms(seconds: float) -> str:
    return "-" if seconds != seconds else "%.3f" % (1e3 * seconds)  # NaN: no baseline


def _ratio(base: float, mine: float) -> str:
    return "-" if base != base else "%.2fx" % (base / mine)


def run_limit(args) -> None:
    from cspace_planner import load_robot, load_scene
    from cspace_planner.collision.exact import ExactChecker
    from cspace_planner.engine.build import build_cspace
    from cspace_planner.planning import planner as pl

    versions = [("this checkout", pl)]
    if args.baseline != "none":
        versions.insert(0, ("baseline %s" % args.baseline, load_baseline(args.baseline)))
    scene = load_scene(ROOT / "scenes" / "shelf.yaml")
    chain = load_robot(ROOT / "robots" / "arm6.urdf")
    srdf = ROOT / "robots" / "arm6.srdf"
    exact = ExactChecker(chain, scene, srdf=srdf)
    queries = [q for q in scene.queries if q.joints is None and Path(q.robot).name == "arm6.urdf"]
    print("plan() on a fresh arm6 level tree (auto grid, SRDF, exact= for attachment), RRTConnect, seed 1")
    print("| code | query | time limit s | wall s | overrun s | status: reason |")
    print("|---|---|---|---|---|---|")
    for label, module in versions:
        for q in queries:
            for limit in (float(v) for v in args.limits.split(",")):
                tree = build_cspace(chain, scene, srdf=srdf, resolution="auto")
                t = time.perf_counter()
                try:
                    r = module.plan(tree, q.start, q.goal, seed=1, time_limit=limit, exact=exact)
                    outcome = "%s: %s" % (r.status, r.reason[:90])
                except Exception as exc:  # the baseline's attachment errors
                    outcome = "%s: %s" % (type(exc).__name__, str(exc)[:90])
                wall = time.perf_counter() - t
                print("| %s | %s | %g | %.3f | %+.3f | %s |" % (label, q.name, limit, wall, wall - limit, outcome))


def run_bubbles(args) -> None:
    import tempfile

    sys.path.insert(0, str(ROOT / "tests"))
    from engine.tree_checks import MBM, collision_only_urdf

    from cspace_planner import load_request, load_robot, load_scene
    from cspace_planner.collision.exact import ExactChecker
    from cspace_planner.model.kinematics import joint_levers
    from cspace_planner.planning import attach

    versions = [("this checkout", attach)]
    if args.baseline != "none":
        load_baseline(args.baseline)
        versions.insert(0, ("baseline %s" % args.baseline, sys.modules["cspace_planner.planning.baseline_attach"]))
    with tempfile.TemporaryDirectory() as folder:
        chain = load_robot(collision_only_urdf(MBM / "ur5.urdf", Path(folder)))
    request = load_request(MBM / "box_ur5_request0001.yaml")
    goal_of = {g.name: g.position for g in request.goal}
    start = np.array([request.start[n] for n in chain.joint_names])
    goal = np.array([goal_of[n] for n in chain.joint_names])
    exact = ExactChecker(chain, load_scene(MBM / "box_ur5_scene0001.yaml"), srdf=MBM / "ur5.srdf")
    levers = joint_levers(chain)
    rng = np.random.default_rng(1)
    segments = [
        (q0, q0 + rng.normal(scale=0.1, size=chain.n)) for q0 in (start, goal) for _ in range(args.segments // 2)
    ]
    counted = {"distance": exact.distance, "body_gaps": exact.body_gaps}
    calls = [0]
    for name, fn in counted.items():
        setattr(exact, name, lambda *a, _fn=fn, **k: calls.__setitem__(0, calls[0] + 1) or _fn(*a, **k))
    print("segment_clear on %d segments of 0.1 rad from the MBM box_ur5 problem 0001's start and goal" % len(segments))
    print("| code | certified | exact queries per segment (median) | ms per segment (median) |")
    print("|---|---|---|---|")
    verdicts, times = {}, {}
    for label, module in versions:
        out, queries, wall = [], [], []
        for q0, q1 in segments:
            calls[0] = 0
            t = time.perf_counter()
            out.append(module.segment_clear(exact, levers, q0, q1))
            wall.append(time.perf_counter() - t)
            queries.append(calls[0])
        verdicts[label], times[label] = out, statistics.median(wall)
        print(
            "| %s | %d/%d | %d | %.1f |" % (label, sum(out), len(out), statistics.median(queries), 1e3 * times[label])
        )
    if len(versions) == 2:
        (a, va), (b, vb) = verdicts.items()
        print(
            "same segments certified: %s; median time ratio baseline / this checkout: %.1fx"
            % (va == vb, times[a] / times[b])
        )


def _head() -> str:
    out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", str(ROOT), "diff", "--quiet", "--", "cspace_planner/planning"]).returncode
    return out.stdout.strip() + (" (planning/ modified)" if dirty else "")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    calls = sub.add_parser("calls", help="warm plan() per call on the bundled 3-joint queries")
    calls.add_argument("--calls", type=int, default=200)
    calls.add_argument("--baseline", default=BASELINE, help="a commit, or none")
    calls.add_argument("--queries", default="", help="query names, comma-separated (default: all)")
    calls.add_argument("--no-simplify", action="store_true", help="plan(simplify=False)")
    limit = sub.add_parser("limit", help="plan()'s time limit on fresh arm6 level trees")
    limit.add_argument("--limits", default="1,3,10")
    limit.add_argument("--baseline", default=BASELINE, help="a commit, or none")
    bubbles = sub.add_parser("bubbles", help="segment_clear on MBM UR5 segments")
    bubbles.add_argument("--segments", type=int, default=40)
    bubbles.add_argument("--baseline", default="06c2848", help="a commit, or none (default: one global bubble)")
    args = parser.parse_args(argv)
    {"calls": run_calls, "limit": run_limit, "bubbles": run_bubbles}[args.what](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
