"""``cspace-plan bench mbm DIR``: the MotionBenchMaker problems (MoveIt PlanningScene +
MotionPlanRequest pairs, ``sceneNNNN.yaml`` / ``requestNNNN.yaml`` in one folder per family),
planned four ways in one run with the same planner (RRTConnect), seeds and time limit:

1. exact: OMPL with ExactChecker (python-fcl on the robot's meshes, SRDF and the scene's
   allowed-collision pairs) and OMPL's discrete motion validation (:func:`.plan.plan_with_exact`);
2. cold: this product from nothing for the scene — scene loaded, level tree built (its dense
   levels eagerly), lazy rows and planning, all in the time (the robot's URDF is loaded first,
   outside it, as it is the same for every scene). The robot's self-collision tables do not
   depend on the scene (``engine.selftable``): as the map cache keeps them for a user, one
   folder of the run keeps them, so a robot's first problem computes the rows it needs and
   the later problems reuse them (the tables start empty in every run);
3. warm: further queries in the same scene on the tree the cold query grew (start/goal pairs
   from the family's other requests that are valid in this scene for the exact checker, else
   seeded random valid pairs);
4. VAMP (``import vamp``, not a dependency) on the same queries with its own sphere model.

The product side of a scene runs in a child process that the parent kills when one ``plan()``
overruns the time limit by far (KILL_FACTOR, KILL_SLACK_S): a plan that returns late is a
failure at its time; a killed one is a failure at the time it was killed, and the scene's
later warm queries are not run (failures too, counted apart). Every path is re-checked densely
with the exact checker (:func:`.plan.collides_between_checks`). A problem whose start or goal
is invalid for the exact checker is skipped, not failed.
"""

from __future__ import annotations

import json
import math
import os
import re
import selectors
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import CSpaceError, PlanningError

PLANNER = "RRTConnect"
KILL_FACTOR = 6.0  # the child is killed when one plan() runs past KILL_FACTOR x the time limit ...
KILL_SLACK_S = 30.0  # ... plus this
BUILD_CAP_S = 900.0  # and when loading the scene and building its tree takes longer than this
CHECK_CAP_S = 600.0  # the dense re-check of one path (untimed)
RANDOM_TRIES = 20_000  # uniform samples drawn for random valid warm endpoints
METHODS = ("exact", "cold", "warm", "vamp")
_SCENE = re.compile(r"^scene(\d+)\.ya?ml$")


class Problem(NamedTuple):
    """One MotionBenchMaker problem: its family, its number and its two files."""

    family: str
    index: int
    scene: Path
    request: Path


class Robot(NamedTuple):
    """The robot files of a family: its URDF and its SRDF (None when there is none)."""

    urdf: Path
    srdf: Path | None


@dataclass
class Run:
    """One query planned by one method.

    method : "exact", "cold", "warm" or "vamp"; status : "exact" (solved), "failed",
    "overrun" (plan() returned after the time limit), "killed" (still running at the kill
    time), "not run" (the scene's child was killed before) or "error" (the product refused it;
    ``reason`` says why); time_ms : the method's time (cold: scene + tree + plan; VAMP: its
    planning + simplification); colliding : the path collides on the dense re-check (None: no path).
    """

    family: str
    problem: int
    query: int  # 0: the problem's own request; 1..M: the warm queries
    method: str
    status: str
    time_ms: float
    colliding: bool | None = None
    reason: str = ""
    tree: dict = field(default_factory=dict)  # cold/warm: memory, nodes, rows, hits, misses after it


# -- the problems and their robot ------------------------------------------------------


def find_families(folder: Path) -> dict[str, list[Problem]]:
    """``{family: problems by number}`` of ``folder``: one family folder (``sceneNNNN.yaml`` with
    ``requestNNNN.yaml`` beside) or a folder of family folders. PlanningError when none is found."""
    folder = Path(folder)

    def problems(d: Path) -> list[Problem]:
        out = []
        for f in sorted(d.iterdir()):
            m = _SCENE.match(f.name)
            if m and f.is_file():
                requests = [d / ("request%s%s" % (m.group(1), ext)) for ext in (".yaml", ".yml")]
                request = next((r for r in requests if r.is_file()), None)
                if request is not None:
                    out.append(Problem(d.name, int(m.group(1)), f, request))
        return sorted(out, key=lambda p: p.index)

    if not folder.is_dir():
        raise PlanningError("%s: not a folder" % folder)
    own = problems(folder)
    if own:
        return {folder.name: own}
    found = {d.name: problems(d) for d in sorted(folder.iterdir()) if d.is_dir()}
    found = {k: v for k, v in found.items() if v}
    if not found:
        raise PlanningError(
            "%s: no MotionBenchMaker problems (sceneNNNN.yaml with requestNNNN.yaml) in it or in its subfolders"
            % folder
        )
    return found


def robot_name(family: str) -> str:
    """The robot a family is for: its name's last ``_`` part (``box_ur5`` → ``ur5``)."""
    return family.rsplit("_", 1)[-1]


def find_robot(family_dir: Path, name: str) -> Robot | None:
    """The URDF ``NAME/NAME.urdf`` or ``NAME.urdf`` in ``family_dir`` or the nearest folder above
    it that has one (MotionBenchMaker's layout: ``problems/box_ur5/`` beside ``ur5/ur5.urdf``),
    with the SRDF ``NAME.srdf`` beside it; None when no folder up to the root has one."""
    for d in (family_dir, *family_dir.resolve().parents):
        for urdf in (d / name / ("%s.urdf" % name), d / ("%s.urdf" % name)):
            if urdf.is_file():
                srdf = urdf.with_suffix(".srdf")
                return Robot(urdf, srdf if srdf.is_file() else None)
    return None


def robot_of(family: str, problems: list[Problem], urdf=None, srdf=None) -> Robot:
    """The robot of a family: ``urdf``/``srdf`` when given, else :func:`find_robot` of its name."""
    if urdf is not None:
        return Robot(Path(urdf), Path(srdf) if srdf is not None else None)
    name = robot_name(family)
    found = find_robot(problems[0].scene.parent, name)
    if found is None:
        raise PlanningError(
            "%s: no robot '%s' found (%s/%s.urdf or %s.urdf in %s or a folder above it); give --robot URDF --srdf SRDF"
            % (family, name, name, name, name, problems[0].scene.parent)
        )
    return Robot(found.urdf, Path(srdf) if srdf is not None else found.srdf)


class Setup(NamedTuple):
    """A problem resolved against its robot (``io.moveit.bind_request``)."""

    joints: tuple[str, ...]
    fixed: dict
    start: np.ndarray  # (n,) joint values
    goal: np.ndarray  # (n,) joint values
    allowed: list  # the PlanningScene's allowed-collision pairs of two robot links


def problem_setup(problem: Problem, robot: Robot) -> Setup:
    """The request's group, locked joints, start and goal (its start state, then the
    PlanningScene's ``robot_state``), and the scene's allowed pairs between robot links — as
    ``cspace-plan plan --request`` reads them."""
    from ..io.moveit import bind_request, load_request, read_scene_robot
    from ..io.urdf import read_urdf

    scene_robot = read_scene_robot(problem.scene)
    s = bind_request(load_request(problem.request), robot.urdf, srdf=robot.srdf, robot_state=scene_robot.state)
    allowed = scene_robot.link_pairs(read_urdf(robot.urdf).links)
    return Setup(tuple(s.joints), dict(s.fixed), np.asarray(s.start, float), np.asarray(s.goal, float), allowed)


def endpoint_problem(chain, exact, q) -> str | None:
    """Why ``q`` is not a valid endpoint for the exact checker (outside the limits, colliding), or None."""
    q = np.asarray(q, float)
    inside = chain.wrap | ((q >= chain.lower) & (q <= chain.upper))
    if not np.all(inside):
        return "outside the joint limits (%s)" % ", ".join(np.asarray(chain.joint_names)[~inside])
    if exact.in_collision(q):
        return "in collision (%s)" % ", ".join("-".join(p) for p in exact.colliding_pairs(q)[:3])
    return None


def warm_queries(chain, exact, setup: Setup, others: list, m: int, seed: int) -> list:
    """``m`` (start, goal) pairs for the warm runs: the other requests' start and goal (``others``:
    Setups of the family's other problems, in order) where they lock the same joints at the same
    values and both are valid for ``exact`` in this scene, then seeded uniform valid pairs."""
    out = []
    for o in others:
        if len(out) >= m:
            break
        same = o.joints == setup.joints and o.fixed == setup.fixed
        if same and endpoint_problem(chain, exact, o.start) is None and endpoint_problem(chain, exact, o.goal) is None:
            out.append((o.start, o.goal))
    rng = np.random.default_rng(seed)
    tries = 0
    while len(out) < m and tries < RANDOM_TRIES:
        Q = chain.sample(200, rng)
        tries += len(Q)
        free = Q[~exact.in_collision_batch(Q)]
        for a, b in zip(free[0::2], free[1::2]):
            if len(out) < m:
                out.append((a, b))
    return out


# -- the exact planner and VAMP ----------------------------------------------------------


def run_exact(chain, exact, start, goal, time_limit, seed) -> tuple[str, float, bool | None, str]:
    """(status, solve ms, colliding on the dense re-check, reason) of the exact planner."""
    from .plan import collides_between_checks, plan_with_exact

    r = plan_with_exact(chain, exact, start, goal, planner=PLANNER, time_limit=time_limit, seed=seed)
    if r.status != "exact":
        return "failed", 1e3 * r.solve_s, None, "no exact solution within %g s" % time_limit
    return "exact", 1e3 * r.solve_s, bool(collides_between_checks(chain, exact, r.path)), ""


def vamp_module():
    """The ``vamp`` package, or None when it is not installed (it is no dependency)."""
    try:
        import vamp
    except ImportError:
        return None
    return vamp


def vamp_environment(vamp, scene, family: str):
    """A VAMP Environment of the scene's obstacles: boxes as cuboids, spheres as spheres,
    cylinders as capsules — in MotionBenchMaker's ``box`` family as cuboids around them (the
    conversion VAMP's own MotionBenchMaker scripts make, so that a top-down grasp of the
    can is not blocked by the capsule's caps). Meshes and cones are not converted (None)."""
    from scipy.spatial.transform import Rotation

    from ..model.geometry import ShapeKind

    env = vamp.Environment()
    for ob in scene.obstacles:
        p = ob.pose[:3, 3].tolist()
        e = Rotation.from_matrix(ob.pose[:3, :3]).as_euler("xyz").tolist()  # static x, y, z
        s = ob.shape
        if s.kind is ShapeKind.BOX:
            env.add_cuboid(vamp.Cuboid(p, e, [v / 2 for v in s.size]))
        elif s.kind is ShapeKind.SPHERE:
            env.add_sphere(vamp.Sphere(p, s.radius))
        elif s.kind is ShapeKind.CYLINDER and family.split("_")[0] == "box":
            env.add_cuboid(vamp.Cuboid(p, e, [s.radius, s.radius, s.length / 2]))
        elif s.kind is ShapeKind.CYLINDER:
            env.add_capsule(vamp.Cylinder(p, e, s.radius, s.length))
        else:
            return None
    return env


def run_vamp(vamp, name, env, chain, exact, start, goal) -> tuple[str, float, bool | None, str]:
    """(status, planning + simplification ms as VAMP times them, colliding on the exact dense
    re-check, reason) of VAMP's RRTConnect (``rrtc``) with its default settings."""
    from .plan import collides_between_checks

    module, planner, settings, simplify = vamp.configure_robot_and_planner_with_kwargs(name, "rrtc")
    order = [list(chain.joint_names).index(j) for j in module.joint_names()]
    if sorted(order) != list(range(chain.n)):
        return "error", math.nan, None, "VAMP's %s has joints %s" % (name, module.joint_names())
    s, g = [float(v) for v in start[order]], [float(v) for v in goal[order]]
    if not (module.validate(s, env) and module.validate(g, env)):
        return "failed", math.nan, None, "start or goal invalid for VAMP's spheres"
    rng = module.halton()
    res = planner(s, g, env, settings, rng)
    if not res.solved:
        return "failed", res.nanoseconds / 1e6, None, "not solved"
    simp = module.simplify(res.path, env, simplify, rng)
    path = np.asarray(simp.path.numpy(), float)[:, np.argsort(order)]
    return "exact", (res.nanoseconds + simp.nanoseconds) / 1e6, bool(collides_between_checks(chain, exact, path)), ""


# -- the product, in a child process --------------------------------------------------------


def child_main() -> None:
    """The product's side of one scene (run by :func:`run_product` in a child process): reads
    its spec (JSON) on stdin and writes one JSON line per event on the standard output it was
    given; everything else the libraries print goes to stderr."""
    events = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)  # OMPL's and the libraries' console output stays off the event stream
    spec = json.loads(sys.stdin.read())

    def emit(**kw):
        events.write(json.dumps(kw) + "\n")
        events.flush()

    from ..collision.exact import ExactChecker
    from ..engine.build import build_cspace
    from ..engine.selftable import save_tables
    from ..io.robot import load_robot
    from ..io.scene_files import load_scene
    from ..planning.planner import plan
    from .plan import collides_between_checks

    chain = load_robot(spec["urdf"], joints=spec["joints"], fixed=spec["fixed"])
    emit(event="ready")
    t0 = time.perf_counter()
    scene = load_scene(spec["scene"])
    pairs = [tuple(p) for p in spec["allowed"]]
    exact = ExactChecker(chain, scene, srdf=spec["srdf"], allowed_pairs=pairs)
    tree = build_cspace(
        chain, scene, resolution="auto", srdf=spec["srdf"], allowed_pairs=pairs, table_cache=spec["tables"]
    )
    build_s = time.perf_counter() - t0
    emit(event="built", build_s=build_s, shape=list(tree.shape), dense_free=float(tree.dense_free.mean()))
    for i, (start, goal) in enumerate(spec["queries"]):
        emit(event="start", query=i)
        t = time.perf_counter()
        colliding = None
        try:
            r = plan(tree, start, goal, planner=PLANNER, time_limit=spec["time_limit"], seed=spec["seed"], exact=exact)
            status, reason = r.status, r.reason or ""
            path = r.path
        except CSpaceError as exc:
            status, reason, path = "error", str(exc), None
        dt = time.perf_counter() - t
        if status == "exact" and dt > spec["time_limit"]:
            status, reason = "overrun", "plan() returned after %.1f s (limit %g s)" % (dt, spec["time_limit"])
        if status not in ("exact", "overrun", "error"):
            status = "failed"
        total = dt + (build_s if i == 0 else 0.0)
        emit(event="done", query=i, status=status, time_s=total, reason=reason, tree=tree_counts(tree))
        save_tables()  # for the later scenes of this robot, after the timed part
        if status == "exact":  # the dense re-check, after the timed part
            colliding = bool(collides_between_checks(chain, exact, path))
        emit(event="checked", query=i, colliding=colliding)


def tree_counts(tree) -> dict:
    """Memory, rows kept and, over the deeper levels, rows computed and row lookups answered
    from stored rows (hits) or computed (misses)."""
    levels = tree.stats["tree"]
    return {
        "memory": int(tree.memory),
        "kept": int(tree.row_count()),
        "rows": int(sum(d["rows"] for d in levels)),
        "hits": int(sum(d["hits"] for d in levels)),
        "misses": int(sum(d["misses"] for d in levels)),
    }


class _Lines:
    """JSON lines from a pipe, each awaited until a deadline."""

    def __init__(self, stream):
        self.fd = stream.fileno()
        self.sel = selectors.DefaultSelector()
        self.sel.register(self.fd, selectors.EVENT_READ)
        self.buf = b""

    def next(self, deadline: float) -> dict | None:
        """The next event, or None at the deadline or the end of the stream."""
        while b"\n" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0 or not self.sel.select(left):
                return None
            chunk = os.read(self.fd, 65536)
            if not chunk:
                return None
            self.buf += chunk
        line, self.buf = self.buf.split(b"\n", 1)
        return json.loads(line)


def run_product(
    problem: Problem, robot: Robot, setup: Setup, queries: list, time_limit: float, seed: int, tables: str
) -> list:
    """The cold and warm runs of one scene (``queries[0]`` the problem's own), in a child process
    killed when a plan() overruns the time limit by far (KILL_FACTOR, KILL_SLACK_S); ``tables``:
    the folder of the robot's self-collision tables, shared by the run's scenes."""
    spec = {
        "tables": tables,
        "urdf": str(robot.urdf),
        "srdf": None if robot.srdf is None else str(robot.srdf),
        "joints": list(setup.joints),
        "fixed": setup.fixed,
        "scene": str(problem.scene),
        "allowed": [list(p) for p in setup.allowed],
        "queries": [[a.tolist(), b.tolist()] for a, b in queries],
        "time_limit": time_limit,
        "seed": seed,
    }
    env = dict(os.environ)
    here = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = here + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    code = "from cspace_planner.bench.mbm import child_main; child_main()"
    runs, kill_after = [], KILL_FACTOR * time_limit + KILL_SLACK_S

    def run(i, status, time_ms, reason="", colliding=None, tree=None):
        method = "cold" if i == 0 else "warm"
        runs.append(Run(problem.family, problem.index, i, method, status, time_ms, colliding, reason, tree or {}))

    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(
            [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, env=env
        )
        try:
            proc.stdin.write(json.dumps(spec).encode())
            proc.stdin.close()
            lines = _Lines(proc.stdout)
            ev = lines.next(time.monotonic() + BUILD_CAP_S)
            t_build = time.monotonic()
            ev = lines.next(t_build + BUILD_CAP_S) if ev is not None else None
            build_s = ev["build_s"] if ev is not None else time.monotonic() - t_build
            i = 0
            while ev is not None and i < len(queries):
                ev = lines.next(time.monotonic() + 60.0)  # "start"
                if ev is None:
                    break
                t_start = time.monotonic()
                ev = lines.next(t_start + kill_after)
                if ev is None:
                    waited = time.monotonic() - t_start + (build_s if i == 0 else 0.0)
                    why = "still running %.0f s after plan() began: killed" % kill_after
                    run(i, "killed", 1e3 * waited, why + (" (tree built in %.1f s)" % build_s if i == 0 else ""))
                    i += 1
                    break
                done = ev
                ev = lines.next(time.monotonic() + CHECK_CAP_S)  # "checked"
                colliding = ev["colliding"] if ev is not None else None
                run(i, done["status"], 1e3 * done["time_s"], done["reason"], colliding, done["tree"])
                i += 1
            if i == 0 and not runs:
                err.seek(0)
                tail = err.read().decode(errors="replace").strip().splitlines()[-1:]
                why = (
                    "the scene's tree was not built within %.0f s" % BUILD_CAP_S
                    if proc.poll() is None
                    else ("the child failed: %s" % (tail[0] if tail else "exit %s" % proc.returncode))
                )
                run(0, "killed", 1e3 * build_s, why)
                i = 1
            for j in range(i, len(queries)):
                run(j, "not run", math.nan, "the scene's child was killed before")
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            proc.stdout.close()
    return runs


# -- the whole benchmark --------------------------------------------------------------------


def bench_mbm(folder, *, problems=3, queries_per_scene=3, time_limit=10.0, urdf=None, srdf=None, log=None) -> dict:
    """Run the benchmark on the families in ``folder`` (:func:`find_families`): per family, its
    first ``problems`` problems, each planned exact, cold, warm (``queries_per_scene`` more
    queries) and by VAMP. Returns ``{"runs": [Run...], "skipped": [(family, problem, why)],
    "families": {family: robot}, "vamp": bool, "built": {(family, problem): build info}}``.
    ``log``: a stream for one line per problem (progress), or None."""
    vamp = vamp_module()
    families = find_families(Path(folder))
    out = {"runs": [], "skipped": [], "families": {}, "vamp": vamp is not None, "time_limit": time_limit}
    with tempfile.TemporaryDirectory(prefix="cspace-bench-tables-") as tables:
        for family, probs in families.items():
            _bench_family(out, family, probs, tables, vamp, problems, queries_per_scene, time_limit, urdf, srdf, log)
    return out


def _bench_family(out, family, probs, tables, vamp, problems, queries_per_scene, time_limit, urdf, srdf, log):
    """One family's problems into ``out`` (see :func:`bench_mbm`)."""
    from ..collision.exact import ExactChecker
    from ..io.robot import load_robot
    from ..io.scene_files import load_scene

    robot = robot_of(family, probs, urdf, srdf)
    out["families"][family] = {"urdf": str(robot.urdf), "srdf": str(robot.srdf) if robot.srdf else None}
    setups = {p.index: problem_setup(p, robot) for p in probs}
    chains = {}
    for p in probs[:problems]:
        s = setups[p.index]
        key = (s.joints, tuple(sorted(s.fixed.items())))
        if key not in chains:
            chains[key] = load_robot(robot.urdf, joints=list(s.joints), fixed=s.fixed)
        chain = chains[key]
        scene = load_scene(p.scene)
        exact = ExactChecker(chain, scene, srdf=robot.srdf, allowed_pairs=s.allowed)
        bad = [(w, endpoint_problem(chain, exact, q)) for w, q in (("start", s.start), ("goal", s.goal))]
        bad = ["%s %s" % (w, why) for w, why in bad if why]
        if bad:
            out["skipped"].append((family, p.index, "; ".join(bad)))
            if log is not None:
                print("%s %04d: skipped (%s)" % (family, p.index, "; ".join(bad)), file=log, flush=True)
            continue
        others = [setups[q.index] for q in probs if q.index != p.index]
        queries = [(s.start, s.goal)] + warm_queries(chain, exact, s, others, queries_per_scene, seed=p.index)
        seed = p.index
        runs = []
        for i, (a, b) in enumerate(queries):
            status, ms, col, why = run_exact(chain, exact, a, b, time_limit, seed)
            runs.append(Run(family, p.index, i, "exact", status, ms, col, why))
        if vamp is not None:
            env = vamp_environment(vamp, scene, family)
            name = robot_name(family)
            for i, (a, b) in enumerate(queries):
                if env is None or name not in vamp.robots:
                    runs.append(Run(family, p.index, i, "vamp", "error", math.nan, None, "no VAMP model"))
                    continue
                status, ms, col, why = run_vamp(vamp, name, env, chain, exact, a, b)
                runs.append(Run(family, p.index, i, "vamp", status, ms, col, why))
        runs += run_product(p, robot, s, queries, time_limit, seed, tables)
        out["runs"] += runs
        if log is not None:
            print("%s %04d: %s" % (family, p.index, progress_text(runs)), file=log, flush=True)


def progress_text(runs) -> str:
    parts = []
    for m in METHODS:
        mine = [r for r in runs if r.method == m]
        if mine:
            ok = [r for r in mine if r.status == "exact"]
            parts.append("%s %d/%d" % (m, len(ok), len(mine)))
            bad = [r for r in mine if r.status != "exact"]
            if bad and m in ("cold", "warm"):
                parts[-1] += " (%s: %s)" % (bad[0].status, _short(bad[0].reason))
    return ", ".join(parts)


def _short(text: str, n: int = 120) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 3] + "..."


# -- the table ---------------------------------------------------------------------------


def _median(values) -> float:
    return float(statistics.median(values)) if values else math.nan


def _ms(v: float) -> str:
    return "-" if not np.isfinite(v) else ("%.3g" % v if v < 10 else "%.0f" % v)


def print_mbm(out, folder, *, problems, queries_per_scene, time_limit, urdf=None, srdf=None, json_path=None) -> int:
    """Run :func:`bench_mbm` and print its table (and write its runs as JSON to ``json_path``)."""
    print(
        "MotionBenchMaker: %s; %d problem(s) per family, %d warm queries per scene, %s, time limit %g s per query, "
        "seed = the problem's number" % (folder, problems, queries_per_scene, PLANNER, time_limit),
        file=out,
    )
    print(
        "exact: OMPL + ExactChecker (python-fcl on the meshes, SRDF + the scene's ACM), OMPL's default range, "
        "discrete motion checks every 0.5 % of the space extent; cold: scene + tree build + lazy rows + plan() "
        "(the robot's self-collision tables, which no scene changes, start empty and are shared by the run's "
        "later scenes, as the map cache shares them); "
        "warm: plan() on the grown tree; VAMP: planning + simplification as VAMP times them",
        file=out,
    )
    out.flush()
    res = bench_mbm(
        folder,
        problems=problems,
        queries_per_scene=queries_per_scene,
        time_limit=time_limit,
        urdf=urdf,
        srdf=srdf,
        log=sys.stderr,
    )
    if not res["vamp"]:
        print("VAMP: not installed (import vamp failed): its rows are skipped", file=out)
    runs = res["runs"]
    print(
        "\n| family | method | solved | skipped | median ms | mean ms | colliding on dense re-check | "
        "tree MiB | rows computed / kept | lookups from stored rows |",
        file=out,
    )
    print("|---|---|---|---|---|---|---|---|---|---|", file=out)
    ratios = []
    for family in res["families"]:
        skipped = sum(1 for f, _, _ in res["skipped"] if f == family)
        mine = [r for r in runs if r.family == family]
        times = {}
        for m in METHODS:
            rs = [r for r in mine if r.method == m]
            if not rs:
                continue
            ok = [r for r in rs if r.status == "exact"]
            t = [r.time_ms for r in ok]
            times[m] = _median(t)
            tree_txt = rows_txt = share_txt = "-"
            if m in ("cold", "warm"):
                last = {}
                for r in rs:  # the tree of each scene after its last query
                    if r.tree:
                        last[r.problem] = r.tree
                if last:
                    mem = max(v["memory"] for v in last.values()) / 2**20
                    tree_txt = "%.1f" % mem
                    rows_txt = "%d / %d" % (
                        int(_median([v["rows"] for v in last.values()])),
                        int(_median([v["kept"] for v in last.values()])),
                    )
                hits = sum(r.tree.get("hits", 0) for r in rs)
                misses = sum(r.tree.get("misses", 0) for r in rs)
                if m == "warm":  # the warm queries' own lookups: their counts less the query before
                    hits, misses = _warm_lookups(mine)
                share_txt = "%.1f %%" % (100.0 * hits / (hits + misses)) if hits + misses else "n/a"
            collide = sum(1 for r in ok if r.colliding)
            print(
                "| %s | %s | %d/%d | %d | %s | %s | %d of %d | %s | %s | %s |"
                % (
                    family,
                    m,
                    len(ok),
                    len(rs),
                    skipped,
                    _ms(_median(t)),
                    _ms(float(np.mean(t)) if t else math.nan),
                    collide,
                    len(ok),
                    tree_txt,
                    rows_txt,
                    share_txt,
                ),
                file=out,
            )
        ratios.append((family, _family_ratios(mine)))
    print(
        "\nsolved = exact solution within the time limit, of the queries run (a plan() that returns late is a "
        "failure); median and mean over the solved ones; tree MiB: the largest tree after its scene's last query; "
        "rows computed / kept: median per scene; lookups from stored rows: row lookups of the deeper levels answered "
        "from rows already computed (tree.stats hits / (hits + misses); per level of a state, not per isValid call)",
        file=out,
    )
    print("\nratios, same run, medians over the queries both solved:", file=out)
    print("| family | cold / exact (problems) | exact / warm (warm queries) | warm / VAMP (warm queries) |", file=out)
    print("|---|---|---|---|", file=out)
    for family, r in ratios:
        print("| %s | %s | %s | %s |" % (family, *(_ratio(v) for v in r)), file=out)
    _print_failures(out, res)
    if json_path is not None:
        doc = dict(res, runs=[asdict(r) for r in runs], skipped=[list(s) for s in res["skipped"]])
        Path(json_path).write_text(json.dumps(doc, indent=1, default=float) + "\n")
        print("\nruns written to %s" % json_path, file=out)
    return 0


def _warm_lookups(runs) -> tuple[int, int]:
    """Hits and misses of the warm queries alone: each one's counts less its scene's query before."""
    hits = misses = 0
    by_problem = {}
    for r in sorted((r for r in runs if r.method in ("cold", "warm") and r.tree), key=lambda r: (r.problem, r.query)):
        prev = by_problem.get(r.problem, {"hits": 0, "misses": 0})
        if r.method == "warm":
            hits += r.tree["hits"] - prev["hits"]
            misses += r.tree["misses"] - prev["misses"]
        by_problem[r.problem] = r.tree
    return hits, misses


def _paired(runs, a: str, b: str, queries) -> list:
    """(a ms, b ms) of the queries both methods solved."""
    key = {(r.problem, r.query, r.method): r for r in runs if r.status == "exact"}
    out = []
    for p, q in queries:
        if (p, q, a) in key and (p, q, b) in key:
            out.append((key[(p, q, a)].time_ms, key[(p, q, b)].time_ms))
    return out


def _family_ratios(runs) -> tuple:
    problems = sorted({(r.problem, 0) for r in runs})
    warm = sorted({(r.problem, r.query) for r in runs if r.query > 0})
    out = []
    for a, b, qs in (("cold", "exact", problems), ("exact", "warm", warm), ("warm", "vamp", warm)):
        pairs = _paired(runs, a, b, qs)
        out.append((_median([x for x, _ in pairs]) / _median([y for _, y in pairs]), len(pairs)) if pairs else None)
    return tuple(out)


def _ratio(v) -> str:
    if v is None:
        return "- (no query solved by both)"
    r, n = v
    return "%.3gx (%d)" % (r, n) if np.isfinite(r) and r > 0 else "- (%d)" % n


def _print_failures(out, res) -> None:
    lines = ["skipped %s %04d: %s" % s for s in res["skipped"]]
    seen = {}
    for r in res["runs"]:
        if r.status != "exact":
            k = (r.family, r.method, r.status, _short(re.sub(r"\[[^\]]*\]", "[...]", r.reason), 160))
            seen[k] = seen.get(k, 0) + 1
    for (family, method, status, reason), n in seen.items():
        lines.append("%s %s: %d x %s%s" % (family, method, n, status, " (%s)" % reason if reason else ""))
    if lines:
        print("\nwhat did not succeed:", file=out)
        for line in lines:
            print("  " + line, file=out)
