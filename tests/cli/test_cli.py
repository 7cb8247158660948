"""The cspace-plan command line, through main(argv) and a few real subprocesses."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROBOTS, SCENES

from cspace_planner import load_robot, load_scene
from cspace_planner.cli.common import UsageError
from cspace_planner.cli.main import main, parse_values
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.engine.cmap import CSpaceMap

PAPER = str(ROBOTS / "paper_arm.urdf")
PLANAR = str(ROBOTS / "planar_2r.urdf")


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache" / "cspace-planner"


def run(argv, capsys):
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err):
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err


def test_joint_values_accept_spaces_commas_and_degrees():
    np.testing.assert_allclose(parse_values("0 45deg 90deg"), [0, np.pi / 4, np.pi / 2])
    np.testing.assert_allclose(parse_values("0.1,-0.2, 3e-1"), [0.1, -0.2, 0.3])
    for bad in ("", "a b", "45 degrees", "1,,x"):
        with pytest.raises(UsageError, match="joint values|not a number|no values"):
            parse_values(bad)


def test_plan_a_query_end_to_end_and_reuse_the_cached_map(tmp_path, capsys, private_cache):
    out_json, html = tmp_path / "path.json", tmp_path / "replay.html"
    argv = [
        "plan",
        PAPER,
        "--scene",
        str(SCENES / "paper_case.yaml"),
        "--query",
        "crate_left_to_right",
        "--resolution",
        "96",
        "--seed",
        "3",
        "-o",
        str(out_json),
        "--html",
        str(html),
    ]
    code, out, err = run(argv, capsys)
    assert code == 0, err
    assert "built in" in out and "certified yes" in out
    doc = json.loads(out_json.read_text())
    for key in ("joint_names", "path", "status", "planner", "solve_time_s", "certified", "robot", "scene", "map"):
        assert key in doc
    assert doc["status"] == "exact" and doc["certified"] and doc["map"]["resolution"] == [96, 96, 96]
    path = np.array(doc["path"])
    scene = load_scene(SCENES / "paper_case.yaml")
    q = scene.query("crate_left_to_right")
    np.testing.assert_allclose(path[0], q.start, atol=1e-9)
    np.testing.assert_allclose(path[-1], q.goal, atol=1e-9)
    # the whole path, densely interpolated, is collision-free by the exact checker
    chain = load_robot(PAPER)
    exact = ExactChecker(chain, scene)
    steps = []
    for a, b in zip(path[:-1], path[1:]):
        n = int(np.ceil(np.max(np.abs(b - a) / (0.005 * (chain.upper - chain.lower))))) + 1
        steps.append(a + np.linspace(0, 1, n)[:, None] * (b - a))
    assert not exact.in_collision_batch(np.vstack(steps)).any()
    assert html.stat().st_size > 100_000 and b"<html" in html.read_bytes()[:2000].lower()
    # the second run on the same inputs reuses the map and says so
    code, out, err = run(argv, capsys)
    assert code == 0 and "reused" in out
    assert len(list(private_cache.glob("*.cspace"))) == 1
    # --no-cache builds afresh
    code, out, err = run(argv + ["--no-cache"], capsys)
    assert code == 0 and "built in" in out


def test_corrupt_cache_entry_is_rebuilt(tmp_path, capsys, private_cache):
    argv = ["build", PLANAR, "--scene", str(SCENES / "planar_maze.yaml"), "--resolution", "32"]
    assert run(argv, capsys)[0] == 0
    (entry,) = private_cache.glob("*.cspace")
    entry.write_bytes(entry.read_bytes()[:100])  # truncated
    code, out, err = run(argv, capsys)
    assert code == 0 and "saved to" in out  # rebuilt, not reused
    code, out, err = run(argv, capsys)
    assert code == 0 and "reused" in out


def test_build_info_check_scene_robot(tmp_path, capsys):
    map_file = tmp_path / "m.cspace"
    code, out, err = run(
        ["build", PLANAR, "--scene", "planar_maze", "--resolution", "40,36", "-o", str(map_file), "--quiet"], capsys
    )
    assert code == 0, err
    for word in ("cells", "free", "build time", "evaluated", "pruned"):
        assert word in out
    code, out, err = run(["info", str(map_file)], capsys)
    assert code == 0 and "joint_1" in out and "40 cells" in out
    code, out, err = run(["check", PLANAR, "--scene", "planar_maze", "--q", "0 0", "--map", str(map_file)], capsys)
    assert code == 0 and "exact:" in out and "map:" in out
    code, out, err = run(["scene", str(SCENES / "planar_maze.yaml")], capsys)
    assert code == 0 and "wall_east" in out
    code, out, err = run(["robot", PLANAR], capsys)
    assert code == 0 and "DH table" in out


def test_bin_budget_option(tmp_path, capsys, private_cache):
    base = ["build", PLANAR, "--scene", "planar_maze", "--resolution", "40,36", "--quiet"]
    code, out, err = run(base, capsys)
    assert code == 0 and "bin budget 6" in out, err
    code, out, err = run(base + ["--bin-budget", "30"], capsys)
    assert code == 0 and "bin budget 30" in out and "saved to" in out, err  # not the default's entry
    assert len(list(private_cache.glob("*.cspace"))) == 2
    code, out, err = run(base + ["--bin-budget", "30"], capsys)
    assert code == 0 and "reused" in out
    for bad in ("0", "-1", "nan", "inf", "lots"):
        code, out, err = run(base + ["--bin-budget", bad], capsys)
        assert code == 2 and "--bin-budget" in err and out == ""
        one_error_line(err)


def test_auto_maps_take_the_auto_bin_budget(capsys, private_cache):
    """--resolution auto (the default) builds a 3-joint map with the auto bin budget, a 2-joint
    one with the engine's default; --bin-budget and a fixed resolution keep theirs."""
    from cspace_planner.engine.auto import AUTO_BIN_BUDGET, auto_resolution
    from cspace_planner.engine.options import EngineOptions

    three = ["build", PAPER, "--scene", "paper_case", "--quiet"]
    code, out, err = run(three, capsys)
    shape = " x ".join(
        "%d %s" % (n, j) for n, j in zip(auto_resolution(load_robot(PAPER)), ("joint_1", "joint_2", "joint_3"))
    )
    assert code == 0 and "bin budget %g" % AUTO_BIN_BUDGET[3] in out and shape in out, err
    assert AUTO_BIN_BUDGET[3] > EngineOptions.pairs_per_cell
    code, out, err = run(three + ["--resolution", "AUTO"], capsys)
    assert code == 0 and "reused" in out  # the same map, the same cache entry
    code, out, err = run(three + ["--bin-budget", "8"], capsys)
    assert code == 0 and "bin budget 8" in out and "saved to" in out, err
    code, out, err = run(three + ["--resolution", "24"], capsys)
    assert code == 0 and "bin budget %g" % EngineOptions.pairs_per_cell in out, err
    code, out, err = run(["build", PLANAR, "--scene", "planar_maze", "--quiet"], capsys)
    assert code == 0 and "bin budget %g" % EngineOptions.pairs_per_cell in out, err


def test_view_replays_a_saved_path(tmp_path, capsys):
    path_file = tmp_path / "p.json"
    code, out, err = run(
        [
            "plan",
            PLANAR,
            "--scene",
            "planar_maze",
            "--query",
            "2r_elbow_flip_under_wall_north",
            "--resolution",
            "256",
            "-o",
            str(path_file),
        ],
        capsys,
    )
    assert code == 0, err
    html = tmp_path / "v.html"
    code, out, err = run(
        [
            "view",
            PLANAR,
            "--scene",
            "planar_maze",
            "--path",
            str(path_file),
            "--html",
            str(html),
            "--cspace",
            "--resolution",
            "256",
        ],
        capsys,
    )
    assert code == 0, err
    assert html.is_file() and html.stat().st_size > 100_000


def disconnected_scene(tmp_path):
    """A wall along +x from near the base: joint 1 (limits ±2.9, no wrap) can never cross 0."""
    text = """obstacles:
  - name: splitter
    box: {size: [0.9, 0.04, 0.5]}
    pose: {xyz: [0.6, 0.0, 0.3]}
"""
    p = tmp_path / "split.yaml"
    p.write_text(text)
    return p


def test_infeasible_plan_exits_1_quickly(tmp_path, capsys):
    scene = disconnected_scene(tmp_path)
    out_json = tmp_path / "p.json"
    code, out, err = run(
        [
            "plan",
            PLANAR,
            "--scene",
            str(scene),
            "--start",
            "-1.2 0",
            "--goal",
            "1.2 0",
            "--resolution",
            "64",
            "--time-limit",
            "30",
            "-o",
            str(out_json),
        ],
        capsys,
    )
    assert code == 1
    assert "no certified path at this resolution" in err
    assert not out_json.exists()  # nothing written for a failed plan


BAD = {
    "missing_urdf": (
        ["plan", "/nope/robot.urdf", "--scene", "paper_case", "--query", "crate_left_to_right"],
        "no such URDF",
    ),
    "bad_scene": (["plan", PAPER, "--scene", "SCENE_BAD", "--start", "0 0 0", "--goal", "1 0 0"], "SCENE_BAD"),
    "wrong_length": (["plan", PAPER, "--scene", "paper_case", "--start", "0 0", "--goal", "0 0 0"], "start has 2"),
    "outside_limits": (["plan", PAPER, "--scene", "paper_case", "--start", "0 0 9", "--goal", "0 0.3 0.4"], "joint_3"),
    "in_collision": (["plan", PAPER, "--scene", "paper_case", "--start", "0 45deg 0", "--goal", "0 0.3 0.4"], "start"),
    "unknown_planner": (
        ["plan", PAPER, "--scene", "paper_case", "--query", "crate_left_to_right", "--planner", "Dijkstra9"],
        "Dijkstra9",
    ),
    "unknown_query": (["plan", PAPER, "--scene", "paper_case", "--query", "no_such_query"], "no_such_query"),
    "unwritable_output": (
        ["plan", PAPER, "--scene", "paper_case", "--query", "crate_left_to_right", "-o", "/nonexistent_dir/p.json"],
        "does not exist",
    ),
    "bad_resolution": (["build", PAPER, "--scene", "paper_case", "--resolution", "8,8"], "resolution"),
    "bad_q": (["check", PAPER, "--scene", "paper_case", "--q", "0 zero 0"], "not a number"),
    "missing_path_file": (
        ["view", PAPER, "--scene", "paper_case", "--path", "/nope/p.json", "--html", "x.html"],
        "cannot read path file",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_exits_2_with_one_line(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv, pattern = BAD[case]
    if case == "bad_scene":
        bad = tmp_path / "bad.yaml"
        bad.write_text("obstacles:\n  - name: a\n    blob: {size: 1}\n")
        argv = [str(bad) if a == "SCENE_BAD" else a for a in argv]
        pattern = "bad.yaml"
    argv = argv + ["--resolution", "24"] if argv[0] in ("plan", "check") and "--resolution" not in argv else argv
    before = set(os.listdir(tmp_path)) | {"cache"}  # the map cache may be filled before the error
    code, out, err = run(argv, capsys)
    assert code == 2, (out, err)
    one_error_line(err)
    assert pattern in err
    assert set(os.listdir(tmp_path)) <= before  # nothing half-written


@pytest.mark.parametrize(
    "start, pattern",
    [
        ("0 45deg 0", "start [0.     0.7854 0.    ] is in collision ("),
        ("0 0 9", "start: joint 'joint_3' = 9 is outside its limits"),
    ],
)
def test_bad_endpoints_are_refused_before_any_map_is_built(start, pattern, capsys, private_cache):
    code, out, err = run(
        ["plan", PAPER, "--scene", "paper_case", "--start", start, "--goal", "0 0.3 0.4", "--resolution", "96"], capsys
    )
    assert code == 2 and pattern in err and out == ""  # no "map: ..." line: nothing was built
    one_error_line(err)
    assert not private_cache.exists() or not list(private_cache.iterdir())


def test_limit_option_narrows_the_plan(capsys, tmp_path, private_cache):
    code, out, err = run(
        ["plan", PAPER, "--scene", "paper_case", "--query", "around_the_pillar", "--limit", "joint_1=-0.5:0.5"], capsys
    )
    assert code == 2 and "start: joint 'joint_1' = 1.14 is outside its limits [-0.5, 0.5]" in err and out == ""
    path = tmp_path / "p.json"
    assert (
        run(
            [
                "plan",
                PAPER,
                "--scene",
                "paper_case",
                "--query",
                "around_the_pillar",
                "--limit",
                "joint_2=-1.2:2.5",
                "--resolution",
                "48",
                "-o",
                str(path),
            ],
            capsys,
        )[0]
        == 0
    )
    q = np.array(json.loads(path.read_text())["path"])
    assert q[:, 1].min() >= -1.2 and q[:, 1].max() <= 2.5
    (entry,) = private_cache.iterdir()  # the map the plan built tiles the narrowed range
    cmap = CSpaceMap.load(entry)
    assert cmap.lower[1] == -1.2 and cmap.upper[1] == 2.5 and cmap.shape[1] == 48


def test_map_for_another_robot_or_scene_is_refused(tmp_path, capsys):
    map_file = tmp_path / "m.cspace"
    assert run(["build", PAPER, "--scene", "paper_case", "--resolution", "24", "-o", str(map_file)], capsys)[0] == 0
    code, out, err = run(
        ["plan", PAPER, "--scene", "clutter", "--start", "0 0.3 0.4", "--goal", "0.5 0.3 0.4", "--map", str(map_file)],
        capsys,
    )
    assert code == 2 and "another scene" in err
    one_error_line(err)
    code, out, err = run(
        ["plan", PLANAR, "--scene", "paper_case", "--start", "0 0", "--goal", "0.5 0", "--map", str(map_file)], capsys
    )
    assert code == 2 and "another robot" in err


def cli(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "cspace_planner.cli", *args], capture_output=True, text=True, env=env, timeout=300
    )


def test_real_subprocess_success_and_errors(tmp_path):
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    res = cli(
        "plan",
        PLANAR,
        "--scene",
        str(SCENES / "planar_maze.yaml"),
        "--query",
        "2r_elbow_flip_under_wall_north",
        "--resolution",
        "256",
        "-o",
        str(tmp_path / "p.json"),
        env=env,
    )
    assert res.returncode == 0, res.stderr
    assert "leaked" not in res.stderr and "Traceback" not in res.stderr
    res = cli("plan", PLANAR, "--scene", str(SCENES / "planar_maze.yaml"), "--query", "nope", env=env)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and res.stderr.startswith("error: ")
    res = cli("robot", str(tmp_path / "missing.urdf"), env=env)
    assert res.returncode == 2 and "Traceback" not in res.stderr


# -- a map answers only its own question -------------------------------------------------------------

SELF_HIT = "0.861 -1.446 -2.884"  # paper_arm folded onto itself: only robot-robot pairs collide


def test_a_maps_settings_apply_and_a_different_one_is_an_error(tmp_path, capsys):
    chain, scene = load_robot(PAPER), load_scene(SCENES / "paper_case.yaml")
    q = parse_values(SELF_HIT)
    assert ExactChecker(chain, scene).in_collision(q)
    assert not ExactChecker(chain, scene, self_collision=False).in_collision(q)
    off = tmp_path / "off.cspace"
    assert (
        run(
            [
                "build",
                PAPER,
                "--scene",
                "paper_case",
                "--resolution",
                "16",
                "--no-self-collision",
                "-o",
                str(off),
                "--quiet",
            ],
            capsys,
        )[0]
        == 0
    )
    # no flag: the map's self-collision off applies (to the exact verdict too), and the summary says so
    code, out, err = run(["check", PAPER, "--scene", "paper_case", "--q", SELF_HIT, "--map", str(off)], capsys)
    assert code == 0, err
    assert "settings: margin 0 m, self-collision off (from the map)" in out and "exact: free" in out
    for extra, words in (
        (["--self-collision"], ("self-collision off", "self-collision on")),
        (["--margin", "0.1"], ("margin 0 m", "--margin 0.1 m")),
    ):
        for command in (
            ["check", PAPER, "--scene", "paper_case", "--q", SELF_HIT],
            ["plan", PAPER, "--scene", "paper_case", "--query", "crate_left_to_right"],
        ):
            code, out, err = run(command + ["--map", str(off)] + extra, capsys)
            assert code == 2 and out == "" and all(w in err for w in words), err
            one_error_line(err)
    # a map built with allowed pairs applies them; other pairs are an error naming both
    allowed = tmp_path / "allowed.cspace"
    assert (
        run(
            [
                "build",
                PAPER,
                "--scene",
                "paper_case",
                "--resolution",
                "16",
                "--allow",
                "link_1,link_3",
                "-o",
                str(allowed),
                "--quiet",
            ],
            capsys,
        )[0]
        == 0
    )
    assert CSpaceMap.load(allowed).meta["allowed_pairs"] == [["link_1", "link_3"]]
    code, out, err = run(["check", PAPER, "--scene", "paper_case", "--q", "0 0 0", "--map", str(allowed)], capsys)
    assert code == 0 and "self-collision on, 1 allowed link pair (from the map)" in out, err
    code, out, err = run(
        ["check", PAPER, "--scene", "paper_case", "--q", "0 0 0", "--map", str(allowed), "--allow", "base_link,link_3"],
        capsys,
    )
    assert code == 2 and "link_1-link_3" in err and "base_link-link_3" in err, err
    one_error_line(err)
    code, out, err = run(
        ["check", PAPER, "--scene", "paper_case", "--q", "0 0 0", "--map", str(allowed), "--resolution", "20"], capsys
    )
    assert code == 2 and "16x16x16" in err and "20" in err


def test_a_maps_joints_locked_values_and_limits_apply(tmp_path, capsys):
    arm6 = str(ROBOTS / "arm6.urdf")
    m = tmp_path / "arm6.cspace"
    assert (
        run(
            [
                "build",
                arm6,
                "--scene",
                "shelf",
                "--joints",
                "joint_1,joint_2,joint_3",
                "--fix",
                "joint_4=0.5",
                "--limit",
                "joint_2=-1:1",
                "--resolution",
                "16",
                "-o",
                str(m),
                "--quiet",
            ],
            capsys,
        )[0]
        == 0
    )
    base = ["check", arm6, "--scene", "shelf", "--q", "0 0.2 0", "--map", str(m)]
    code, out, err = run(base, capsys)
    assert code == 0, err
    assert "locked joint_4=0.5; limits joint_2=-1:1 (from the map)" in out
    code, out, err = run(base + ["--fix", "joint_4=0.2"], capsys)
    assert code == 2 and "joint_4 locked at 0.5, asked for 0.2" in err, err
    code, out, err = run(base + ["--limit", "joint_2=-1:0.9"], capsys)
    assert code == 2 and "[-1, 1] of joint joint_2, asked for [-1, 0.9]" in err, err
    code, out, err = run(
        ["check", arm6, "--scene", "shelf", "--q", "0 0", "--map", str(m), "--joints", "joint_1,joint_2"], capsys
    )
    assert code == 2 and "joint_1, joint_2, joint_3" in err
    one_error_line(err)


# -- output files ---------------------------------------------------------------------------------

PLANAR_QUERY = [
    "plan",
    PLANAR,
    "--scene",
    "planar_maze",
    "--query",
    "2r_elbow_flip_under_wall_north",
    "--resolution",
    "256",
]


def test_dash_writes_the_path_to_stdout_and_messages_to_stderr(capsys):
    code, out, err = run(PLANAR_QUERY + ["-o", "-"], capsys)
    assert code == 0, err
    doc = json.loads(out)  # stdout is the JSON document alone
    assert doc["joint_names"] == ["joint_1", "joint_2"] and doc["certified"]
    assert "certified yes" in err and "path written to standard output" in err


def test_a_full_disk_is_one_error_line_and_devices_are_written_through(tmp_path, capsys):
    import stat

    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)
    for argv in (
        ["build", PLANAR, "--scene", "planar_maze", "--resolution", "16", "--quiet", "-o", "/dev/full"],
        PLANAR_QUERY + ["-o", "/dev/full"],
        PLANAR_QUERY + ["--html", "/dev/full"],
    ):
        code, out, err = run(argv, capsys)
        assert code == 2 and "No space left on device" in err and "/dev/full" in err, err
        one_error_line(err)
        assert stat.S_ISCHR(os.stat("/dev/full").st_mode)  # written through, never replaced


def test_inputs_are_never_overwritten(tmp_path, capsys):
    robot = tmp_path / "robot.urdf"
    robot.write_bytes(open(PLANAR, "rb").read())
    scene = tmp_path / "maze.yaml"  # copies: a failure must not write over the checkout's files
    scene.write_bytes((SCENES / "planar_maze.yaml").read_bytes())
    link = tmp_path / "link.yaml"
    link.symlink_to(scene)
    before = robot.read_bytes(), scene.read_bytes()
    argv = ["plan", str(robot), "--scene", str(scene), "--query", "2r_elbow_flip_under_wall_north"]
    for extra, words in (
        (["-o", str(robot)], "the robot"),
        (["--html", str(link)], "--scene"),
        (["-o", str(tmp_path / "p.json"), "--html", str(tmp_path / "." / "p.json")], "same file"),
        (["-o", "-", "--html", "-"], "standard output"),
    ):
        code, out, err = run(argv + extra, capsys)
        assert code == 2 and words in err and out == "", err
        one_error_line(err)
    assert (robot.read_bytes(), scene.read_bytes()) == before and link.is_symlink()
    assert not (tmp_path / "p.json").exists()


@pytest.mark.parametrize(
    "doc, words",
    [
        ({"joint_names": [1, 2], "path": [[0, 0]]}, "joint_names must be a list"),
        ({"joint_names": None, "path": [[0, 0]]}, "joint_names must be a list"),
        ({"joint_names": [["joint_1"], "joint_2"], "path": [[0, 0]]}, "joint_names must be a list"),
        ({"joint_names": "joint_1joint_2", "path": [[0, 0]]}, "joint_names must be a list"),
        ({"joint_names": ["joint_1", "joint_2"], "path": [[0, [0]]]}, "row 0 must be a list of 2 numbers"),
        ({"joint_names": ["joint_1", "joint_2"], "path": [[0, 0], [0, True]]}, "row 1 must be a list of 2 numbers"),
        ({"joint_names": ["joint_1", "joint_2"], "path": [[0, None]]}, "row 0 must be a list of 2 numbers"),
        ({"joint_names": ["joint_1", "joint_2"], "path": [[0, float("nan")]]}, "joint_2 = nan is not finite"),
        ({"joint_names": ["joint_1", "joint_2"], "path": [[0, 9]]}, "outside its limits"),
        ({"joint_names": ["joint_1", "joint_2"], "path": []}, "non-empty list"),
        ({"joint_names": ["joint_1", "joint_2"], "path": 3}, "non-empty list"),
        ([1, 2], "not a cspace-plan path file"),
    ],
)
def test_malformed_path_files_are_one_error_line(doc, words, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    html = tmp_path / "v.html"
    code, out, err = run(["view", PLANAR, "--scene", "planar_maze", "--path", str(bad), "--html", str(html)], capsys)
    assert code == 2 and words in err and str(bad) in err, err
    one_error_line(err)
    assert not html.exists()


def test_bench_checks_its_options_before_any_work(capsys, monkeypatch):
    from cspace_planner.bench import suite

    ran = []
    monkeypatch.setattr(suite, "run", lambda args, out: ran.append(args.what) or 0)  # cmd_bench's last step
    code, out, err = run(["bench", "plan", "--arena", "/nonexistent/dir/out.db"], capsys)
    assert code == 2 and "/nonexistent/dir" in err and out == "" and ran == []
    one_error_line(err)
    for argv in (
        ["bench", "plan", "--repeats", "0"],
        ["bench", "exact", "--repeats", "-2"],
        ["bench", "plan", "--interleaved", "paper_case", "--seeds", "0"],
        ["bench", "plan", "--arena", "-"],
    ):
        code, out, err = run(argv, capsys)
        assert code == 2 and out == "" and ran == [], (argv, err)
        one_error_line(err)
    assert run(["bench", "exact", "--repeats", "1"], capsys)[0] == 0 and ran == ["exact"]  # the stand-in runs


# -- numbers from the command line ----------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, expect",
    [
        (["--q", "-0.5,0.3"], "joint_1=-0.5  joint_2=0.3"),
        (["--q", "-0.5 0.3"], "joint_1=-0.5  joint_2=0.3"),
        (["--q=-1,2"], "joint_1=-1  joint_2=2"),
        (["--q", "-1e-3,2"], "joint_1=-0.001  joint_2=2"),
        (["--q", "-45deg -0.1"], "joint_1=-0.785398  joint_2=-0.1"),
    ],
)
def test_negative_joint_values_parse_however_written(argv, expect, capsys):
    code, out, err = run(["check", PLANAR, "--scene", "planar_maze", "--no-map"] + argv, capsys)
    assert code == 0 and "configuration: " + expect in out, err


def test_negative_values_in_fix_limit_start_goal(capsys):
    code, out, err = run(
        [
            "robot",
            str(ROBOTS / "arm6.urdf"),
            "--joints",
            "joint_1,joint_2",
            "--fix",
            "joint_4=-0.5",
            "--limit",
            "joint_2=-1:-0.5",
        ],
        capsys,
    )
    assert code == 0, err
    assert re.search(r"joint_2\s+revolute\s+-1\s+-0.5", out) and re.search(r"joint_4\s+-0.5", out)
    code, out, err = run(
        ["plan", PLANAR, "--scene", "planar_maze", "--start", "-0.5,0.8", "--goal", "-1,-1", "--resolution", "16"],
        capsys,
    )
    assert code == 2 and "start [-0.5  0.8] is in collision" in err, err  # parsed, then refused on its merits


@pytest.mark.parametrize(
    "option, words",
    [
        ("--limit=joint_1=1,2:0.5", "--limit joint_1 lower: expected one value, got 2"),
        ("--limit=joint_1=0:0.5 1", "--limit joint_1 upper: expected one value, got 2"),
        ("--fix=joint_2=1,2", "--fix joint_2: expected one value, got 2"),
    ],
)
def test_one_value_options_refuse_several(option, words, capsys):
    code, out, err = run(["robot", PLANAR, option], capsys)
    assert code == 2 and words in err and out == "", err
    one_error_line(err)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["check", PLANAR, "--scene", "planar_maze", "--no-map", "--q", "1e400 0"], "--q: '1e400'"),
        (
            [
                "check",
                str(ROBOTS / "arm6.urdf"),
                "--scene",
                "shelf",
                "--no-map",
                "--joints",
                "joint_1,joint_2",
                "--fix",
                "joint_4=1e400",
                "--q",
                "0 0",
            ],
            "--fix joint_4: '1e400'",
        ),
        (["check", PLANAR, "--scene", "planar_maze", "--no-map", "--q", "0 2e6"], "--q: '2e6'"),
        (["plan", PLANAR, "--scene", "planar_maze", "--start", "0 0", "--goal", "1e999,0"], "--goal"),
        (["build", PLANAR, "--scene", "planar_maze", "--margin", "nan"], "--margin"),
        (["build", PLANAR, "--scene", "planar_maze", "--margin", "-0.1"], "--margin"),
        (["build", PLANAR, "--scene", "planar_maze", "--bin-budget", "inf"], "--bin-budget"),
        (["build", PLANAR, "--scene", "planar_maze", "--resolution", "0"], "--resolution"),
        (["plan", PLANAR, "--scene", "planar_maze", "--query", "x", "--time-limit", "inf"], "--time-limit"),
        (["plan", PLANAR, "--scene", "planar_maze", "--query", "x", "--time-limit", "1e300"], "--time-limit"),
        (["plan", PLANAR, "--scene", "planar_maze", "--query", "x", "--time-limit", "0"], "--time-limit"),
        (["plan", PLANAR, "--scene", "planar_maze", "--query", "x", "--seed", "-1"], "--seed"),
    ],
)
def test_non_finite_and_absurd_numbers_exit_2_in_a_real_process(argv, words, tmp_path):
    res = cli(*argv, env=dict(os.environ, XDG_CACHE_HOME=str(tmp_path)))
    assert res.returncode == 2 and words in res.stderr, res.stderr
    assert res.stderr.startswith("error: ") and res.stderr.count("\n") == 1, res.stderr


def test_joint_values_take_the_path_bound_and_locked_values_and_limits_the_models(capsys):
    """--q, --start and --goal are a path's configurations: a continuous joint's value may be
    many turns out, up to the path bound (MAX_PATH_VALUE, as a path file); --fix and --limit
    values beyond the model's MAX_JOINT_VALUE parse, and load_robot refuses them naming the joint."""
    from cspace_planner.cli.common import MAX_COMMAND_LINE_VALUE
    from cspace_planner.io.pathfile import MAX_PATH_VALUE
    from cspace_planner.model.geometry import MAX_JOINT_VALUE

    assert MAX_COMMAND_LINE_VALUE == MAX_PATH_VALUE > 2 * MAX_JOINT_VALUE
    planar3 = str(ROBOTS / "planar_3r.urdf")  # joint_3 is continuous
    assert load_robot(planar3).wrap.tolist() == [False, False, True]
    far = 2 * MAX_JOINT_VALUE
    code, out, err = run(["check", planar3, "--scene", "planar_maze", "--no-map", "--q", "0 0 %g" % far], capsys)
    assert code == 0 and "joint_3=%g" % far in out and "outside the joint limits" not in out, err
    code, out, err = run(
        ["check", planar3, "--scene", "planar_maze", "--no-map", "--q", "0 0 %g" % (2 * MAX_COMMAND_LINE_VALUE)], capsys
    )
    assert code == 2 and "--q: '2e+06' is not a joint value" in err and out == "", err
    one_error_line(err)
    for option, words in (
        (
            ["--joints", "joint_1,joint_2", "--fix", "joint_3=%g" % far],
            "locked value 2000 of joint 'joint_3' is beyond +-1000 rad",
        ),
        (
            ["--limit", "joint_3=-%g:%g" % (far, far)],
            "active joint 'joint_3' has given limits [-2000, 2000] beyond +-1000 rad",
        ),
    ):
        code, out, err = run(["robot", planar3] + option, capsys)
        assert code == 2 and words in err and out == "", err
        one_error_line(err)


def test_a_failing_command_prints_its_error_line_alone(tmp_path):
    """A warning logged before the error (here: an SRDF pair naming a link the robot lacks) is dropped."""
    srdf = tmp_path / "r.srdf"
    srdf.write_text('<robot name="r"><disable_collisions link1="link_1" link2="no_such_link"/></robot>')
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path))
    res = cli(
        "plan",
        PAPER,
        "--scene",
        "paper_case",
        "--srdf",
        str(srdf),
        "--start",
        "0 45deg 0",
        "--goal",
        "0 0.3 0.4",
        env=env,
    )
    assert res.returncode == 2 and res.stderr.startswith("error: start") and res.stderr.count("\n") == 1, res.stderr
    # the same warning on success is printed
    res = cli("check", PAPER, "--scene", "paper_case", "--srdf", str(srdf), "--q", "0 0 0", "--no-map", env=env)
    assert res.returncode == 0 and "no_such_link" in res.stderr, res.stderr


def test_a_closed_stdout_ends_quietly(tmp_path):
    m = tmp_path / "m.cspace"
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path))
    assert cli("build", PLANAR, "--scene", "planar_maze", "--resolution", "16", "-o", str(m), env=env).returncode == 0
    proc = subprocess.Popen(
        [sys.executable, "-m", "cspace_planner.cli", "info", str(m)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    proc.stdout.close()  # the reader is gone before the first line is written (as `| head -0`)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and err == "", err  # as a tool SIGPIPE ended; no traceback


def test_build_dash_writes_the_map_bytes(tmp_path):
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path))
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "cspace_planner.cli",
            "build",
            PLANAR,
            "--scene",
            "planar_maze",
            "--resolution",
            "16",
            "--quiet",
            "-o",
            "-",
        ],
        capture_output=True,
        env=env,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    (tmp_path / "m.cspace").write_bytes(res.stdout)
    cmap = CSpaceMap.load(tmp_path / "m.cspace")
    assert cmap.shape == (16, 16) and b"saved to standard output" in res.stderr


# -- outputs, closed stdout, numbers, path files -------------------------------------------------

MESH_ROBOT = """<robot name="meshrobot">
  <link name="base"/>
  <link name="l1">
    <collision><origin xyz="0.5 0 0"/><geometry><mesh filename="cube.stl" scale="0.001 0.001 0.001"/></geometry>
    </collision>
    <visual><geometry><mesh filename="vis.stl" scale="0.001 0.001 0.001"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
"""


def test_outputs_never_overwrite_the_files_the_inputs_read(tmp_path, capsys, private_cache):
    """Mesh files of the robot (collision and visual) and of the scene, and the files a scene
    includes, are inputs too: refused before any map is built, the file left as it was."""
    import shutil

    work = tmp_path / "w"
    shutil.copytree(SCENES, work / "scenes")
    robot = work / "robot.urdf"
    robot.write_text(MESH_ROBOT)
    for name in ("cube.stl", "vis.stl"):
        shutil.copy(SCENES / "meshes" / "bracket.stl", work / name)
    (work / "hopper_link.stl").symlink_to(work / "scenes" / "meshes" / "hopper.stl")
    path_file = work / "p.json"
    path_file.write_text(json.dumps({"joint_names": ["joint_1", "joint_2", "joint_3"], "path": [[0, 0, 0]]}))
    mesh_scene = ["--scene", str(work / "scenes" / "workcell_mesh.yaml")]
    tabletop = ["--scene", str(work / "scenes" / "tabletop_queries.yaml")]
    cases = [
        (
            ["plan", PAPER, *mesh_scene, "--query", "hopper_to_belt", "--resolution", "16", "-o"],
            work / "scenes" / "meshes" / "hopper.stl",
            "the mesh of obstacle hopper",
        ),
        (
            ["plan", PAPER, *mesh_scene, "--query", "hopper_to_belt", "--resolution", "16", "--html"],
            work / "hopper_link.stl",
            "the mesh of obstacle hopper",
        ),
        (
            ["plan", PAPER, *tabletop, "--query", "bottle_gap_to_ball", "--resolution", "16", "-o"],
            work / "scenes" / "tabletop.scene",
            "a file the scene includes",
        ),
        (
            ["view", PAPER, *tabletop, "--path", str(path_file), "--html"],
            work / "scenes" / "tabletop.scene",
            "a file the scene includes",
        ),
        (
            ["build", str(robot), "--scene", "planar_maze", "--resolution", "16", "--quiet", "-o"],
            work / "cube.stl",
            "a collision mesh of link l1",
        ),
        (
            ["build", str(robot), "--scene", "planar_maze", "--resolution", "16", "--quiet", "-o"],
            work / "vis.stl",
            "a visual mesh of link l1",
        ),
    ]
    for argv, target, words in cases:
        before = target.read_bytes()
        code, out, err = run(argv + [str(target)], capsys)
        assert code == 2 and words in err and "refusing to overwrite an input" in err, (argv, err)
        one_error_line(err)
        assert target.read_bytes() == before
    assert (work / "hopper_link.stl").is_symlink()
    assert not list(private_cache.glob("*.cspace"))  # refused before any map was built
    # the same robot writes elsewhere
    code, out, err = run(cases[-1][0] + [str(work / "m.cspace")], capsys)
    assert code == 0 and CSpaceMap.load(work / "m.cspace").shape == (16,), err


def closed_stdout(*args, env):
    """cspace-plan run with its standard output closed (``>&-``)."""
    return subprocess.run(
        ["sh", "-c", 'exec "$0" "$@" >&-', sys.executable, "-m", "cspace_planner.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )


def test_a_closed_stdout_drops_the_messages_and_dash_is_refused(tmp_path):
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    m = tmp_path / "m.cspace"
    assert (
        cli(
            "build", PLANAR, "--scene", "planar_maze", "--resolution", "16", "--quiet", "-o", str(m), env=env
        ).returncode
        == 0
    )
    res = closed_stdout("info", str(m), env=env)
    assert res.returncode == 0 and res.stderr == "" and res.stdout == "", res.stderr
    path = tmp_path / "p.json"
    res = closed_stdout(*PLANAR_QUERY, "--seed", "1", "-o", str(path), env=env)
    assert res.returncode == 0 and "error" not in res.stderr, res.stderr
    doc = json.loads(path.read_text())
    assert doc["certified"] and doc["joint_names"] == ["joint_1", "joint_2"]
    n_maps = len(list((tmp_path / "cache").rglob("*.cspace")))
    for argv in (
        PLANAR_QUERY + ["--resolution", "128", "-o", "-"],
        PLANAR_QUERY + ["--resolution", "128", "--html", "-"],
        ["build", PLANAR, "--scene", "planar_maze", "--resolution", "128", "-o", "-"],
    ):
        res = closed_stdout(*argv, env=env)
        assert res.returncode == 2 and "standard output is closed" in res.stderr, res.stderr
        assert res.stderr.startswith("error: ") and res.stderr.count("\n") == 1, res.stderr
    assert len(list((tmp_path / "cache").rglob("*.cspace"))) == n_maps  # refused before any map was built


def test_a_closed_stdout_through_main(tmp_path, capsys, monkeypatch):
    m = tmp_path / "m.cspace"
    assert (
        run(["build", PLANAR, "--scene", "planar_maze", "--resolution", "16", "--quiet", "-o", str(m)], capsys)[0] == 0
    )
    monkeypatch.setattr(sys, "stdout", None)
    assert main(["info", str(m)]) == 0
    assert main(["build", PLANAR, "--scene", "planar_maze", "--resolution", "16", "-o", "-"]) == 2
    monkeypatch.undo()
    assert "standard output is closed" in capsys.readouterr().err


def test_output_paths_are_resolved_before_any_work(tmp_path, capsys, private_cache):
    """A symlink is followed to its final target, whose folder must exist; an existing file must
    open for writing (/proc/version does not, even as root); a symlink loop is refused."""
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "missing" / "x.json")
    loop_a, loop_b = tmp_path / "loop_a", tmp_path / "loop_b"
    loop_a.symlink_to(loop_b)
    loop_b.symlink_to(loop_a)
    build = ["build", PLANAR, "--scene", "planar_maze", "--resolution", "16", "--quiet"]
    cases = [
        (PLANAR_QUERY + ["-o", str(dangling)], "does not exist"),
        (PLANAR_QUERY + ["--html", str(dangling)], "does not exist"),
        (build + ["-o", str(dangling)], str(tmp_path / "missing")),
        (PLANAR_QUERY + ["-o", "/proc/version"], "/proc/version is not writable"),
        (build + ["-o", "/proc/version"], "/proc/version is not writable"),
        (build + ["-o", str(loop_a)], "symbolic links"),
    ]
    for argv, words in cases:
        code, out, err = run(argv, capsys)
        assert code == 2 and words in err, (argv, err)
        one_error_line(err)
    assert not list(private_cache.glob("*.cspace"))  # no map was built
    assert dangling.is_symlink() and not (tmp_path / "missing").exists()
    # a symlink whose target's folder exists is written through
    (tmp_path / "real").mkdir()
    link = tmp_path / "link.cspace"
    link.symlink_to(tmp_path / "real" / "m.cspace")
    assert run(build + ["-o", str(link)], capsys)[0] == 0
    assert link.is_symlink() and CSpaceMap.load(tmp_path / "real" / "m.cspace").shape == (16, 16)


def test_two_values_that_print_alike_are_told_apart(tmp_path, capsys):
    m = tmp_path / "m.cspace"
    assert (
        run(
            [
                "build",
                PLANAR,
                "--scene",
                "planar_maze",
                "--resolution",
                "16",
                "--margin",
                "0.02",
                "--quiet",
                "-o",
                str(m),
            ],
            capsys,
        )[0]
        == 0
    )
    code, out, err = run(
        ["check", PLANAR, "--scene", "planar_maze", "--q", "0 0", "--map", str(m), "--margin", "0.0200000001"], capsys
    )
    assert code == 2 and "margin 0.02 m, asked for --margin 0.0200000001 m" in err, err
    arm6 = str(ROBOTS / "arm6.urdf")
    m6 = tmp_path / "arm6.cspace"
    assert (
        run(
            [
                "build",
                arm6,
                "--scene",
                "shelf",
                "--joints",
                "joint_1,joint_2,joint_3",
                "--fix",
                "joint_4=0.5",
                "--limit",
                "joint_2=-1:1",
                "--resolution",
                "16",
                "-o",
                str(m6),
                "--quiet",
            ],
            capsys,
        )[0]
        == 0
    )
    base = ["check", arm6, "--scene", "shelf", "--q", "0 0.2 0", "--map", str(m6)]
    code, out, err = run(base + ["--fix", "joint_4=0.5000001"], capsys)
    assert code == 2 and "locked at 0.5, asked for 0.5000001 (--fix)" in err, err
    code, out, err = run(base + ["--limit", "joint_2=-1:1.0000001"], capsys)
    assert code == 2 and "[-1, 1.0] of joint joint_2, asked for [-1, 1.0000001]" in err, err


def test_a_joint_both_active_and_fixed_says_how_to_lock_it(tmp_path, capsys):
    m = tmp_path / "m.cspace"
    assert (
        run(["build", PLANAR, "--scene", "planar_maze", "--resolution", "16", "--quiet", "-o", str(m)], capsys)[0] == 0
    )
    for argv in (
        ["check", PLANAR, "--scene", "planar_maze", "--q", "0", "--map", str(m), "--fix", "joint_1=0"],
        ["robot", "paper_arm", "--fix", "joint_1=4"],
    ):
        code, out, err = run(argv, capsys)
        assert code == 2 and "joint_1" in err and "--joints" in err and "out of --fix" in err, err
        one_error_line(err)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["check", PLANAR, "--scene", "planar_maze", "--no-map", "--q", "\u0661 0"], "--q"),  # ARABIC-INDIC DIGIT ONE
        (
            [
                "check",
                PLANAR,
                "--scene",
                "planar_maze",
                "--no-map",
                "--joints",
                "joint_1",
                "--q",
                "0",
                "--fix",
                "joint_2=\u0661",
            ],
            "--fix joint_2",
        ),
        (["check", PLANAR, "--scene", "planar_maze", "--no-map", "--q", "0 \uff11"], "--q"),  # FULLWIDTH DIGIT ONE
        (["check", PLANAR, "--scene", "planar_maze", "--no-map", "--q", "0 0", "--margin", "\u0661"], "--margin"),
        (["plan", PLANAR, "--scene", "planar_maze", "--start", "0 0", "--goal", "0 0", "--seed", "\u0661"], "--seed"),
        (["build", PLANAR, "--scene", "planar_maze", "--resolution", "\u0661\u0666"], "--resolution"),
        (
            ["build", PLANAR, "--scene", "planar_maze", "--resolution", "16", "--bin-budget", "\u0664\u0668"],
            "--bin-budget",
        ),
        (["build", PLANAR, "--scene", "planar_maze", "--margin", "1_0"], "--margin"),
    ],
)
def test_numbers_take_ascii_digits_only(argv, words, capsys, private_cache):
    code, out, err = run(argv, capsys)
    assert code == 2 and words in err, err
    one_error_line(err)
    assert not list(private_cache.glob("*.cspace"))


def test_a_path_file_must_be_a_bounded_regular_file(tmp_path, capsys):
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:  # sparse: no disk space taken
        fh.truncate(64 * 2**20 + 1)  # one byte over the limit
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    html = tmp_path / "v.html"
    code, out, err = run(["view", PLANAR, "--scene", "planar_maze", "--path", str(big), "--html", str(html)], capsys)
    assert code == 2 and str(big) in err and "64 MiB" in err, err
    one_error_line(err)

    def limited():  # an unbounded read fails here instead of taking the machine's memory
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))

    for source in ("/dev/zero", str(fifo)):  # a FIFO without a writer: refused, not waited on
        res = subprocess.run(
            [
                sys.executable,
                "-m",
                "cspace_planner.cli",
                "view",
                PLANAR,
                "--scene",
                "planar_maze",
                "--path",
                source,
                "--html",
                str(html),
            ],
            capture_output=True,
            text=True,
            timeout=120,
            preexec_fn=limited,
            env=dict(os.environ, XDG_CACHE_HOME=str(tmp_path)),
        )
        assert res.returncode == 2 and source in res.stderr and "not a regular file" in res.stderr, res.stderr
        assert res.stderr.count("\n") == 1
    assert not html.exists()


def test_check_on_six_joints_answers_from_a_level_tree_that_grows_in_the_cache(capsys, tmp_path, monkeypatch):
    """Six active joints: the map is a level tree (no --fix needed). A configuration the exact
    checker finds colliding is never free in it; the tree is cached as a format-4 file, reused
    and grown by the next query, and ``info`` reads it; --no-map gives the exact verdict alone."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    into_floor = "0.7 -1.3 0 -2.4 -0.1 0.2"  # the wrist in the floor: colliding
    code, out, err = run(["check", "arm6", "--scene", "shelf", "--q", into_floor], capsys)
    assert code == 0 and "exact: IN COLLISION" in out, (out, err)
    assert "map:   not free" in out and "level tree, built" in out, out
    (entry,) = tmp_path.rglob("*.cspace")
    assert entry.read_bytes()[10:14] == (4).to_bytes(4, "little")  # format version 4
    code, out, err = run(["check", "arm6", "--scene", "shelf", "--q", "0.1 0.2 0.3 0.1 0.5 0.2"], capsys)
    assert code == 0 and "level tree, reused" in out, (out, err)
    verdict = [line for line in out.splitlines() if line.startswith("map:")][0]
    if "exact: IN COLLISION" in out:
        assert "not free" in verdict
    code, out, err = run(["info", str(entry)], capsys)
    assert code == 0 and "format 4 (level tree)" in out and "levels 1-3 dense" in out, (out, err)
    assert "level 6 (joint_6)" in out
    code, out, err = run(["check", "arm6", "--scene", "shelf", "--q", "0 0 0 0 0 0", "--no-map"], capsys)
    assert code == 0 and "exact:" in out and "map:" not in out, err
