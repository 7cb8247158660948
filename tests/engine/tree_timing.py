"""Timing of a level tree's first rows against another commit, in one run (docs/benchmarks.md).

    python tests/engine/tree_timing.py [--baseline REV] [--queries 600] [--repeats 3]

For each case — the bundled six-joint arm with its SRDF in the shelf and the clutter scene, and
the MotionBenchMaker UR5 with its gripper and SRDF in its box scene (tests/data/mbm) — a fresh
auto-resolution tree per repeat answers ``is_free_batch`` of the same seeded uniform queries:
the median wall time, the rows computed, the rows computed under an envelope bit and the free
answers, for this checkout and for the baseline. Each repeat's tree is new but the process's
self-collision tables are shared, so the first repeat also pays for them: the median is the
warm-table figure. The baseline runs in a child process from a temporary git worktree of REV
(its compiled extensions built there), ``--baseline none`` runs this checkout only.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
BASELINE = "325e8c2"  # the rows before envelope bits and the k-d tree cull of obstacle points


def measure(root: Path, queries: int, repeats: int) -> dict:
    """Per case: median seconds, rows, envelope rows, free answers (the package under ``root``)."""
    sys.path.insert(0, str(root))
    sys.path.insert(0, str(ROOT / "tests"))
    import cspace_planner

    assert Path(cspace_planner.__file__).resolve().is_relative_to(root.resolve()), cspace_planner.__file__
    from engine.tree_checks import MBM, collision_only_urdf

    from cspace_planner import build_cspace, load_robot, load_scene

    with tempfile.TemporaryDirectory() as folder:
        ur5 = load_robot(collision_only_urdf(MBM / "ur5.urdf", Path(folder)))
    arm6 = load_robot(ROOT / "robots" / "arm6.urdf")
    cases = {
        "arm6 shelf": (arm6, ROOT / "scenes" / "shelf.yaml", ROOT / "robots" / "arm6.srdf"),
        "arm6 clutter": (arm6, ROOT / "scenes" / "clutter.yaml", ROOT / "robots" / "arm6.srdf"),
        "ur5 box": (ur5, MBM / "box_ur5_scene0001.yaml", MBM / "ur5.srdf"),
    }
    out = {}
    for name, (chain, scene_file, srdf) in cases.items():
        scene = load_scene(scene_file)
        Q = chain.sample(queries, np.random.default_rng(0))
        times = []
        for _ in range(repeats):
            tree = build_cspace(chain, scene, resolution="auto", srdf=srdf)
            t = time.perf_counter()
            free = tree.is_free_batch(Q)
            times.append(time.perf_counter() - t)
        levels = tree.stats["tree"]
        out[name] = {
            "seconds": float(np.median(times)),
            "rows": sum(d["rows"] for d in levels),
            "envelope": sum(d.get("envelope", 0) for d in levels),
            "free": int(free.sum()),
        }
    return out


def baseline(rev: str, queries: int, repeats: int) -> dict:
    """:func:`measure` of commit ``rev`` in a child process, from a temporary worktree."""
    folder = Path(tempfile.mkdtemp(prefix="tree-timing-"))
    tree = folder / "tree"
    try:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(tree), rev], check=True)
        subprocess.run(
            [sys.executable, "setup.py", "build_ext", "--inplace", "-q"], cwd=tree, check=True, capture_output=True
        )
        child = subprocess.run(
            [sys.executable, __file__, "--child", str(tree), "--queries", str(queries), "--repeats", str(repeats)],
            check=True,
            capture_output=True,
            text=True,
        )
        return json.loads(child.stdout.strip().splitlines()[-1])
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], capture_output=True)
        shutil.rmtree(folder, ignore_errors=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=BASELINE, help="a commit, or none")
    parser.add_argument("--queries", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(measure(Path(args.child), args.queries, args.repeats)))
        return 0
    base = baseline(args.baseline, args.queries, args.repeats) if args.baseline != "none" else None
    mine = measure(ROOT, args.queries, args.repeats)
    print(
        "is_free_batch of %d uniform queries on a fresh auto tree (SRDF), median of %d repeats"
        % (args.queries, args.repeats)
    )
    print("| case | code | s | rows | rows under an envelope bit | free |")
    print("|---|---|---|---|---|---|")
    for name, m in mine.items():
        rows = [("baseline %s" % args.baseline, base[name])] if base else []
        for label, r in rows + [("this checkout", m)]:
            print(
                "| %s | %s | %.2f | %d | %d | %d |" % (name, label, r["seconds"], r["rows"], r["envelope"], r["free"])
            )
        if base:
            print("| %s | ratio baseline / this | %.1fx | | | |" % (name, base[name]["seconds"] / m["seconds"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
