"""Property-based fuzzing of everything that comes in: map files, scene files
(project YAML, MoveIt .scene, PlanningScene YAML), URDFs and joint strings, each built
from a valid bundled file by a drawn mutation (tests/fuzz_inputs.py).

Properties:
- the library raises only its own error class: CSpaceMap.load -> MapError,
  load_scene -> SceneError, load_robot -> RobotModelError;
- the command line (``main(argv)``, run in a forked child so that a signal fails one
  example instead of the run; and a real ``python -m cspace_planner.cli`` process) exits
  0, 1 or 2, never by a signal, never with a traceback or an exception escaping main(),
  and an exit 2 prints exactly one ``error:`` line on stderr;
- a changed map file never loads as something other than the map that was saved;
- ``plan`` never exits 0 with a path that the exact checker, built for the same chain and
  scene, finds colliding: each segment sampled at <= 0.5 % of every joint's range.

The default run tries a few examples per property (seconds, deterministic: derandomized,
no example database). The long run: ``pytest -m fuzz_long tests/cli/test_fuzz.py`` (or
HYPOTHESIS_PROFILE=long). With FUZZ_LOG=FILE every contract violation is appended to FILE
as a JSON line instead of failing the test, so that one run collects all of them.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import fuzz_inputs as fz
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cspace_planner.errors import MapError, RobotModelError, SceneError

ROBOTS, SCENES = fz.ROBOTS, fz.SCENES
LONG = os.environ.get("HYPOTHESIS_PROFILE") == "long"
_COMMON = dict(
    deadline=None, derandomize=True, database=None, print_blob=False, suppress_health_check=list(HealthCheck)
)


def _long_selected(config) -> bool:
    return LONG or "fuzz_long" in (config.getoption("markexpr") or "")


@pytest.fixture
def long_run(request):
    if not _long_selected(request.config):
        pytest.skip("long fuzz run: pytest -m fuzz_long (or HYPOTHESIS_PROFILE=long)")


def twin(n: int, n_long: int):
    """A bounded test (n examples) and a ``<name>_long`` one marked fuzz_long (n_long examples)."""

    def deco(fn):
        short = settings(max_examples=n, **_COMMON)(given(data=st.data())(fn))
        long_fn = settings(max_examples=n_long, **_COMMON)(given(data=st.data())(_copy(fn)))
        long_fn = pytest.mark.usefixtures("long_run")(pytest.mark.fuzz_long(long_fn))
        globals()[fn.__name__ + "_long"] = long_fn
        return short

    return deco


def _copy(fn):
    import types

    out = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_long", fn.__defaults__, fn.__closure__)
    out.__qualname__ = out.__name__
    return out


def violation(kind: str, what: str, problems: list[str], detail: str = "") -> None:
    """Fail, or with FUZZ_LOG set, record the violation and go on."""
    if not problems:
        return
    log = os.environ.get("FUZZ_LOG")
    if log:
        with open(log, "a") as f:
            f.write(json.dumps({"test": kind, "input": what, "problems": problems, "detail": detail[-4000:]}) + "\n")
        return
    pytest.fail("%s: %s\n%s\n%s" % (kind, what, "\n".join(problems), detail), pytrace=False)


# -- session inputs ----------------------------------------------------------------------


@pytest.fixture(scope="session")
def world(tmp_path_factory):
    """A copy of robots/ and scenes/ (mutated files go beside the originals, so relative mesh,
    include and robot paths resolve), a private cache, and a planar_2r x planar_maze map at
    32 x 32 cells with a start and goal in its largest face-connected free component."""
    from scipy import ndimage

    from cspace_planner.engine.cmap import CSpaceMap

    base = tmp_path_factory.mktemp("fuzz")
    shutil.copytree(ROBOTS, base / "robots")
    shutil.copytree(SCENES, base / "scenes")
    mp = pytest.MonkeyPatch()
    mp.setenv("XDG_CACHE_HOME", str(base / "cache"))
    map_path = base / "maze_2r.cspace"
    out = fz.run_main(
        [
            "build",
            base / "robots/planar_2r.urdf",
            "--scene",
            base / "scenes/planar_maze.yaml",
            "--resolution",
            "32",
            "--no-cache",
            "--quiet",
            "-o",
            map_path,
        ]
    )
    assert out.code == 0, out.report()
    cmap = CSpaceMap.load(map_path)
    labels, n = ndimage.label(cmap.free)
    sizes = ndimage.sum(np.ones_like(labels), labels, index=range(1, n + 1))
    cells = np.argwhere(labels == 1 + int(np.argmax(sizes)))
    d = np.linalg.norm(cells[:, None, :] - cells[None, :, :], axis=-1)
    i, j = np.unravel_index(np.argmax(d), d.shape)
    start, goal = cmap.cell_center(tuple(cells[i])), cmap.cell_center(tuple(cells[j]))
    w = {
        "base": base,
        "map": map_path,
        "map_bytes": map_path.read_bytes(),
        "cmap": cmap,
        "urdf": base / "robots/planar_2r.urdf",
        "scene": base / "scenes/planar_maze.yaml",
        "start": " ".join("%.9g" % v for v in start),
        "goal": " ".join("%.9g" % v for v in goal),
        "work": base / "work",
    }
    w["work"].mkdir()
    yield w
    mp.undo()


@pytest.fixture(scope="session")
def maze_exact(world):
    from cspace_planner.collision.exact import ExactChecker
    from cspace_planner.io.robot import load_robot
    from cspace_planner.io.scene_files import load_scene

    chain = load_robot(world["urdf"])
    return chain, ExactChecker(chain, load_scene(world["scene"]))


def certified_problems(outcome, path_file: Path, chain, exact) -> list[str]:
    """[] unless plan exited 0 and its path collides somewhere on a dense sampling."""
    if outcome.code != 0 or not path_file.exists():
        return []
    doc = json.loads(path_file.read_text())
    bad = fz.dense_collisions(exact, chain, doc["path"])
    if bad:
        return [
            "exit 0 with a colliding path: %d dense samples collide, first at %s"
            % (len(bad), np.array2string(np.asarray(bad[0]), precision=6))
        ]
    return []


def plan_argv(world, urdf, scene, out: Path, *extra, start=None, goal=None):
    return [
        "plan",
        urdf,
        "--scene",
        scene,
        "--start",
        start or world["start"],
        "--goal",
        goal or world["goal"],
        "--seed",
        "1",
        "--time-limit",
        "2",
        "--quiet",
        "-o",
        out,
        *extra,
    ]


# -- sanity: the properties are not vacuous ------------------------------------------------


def test_unchanged_inputs_plan_and_certify(world, maze_exact):
    """The valid map plans (exit 0) a path the dense exact check finds free, and the same check
    finds the collisions of a straight line through the maze's walls."""
    chain, exact = maze_exact
    out_file = world["work"] / "sanity.json"
    out = fz.run_main(plan_argv(world, world["urdf"], world["scene"], out_file, "--map", world["map"]))
    assert out.code == 0 and not out.problems(), out.report()
    path = json.loads(out_file.read_text())["path"]
    assert len(path) >= 2 and fz.dense_collisions(exact, chain, path) == []
    # joint_1 swept over its whole range at joint_2 = 0: the arm (0.935 m) crosses every wall
    assert len(fz.dense_collisions(exact, chain, [[-2.9, 0.0], [2.9, 0.0]])) > 10


# -- maps --------------------------------------------------------------------------------


def _map_differences(a, b) -> list[str]:
    """The fields in which two maps differ (the 'file' entry of meta aside)."""
    meta = lambda m: json.dumps({k: v for k, v in m.meta.items() if k != "file"}, sort_keys=True, default=str)  # noqa
    level = lambda m: None if m.level is None else np.asarray(m.level).tobytes()  # noqa: E731
    fields = {
        "shape": lambda m: tuple(m.shape),
        "free": lambda m: np.asarray(m.free).tobytes(),
        "lower": lambda m: np.asarray(m.lower).tobytes(),
        "upper": lambda m: np.asarray(m.upper).tobytes(),
        "wrap": lambda m: np.asarray(m.wrap).tobytes(),
        "joint_names": lambda m: tuple(m.joint_names),
        "meta": meta,
        "level": level,
    }
    return [k for k, f in fields.items() if f(a) != f(b)]


@twin(60, 3000)
def test_map_load_raises_only_map_error(world, data):
    from cspace_planner.engine.cmap import CSpaceMap

    what, mutated = data.draw(fz.map_mutation(world["map_bytes"]), label="mutation")
    f = world["work"] / "lib.cspace"
    f.write_bytes(mutated)
    try:
        cmap = CSpaceMap.load(f)
    except MapError:
        return
    except Exception as exc:  # noqa: BLE001
        violation("map load", what, ["%s: %s" % (type(exc).__name__, exc)], fz_traceback())
        return
    # a resealed file is well formed (its checksum recomputed): it may load as another valid map
    diff = [] if mutated == world["map_bytes"] or what.startswith("resealed") else _map_differences(cmap, world["cmap"])
    if diff:
        violation(
            "changed map loads",
            what,
            [
                "CSpaceMap.load accepted a changed file as a map with other %s "
                "(shape %s, lower %s, upper %s, wrap %s)"
                % (", ".join(diff), cmap.shape, cmap.lower, cmap.upper, cmap.wrap)
            ],
        )


def fz_traceback() -> str:
    import traceback

    return traceback.format_exc()


@twin(15, 400)
def test_map_cli(world, maze_exact, data):
    chain, exact = maze_exact
    what, mutated = data.draw(fz.map_mutation(world["map_bytes"]), label="mutation")
    f = world["work"] / "cli.cspace"
    f.write_bytes(mutated)
    out_file = world["work"] / "map_cli.json"
    out_file.unlink(missing_ok=True)
    command = data.draw(st.sampled_from(["plan", "plan", "check", "info"]), label="command")
    if command == "plan":
        argv = plan_argv(world, world["urdf"], world["scene"], out_file, "--map", f)
    elif command == "check":
        argv = ["check", world["urdf"], "--scene", world["scene"], "--map", f, "--q", world["start"], "--quiet"]
    else:
        argv = ["info", f]
    out = fz.run_main(argv)
    # a resealed file is a well-formed map with other values (a forged map: its checksum
    # recomputed), which no integrity check can tell from a real one; it must fail cleanly or
    # be refused by validation, but its cells are taken on trust
    forged = what.startswith("resealed")
    violation(
        "map cli",
        what,
        out.problems() + ([] if forged else certified_problems(out, out_file, chain, exact)),
        out.report(),
    )


# -- scenes ------------------------------------------------------------------------------

_YAML_SCENES = ["planar_maze.yaml", "shelf.yaml", "clutter.yaml", "workcell_mesh.yaml", "tabletop_queries.yaml"]


def scene_case(world, data) -> tuple[str, Path]:
    """(description, file) of a mutated scene: a project YAML, a PlanningScene YAML or a .scene."""
    kind = data.draw(st.sampled_from(["yaml", "yaml", "planning_scene", "scene_text", "raw_yaml"]), label="kind")
    folder = world["base"] / "scenes"
    if kind == "scene_text":
        what, text = data.draw(fz.scene_text_mutation((SCENES / "tabletop.scene").read_text()), label="mutation")
        f = folder / "fuzz.scene"
    else:
        if kind == "planning_scene":
            name, doc = "planning_scene(planar_maze)", fz.planning_scene_doc(SCENES / "planar_maze.yaml")
        else:
            name = data.draw(st.sampled_from(_YAML_SCENES), label="scene")
            doc = yaml.safe_load((SCENES / name).read_text())
        if kind == "raw_yaml":
            what, text = data.draw(fz.text_mutation((SCENES / name).read_text()), label="mutation")
        else:
            what, doc = data.draw(fz.yaml_doc_mutation(doc), label="mutation")
            text = fz.dump_yaml(doc)
        what = "%s: %s" % (name, what)
        f = folder / "fuzz.yaml"
    f.write_text(text)
    return "%s [%s]" % (what, kind), f


@twin(60, 3000)
def test_load_scene_raises_only_scene_error(world, data):
    from cspace_planner.io.scene_files import load_scene

    what, f = scene_case(world, data)
    try:
        load_scene(f)
    except SceneError:
        pass
    except Exception as exc:  # noqa: BLE001
        violation("load_scene", what, ["%s: %s" % (type(exc).__name__, exc)], fz_traceback() + f.read_text())


@twin(12, 300)
def test_scene_cli(world, data):
    from cspace_planner.collision.exact import ExactChecker
    from cspace_planner.io.robot import load_robot
    from cspace_planner.io.scene_files import load_scene

    what, f = scene_case(world, data)
    out_file = world["work"] / "scene_cli.json"
    out_file.unlink(missing_ok=True)
    command = data.draw(st.sampled_from(["plan", "plan", "scene", "check"]), label="command")
    if command == "plan":
        argv = plan_argv(world, world["urdf"], f, out_file, "--resolution", "32", "--no-cache")
    elif command == "check":
        argv = ["check", world["urdf"], "--scene", f, "--no-map", "--q", world["start"]]
    else:
        argv = ["scene", f]
    out = fz.run_main(argv)
    problems = out.problems()
    if out.code == 0 and out_file.exists():
        chain = load_robot(world["urdf"])
        problems += certified_problems(out, out_file, chain, ExactChecker(chain, load_scene(f)))
    violation("scene cli", what, problems, out.report() + "\n--- scene file ---\n" + f.read_text()[:3000])


# -- URDF --------------------------------------------------------------------------------

_URDF_CASES = {
    "planar_2r.urdf": ("planar_maze.yaml", "0 0"),
    "planar_3r.urdf": ("planar_maze.yaml", "0 0 0"),
    "scara.urdf": ("scara_bins.yaml", "0 0 0.1 0"),
    "paper_arm.urdf": ("paper_case.yaml", "0 0 0"),
    "arm6.urdf": ("shelf.yaml", "0 0 0 0 0 0"),
}


def urdf_case(world, data, names=tuple(_URDF_CASES)) -> tuple[str, str, Path]:
    name = data.draw(st.sampled_from(names), label="robot")
    what, text = data.draw(fz.urdf_mutation((ROBOTS / name).read_text()), label="mutation")
    f = world["base"] / "robots" / ("fuzz_" + name)
    f.write_text(text)
    return "%s: %s" % (name, what), name, f


@twin(60, 3000)
def test_load_robot_raises_only_robot_model_error(world, data):
    from cspace_planner.io.robot import load_robot

    what, _, f = urdf_case(world, data)
    try:
        chain = load_robot(f)
        chain.describe()
    except RobotModelError:
        pass
    except Exception as exc:  # noqa: BLE001
        violation("load_robot", what, ["%s: %s" % (type(exc).__name__, exc)], fz_traceback())


@twin(15, 400)
def test_urdf_cli(world, data):
    from cspace_planner.collision.exact import ExactChecker
    from cspace_planner.io.robot import load_robot
    from cspace_planner.io.scene_files import load_scene

    command = data.draw(st.sampled_from(["plan", "robot", "check"]), label="command")
    what, name, f = urdf_case(world, data, ("planar_2r.urdf",) if command == "plan" else tuple(_URDF_CASES))
    scene, q = _URDF_CASES[name]
    scene = world["base"] / "scenes" / scene
    out_file = world["work"] / "urdf_cli.json"
    out_file.unlink(missing_ok=True)
    if command == "plan":
        argv = plan_argv(world, f, scene, out_file, "--resolution", "32", "--no-cache")
    elif command == "check":
        argv = ["check", f, "--scene", scene, "--no-map", "--q", q]
    else:
        argv = ["robot", f]
    out = fz.run_main(argv)
    problems = out.problems()
    if out.code == 0 and out_file.exists():
        chain = load_robot(f)
        problems += certified_problems(out, out_file, chain, ExactChecker(chain, load_scene(scene)))
    violation("urdf cli", what, problems, out.report())


# -- joint strings ---------------------------------------------------------------------------


def joint_argv(world, data, out_file: Path) -> list:
    text = data.draw(fz.joint_text(), label="text")
    form = data.draw(st.sampled_from(["separate", "equals"]), label="form")

    def opt(name, value):
        return ["%s=%s" % (name, value)] if form == "equals" else [name, value]

    where = data.draw(
        st.sampled_from(["q", "start", "goal", "fix", "limit_lo", "limit_hi", "resolution", "margin"]), label="option"
    )
    urdf, scene = world["urdf"], world["scene"]
    if where == "q":
        return ["check", urdf, "--scene", scene, "--map", world["map"], *opt("--q", text)]
    if where in ("start", "goal"):
        argv = [
            "plan",
            urdf,
            "--scene",
            scene,
            "--map",
            world["map"],
            "--seed",
            "1",
            "--time-limit",
            "2",
            "--quiet",
            "-o",
            out_file,
        ]
        other = "--goal" if where == "start" else "--start"
        return argv + opt("--" + where, text) + [other, world["goal" if where == "start" else "start"]]
    if where == "fix":
        return ["robot", urdf, "--joints", "joint_1", *opt("--fix", "joint_2=" + text)]
    if where == "resolution":
        return ["build", urdf, "--scene", scene, "--no-cache", "--quiet", *opt("--resolution", text)]
    if where == "margin":
        return ["check", urdf, "--scene", scene, "--no-map", "--q", world["start"], *opt("--margin", text)]
    lim = "joint_1=%s:0.5" % text if where == "limit_lo" else "joint_1=-0.5:%s" % text
    return ["robot", urdf, *opt("--limit", lim)]


@twin(20, 600)
def test_joint_strings_cli(world, maze_exact, data):
    chain, exact = maze_exact
    out_file = world["work"] / "joints_cli.json"
    out_file.unlink(missing_ok=True)
    argv = joint_argv(world, data, out_file)
    out = fz.run_main(argv, timeout=60)
    violation(
        "joint strings cli",
        repr(argv[-2:]),
        out.problems() + certified_problems(out, out_file, chain, exact),
        out.report(),
    )


# -- real processes: what could crash the interpreter -----------------------------------------


@twin(4, 60)
def test_subprocess_never_signals(world, maze_exact, data):
    """The inputs that reach python-fcl and the C extensions (odd numbers in URDFs, scenes, joint
    strings, map headers) through a real ``python -m cspace_planner.cli``: a segfault shows only here."""
    chain, exact = maze_exact
    kind = data.draw(st.sampled_from(["urdf", "scene", "joints", "map"]), label="kind")
    out_file = world["work"] / "subprocess.json"
    out_file.unlink(missing_ok=True)
    check = (chain, exact)
    if kind == "urdf":
        what, name, f = urdf_case(world, data)
        scene, q = _URDF_CASES[name]
        argv = ["check", f, "--scene", world["base"] / "scenes" / scene, "--no-map", "--q", q]
    elif kind == "scene":
        what, f = scene_case(world, data)
        argv = ["check", world["urdf"], "--scene", f, "--no-map", "--q", world["start"]]
    elif kind == "joints":
        argv = joint_argv(world, data, out_file)
        what = repr(argv[-2:])
    else:
        what, mutated = data.draw(fz.map_mutation(world["map_bytes"]), label="mutation")
        f = world["work"] / "subprocess.cspace"
        f.write_bytes(mutated)
        argv = plan_argv(world, world["urdf"], world["scene"], out_file, "--map", f)
        check = None if what.startswith("resealed") else check
    out = fz.run_subprocess(argv, timeout=120)
    violation(
        "subprocess " + kind,
        what,
        out.problems() + (certified_problems(out, out_file, *check) if check else []),
        out.report(),
    )
