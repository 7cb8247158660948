"""Benchmarks behind ``cspace-plan bench exact|build|plan|mbm``: runnable, printing ratios
against a baseline measured in the same run (medians of repeats).

- exact: the cost of one ExactChecker check on every bundled robot × scene — the
  baseline the other figures are divided by;
- build: map build time and peak memory (each build in a fresh process) for the
  paper arm at 64³, 128³, 256³ and a 4-joint case at 64⁴, against the brute-force
  alternative (ExactChecker at every cell centre, timed on a sample, extrapolated);
- plan: validity-check cost through ``si.isValid``, batch lookup throughput, and
  planning with the map versus ExactChecker on every bundled query (:mod:`.plan`);
- mbm: the MotionBenchMaker problems of a folder, exact, cold, warm and VAMP (:mod:`.mbm`).
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from typing import NamedTuple

import numpy as np

from ..io.bundled import data_dir


class ExactCase(NamedTuple):
    """A row of the exact baseline: a bundled robot and scene."""

    label: str
    robot: str  # file name among the bundled robots
    kwargs: dict  # load_robot keyword arguments
    scene: str  # file name among the bundled scenes


class BuildCase(NamedTuple):
    """A row of the build table: a bundled robot and scene at a resolution."""

    label: str
    robot: str
    joints: list[str] | None  # the active joints (None: load_robot's default)
    scene: str
    resolution: tuple[int, ...]


PAIRS = [
    ExactCase("planar_2r", "planar_2r.urdf", {}, "planar_maze.yaml"),
    ExactCase("planar_3r", "planar_3r.urdf", {}, "planar_maze.yaml"),
    ExactCase("paper_arm", "paper_arm.urdf", {}, "paper_case.yaml"),
    ExactCase("paper_arm", "paper_arm.urdf", {}, "clutter.yaml"),
    ExactCase("arm6 (3 joints)", "arm6.urdf", {"joints": ["joint_1", "joint_2", "joint_3"]}, "shelf.yaml"),
    ExactCase("arm6 (6 joints)", "arm6.urdf", {}, "shelf.yaml"),
    ExactCase("scara", "scara.urdf", {}, "scara_bins.yaml"),
]

BUILDS = [
    BuildCase("paper_arm x paper_case", "paper_arm.urdf", None, "paper_case.yaml", (64, 64, 64)),
    BuildCase("paper_arm x paper_case", "paper_arm.urdf", None, "paper_case.yaml", (128, 128, 128)),
    BuildCase("paper_arm x paper_case", "paper_arm.urdf", None, "paper_case.yaml", (256, 256, 256)),
    BuildCase("scara x scara_bins", "scara.urdf", None, "scara_bins.yaml", (64, 64, 64, 64)),
]


def load(robot, kwargs, scene):
    """The chain and scene of a bundled robot file (with load_robot's ``kwargs``) and scene file."""
    from ..io.robot import load_robot
    from ..io.scene_files import load_scene

    return load_robot(data_dir("robots") / robot, **kwargs), load_scene(data_dir("scenes") / scene)


def median(values) -> float:
    return float(statistics.median(values))


# -- exact ------------------------------------------------------------------------


def exact_costs(repeats: int = 3, n: int = 2000) -> list[dict]:
    """µs per ExactChecker.in_collision on every bundled robot × scene."""
    from .exact import bench_exact

    rows = []
    for label, robot, kwargs, scene in PAIRS:
        chain, sc = load(robot, kwargs, scene)
        r = bench_exact(chain, sc, n=n, repeats=repeats, seed=0)
        rows.append({"robot": label, "scene": scene, "joints": chain.n, **r})
    return rows


def print_exact(out, repeats, quick) -> None:
    rows = exact_costs(repeats=repeats, n=500 if quick else 2000)
    print("ExactChecker cost per check (python-fcl, chain's own primitives; median of %d repeats)" % repeats, file=out)
    print("| robot | scene | joints | single check µs | batch µs/config |", file=out)
    print("|---|---|---|---|---|", file=out)
    for r in rows:
        print(
            "| %s | %s | %d | %.1f | %.1f |" % (r["robot"], r["scene"], r["joints"], r["single_us"], r["batch_us"]),
            file=out,
        )


# -- build ------------------------------------------------------------------------

_CHILD = r"""
import json, resource, sys, time
from cspace_planner.bench.suite import load
from cspace_planner.engine.build import build_cspace
spec = json.loads(sys.argv[1])
chain, scene = load(spec["robot"], spec["kwargs"], spec["scene"])
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
cmap = build_cspace(chain, scene, resolution=spec["resolution"]) if spec["build"] else None
dt = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"time_s": dt, "peak_kib": peak, "base_kib": base,
                  "free": cmap.free_fraction if cmap is not None else None}))
"""


def build_in_child(robot, kwargs, scene, resolution, *, build=True) -> dict:
    """Build one map in a fresh interpreter: wall time and peak resident memory."""
    spec = json.dumps(
        {"robot": robot, "kwargs": kwargs, "scene": scene, "resolution": list(resolution), "build": build}
    )
    res = subprocess.run([sys.executable, "-c", _CHILD, spec], capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def brute_force_per_cell(chain, scene, resolution, *, samples=3000, repeats=3, seed=0) -> float:
    """Seconds per cell of the per-cell alternative: ExactChecker at the cell centre."""
    from ..collision.exact import ExactChecker

    exact = ExactChecker(chain, scene)
    rng = np.random.default_rng(seed)
    res = np.asarray(resolution)
    cells = rng.integers(0, res, size=(samples, chain.n))
    q = chain.lower + (cells + 0.5) * (chain.upper - chain.lower) / res
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        exact.in_collision_batch(q)
        times.append((time.perf_counter() - t) / samples)
    return median(times)


def print_build(out, repeats, quick) -> None:
    builds = BUILDS[:2] if quick else BUILDS
    print("Map build (each in a fresh process; median of %d; peak = resident set of that process)" % repeats, file=out)
    print("| case | grid | build s | peak MiB | free % | per-cell exact s (extrapolated) | speed-up |", file=out)
    print("|---|---|---|---|---|---|---|", file=out)
    first = BUILDS[0]
    baseline = build_in_child(first.robot, {}, first.scene, first.resolution, build=False)
    for label, robot, joints, scene, res in builds:
        kwargs = {"joints": joints} if joints else {}
        reps = repeats if np.prod(res) <= 128**3 else 1
        runs = [build_in_child(robot, kwargs, scene, res) for _ in range(reps)]
        t = median([r["time_s"] for r in runs])
        peak = max(r["peak_kib"] for r in runs) / 1024.0
        chain, sc = load(robot, kwargs, scene)
        per_cell = brute_force_per_cell(chain, sc, res, samples=1000 if quick else 3000, repeats=repeats)
        brute = per_cell * float(np.prod(res))
        print(
            "| %s | %s | %.2f | %.0f | %.1f | %.1f | %.0fx |"
            % (label, "x".join(map(str, res)), t, peak, 100 * runs[0]["free"], brute, brute / t),
            file=out,
        )
    print(
        "(a fresh process that only imports and loads the inputs peaks at %.0f MiB)" % (baseline["peak_kib"] / 1024.0),
        file=out,
    )


def run(args, out) -> int:
    """Run the benchmark ``cspace-plan bench`` names in ``args``, printing its tables on ``out``."""
    repeats = int(args.repeats)  # >= 1: the command line refuses less
    if args.what == "mbm":
        from .mbm import print_mbm

        return print_mbm(
            out,
            args.dir,
            problems=int(args.problems),
            queries_per_scene=int(args.queries_per_scene),
            time_limit=float(args.time_limit),
            urdf=args.robot,
            srdf=args.srdf,
            json_path=args.json,
        )
    if args.what == "exact":
        print_exact(out, repeats, args.quick)
    elif args.what == "build":
        print_build(out, repeats, args.quick)
    elif getattr(args, "interleaved", None):
        from .plan import print_interleaved

        print_interleaved(out, args.interleaved, int(args.seeds))
    else:
        from .plan import print_plan

        print_plan(out, repeats, args.quick, args.arena)
    return 0
