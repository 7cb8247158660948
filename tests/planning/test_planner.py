"""Planning on a real robot's certified map: every planner, every path checked by ExactChecker."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest
from conftest import ROBOTS, SCENES

from cspace_planner import PlanningError, load_robot, load_scene
from cspace_planner.collision.exact import ExactChecker
from cspace_planner.engine.build import build_cspace
from cspace_planner.planning.planner import PLANNERS, plan


def dense(path, chain, frac=0.005):
    """The path interpolated in steps of at most ``frac`` of every joint range."""
    out = [path[:1]]
    span = chain.upper - chain.lower
    for a, b in zip(path[:-1], path[1:]):
        n = int(np.ceil(np.max(np.abs(b - a) / (frac * span)))) + 1
        out.append(a + np.linspace(0, 1, n)[1:, None] * (b - a))
    return np.vstack(out)


@pytest.fixture(scope="module")
def problem():
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    scene = load_scene(SCENES / "paper_case.yaml")
    cmap = build_cspace(chain, scene, resolution=96)
    return chain, scene, cmap, ExactChecker(chain, scene)


@pytest.mark.parametrize("name", PLANNERS)
def test_every_planner_returns_an_exactly_collision_free_path(name, problem):
    chain, scene, cmap, exact = problem
    q = scene.query("around_the_pillar")
    r = plan(cmap, q.start, q.goal, planner=name, time_limit=10.0, seed=5, exact=exact)
    assert r.status == "exact" and r.certified, (name, r.status, r.reason)
    np.testing.assert_allclose(r.path[0], q.start, atol=1e-9)
    np.testing.assert_allclose(r.path[-1], q.goal, atol=1e-9)
    assert not exact.in_collision_batch(dense(r.path, chain)).any()


def test_attached_endpoints_are_exactly_collision_free(problem):
    chain, scene, cmap, exact = problem
    rng = np.random.default_rng(3)
    Q = chain.sample(3000, rng)
    lonely = Q[~cmap.is_free_batch(Q) & (np.array([exact.distance(x) for x in Q]) > 0.04)]
    goal = scene.query("around_the_pillar").goal
    assert len(lonely) >= 6
    outcomes = []
    for start in lonely[:6]:
        try:
            r = plan(cmap, start, goal, time_limit=5.0, seed=1, exact=exact)
        except PlanningError as exc:  # no certified cell reachable from this one: an error, never a wrong path
            assert re.match(
                r"start \[.*\] is collision-free \(clearance [0-9.]+ m\) but no certified-free cell "
                r"nearby can be reached by a certified straight motion",
                str(exc),
            ), exc
            outcomes.append("refused")
            continue
        assert "start" in r.meta["attached"], r.meta
        if r.status == "infeasible":  # attached to a cell of another component than the goal's
            assert len(r.path) == 0 and not r.certified
        else:
            assert r.status == "exact" and r.certified, (r.status, r.reason)
            np.testing.assert_array_equal(r.path[0], start)
            assert not exact.in_collision_batch(dense(r.path, chain)).any()
        outcomes.append(r.status)
    assert outcomes.count("exact") >= 2, outcomes


def _stat(pid) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command name (state, parent, ...), or None."""
    try:
        with open("/proc/%s/stat" % pid) as f:
            stat = f.read()
    except OSError:
        return None
    return stat[stat.rindex(")") + 2 :].split()


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (Linux /proc)."""
    return [int(e) for e in os.listdir("/proc") if e.isdigit() and (_stat(e) or [None, None])[1] == str(pid)]


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie, exited but not yet reaped, does not count)."""
    fields = _stat(pid)
    return fields is not None and fields[0] != "Z"


def _terminal_signals():
    # a shell without job control starts background jobs with SIGINT ignored, and the child would
    # inherit that (it is how this suite often runs: then no Ctrl-C could reach the CLI); a terminal
    # starts a foreground command with the default disposition
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("how", ["ctrl_c", "sigterm"])
def test_cli_view_serves_until_interrupted(tmp_path, how):
    """The CLI serves until Ctrl-C (SIGINT to its process group, as a terminal sends it) or a
    plain ``kill`` (SIGTERM to the CLI alone), then exits by itself with code 0, and meshcat's
    server, which runs in a session of its own where neither signal reaches it, is gone too."""
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cspace_planner.cli",
            "plan",
            str(ROBOTS / "planar_2r.urdf"),
            "--scene",
            str(SCENES / "planar_maze.yaml"),
            "--query",
            "2r_elbow_flip_under_wall_north",
            "--resolution",
            "128",
            "--view",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,  # its own process group, as in a terminal
        preexec_fn=_terminal_signals,
    )
    servers = []
    try:
        url = None
        deadline = time.time() + 120
        while time.time() < deadline and url is None:
            line = proc.stdout.readline()
            if not line:
                break
            if "http://" in line:
                url = line[line.index("http://") :].split()[0]
        assert url, "no viewer URL printed"
        body = urllib.request.urlopen(url, timeout=20).read()
        assert b"meshcat" in body.lower() or b"<html" in body.lower()
        servers = [c for c in _children(proc.pid) if _alive(c)]
        assert servers, "no meshcat server process under the CLI"
        if how == "ctrl_c":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            os.kill(proc.pid, signal.SIGTERM)
        try:
            code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pytest.fail("the CLI did not exit within 30 s of %s" % how)
        assert code == 0, proc.stderr.read()
        deadline = time.time() + 10
        while time.time() < deadline and any(map(_alive, servers)):
            time.sleep(0.1)
        assert not any(map(_alive, servers)), "meshcat's server outlived the CLI"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for pid in servers:  # nothing the test started outlives it
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    err = proc.stderr.read()
    assert "Traceback" not in err and "leaked" not in err


# -- inputs that must be refused -------------------------------------------------------


@pytest.fixture(scope="module")
def small():
    """paper_arm x paper_case at 32 cells per joint (self-collision on, margin 0)."""
    chain = load_robot(ROBOTS / "paper_arm.urdf")
    scene = load_scene(SCENES / "paper_case.yaml")
    return chain, scene, build_cspace(chain, scene, resolution=32)


def _free_pair(cmap):
    """Two certified-free cell centres in the largest face-connected component, far apart."""
    from cspace_planner.planning.components import free_components

    comp = free_components(cmap)
    labels = comp.merged[comp.labels]
    labels[~cmap.free] = -1
    big = np.bincount(labels[labels >= 0]).argmax()
    cells = np.argwhere(labels == big)
    return cmap.cell_center(tuple(cells[0])), cmap.cell_center(tuple(cells[-1]))


def test_an_exact_checker_for_other_settings_is_refused(small):
    from dataclasses import replace

    from cspace_planner import PlanningError
    from cspace_planner.engine.cmap import CSpaceMap
    from cspace_planner.model.scene import Scene

    chain, scene, cmap = small
    start, goal = _free_pair(cmap)
    # the matching checker plans (the control: every refusal below is the checker's doing)
    assert plan(cmap, start, goal, seed=1, exact=ExactChecker(chain, scene)).status == "exact"

    def refused(exact, pattern, m=cmap):
        with pytest.raises(PlanningError, match=pattern):
            plan(m, start, goal, seed=1, exact=exact)

    empty = Scene(obstacles=(), queries=(), source=None)
    refused(
        ExactChecker(chain, empty),
        r"does not match the map: scene \(scene_digest\): the map's %s\.\.\., "
        r"the checker's %s\.\.\." % (scene.digest()[:16], empty.digest()[:16]),
    )
    refused(ExactChecker(chain, scene, self_collision=False), "self-collision: the map's on, the checker's off")
    refused(
        ExactChecker(chain, scene, allowed_pairs=[("base_link", "link_2")]),
        r"self-collision pairs \(allowed pairs / SRDF, rules_digest\)",
    )
    refused(
        ExactChecker(chain, scene, padding=0.05),
        r"margin \(the checker's padding\): the map's 0\.0 m, "
        r"the checker's 0\.05 m",
    )
    narrow = load_robot(ROBOTS / "paper_arm.urdf", limits={"joint_2": (-1.0, 1.0)})
    refused(
        ExactChecker(narrow, scene),
        r"limits of joint 'joint_2': the map's \[-3\.14159.*\], the checker's "
        r"\[-1\.0, 1\.0\]",
    )
    locked = load_robot(ROBOTS / "paper_arm.urdf", joints=["joint_1", "joint_2"], fixed={"joint_3": 0.5})
    refused(
        ExactChecker(locked, scene),
        "does not match the map: joints: the map's joint_1, joint_2, joint_3, the checker's joint_1, joint_2$",
    )
    # the same joints and limits, another model (the map's recorded robot hash differs)
    base = chain.base.copy()
    base[2, 3] += 0.01
    moved = replace(chain, base=base)
    refused(
        ExactChecker(moved, scene),
        r"robot model \(robot_digest\): the map's %s\.\.\., the checker's "
        r"%s\.\.\." % (chain.digest()[:16], moved.digest()[:16]),
    )

    # maps that record other settings than the checker's
    def variant(**meta):
        return CSpaceMap(
            cmap.free, cmap.joint_names, cmap.lower, cmap.upper, wrap=cmap.wrap, meta={**cmap.meta, **meta}
        )

    refused(
        ExactChecker(chain, scene), "self-collision: the map's off, the checker's on", variant(self_collision=False)
    )
    refused(
        ExactChecker(chain, scene),
        r"margin \(the checker's padding\): the map's 0\.02 m, the checker's 0\.0 m",
        variant(margin=0.02),
    )
    refused(
        ExactChecker(chain, scene),
        "locked joint 'gripper': the map's 0.5, the checker's none",
        variant(locked={"gripper": 0.5}),
    )


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_endpoints_and_budgets_are_refused(small, bad):
    from cspace_planner import PlanningError

    chain, scene, cmap = small
    start, goal = _free_pair(cmap)
    exact = ExactChecker(chain, scene)
    for k in range(chain.n):
        q = start.copy()
        q[k] = bad
        for ex in (None, exact):
            with pytest.raises(
                PlanningError, match="start: joint '%s' = %r is not finite" % (chain.joint_names[k], bad)
            ):
                plan(cmap, q, goal, exact=ex)
            with pytest.raises(
                PlanningError, match="goal: joint '%s' = %r is not finite" % (chain.joint_names[k], bad)
            ):
                plan(cmap, start, q, exact=ex)
    for t in (bad, 0.0, -1.0, 1e10, "5", True, None):  # OMPL stops at once ("Timeout") on inf and 1e10 s
        with pytest.raises(PlanningError, match="time_limit must be a finite number of seconds"):
            plan(cmap, start, goal, time_limit=t)
    for seed in (1.5, "3", True, bad):
        with pytest.raises(PlanningError, match="seed must be an integer"):
            plan(cmap, start, goal, seed=seed)
    assert plan(cmap, start, goal, seed=np.int64(3), time_limit=np.float64(2.0)).status == "exact"


def test_seeded_plans_are_reproducible_under_threads(small):
    """Seeded plans run from 4 threads at once, among unseeded ones, give exactly the paths
    they give one at a time (plan() holds one lock from seeding to simplification)."""
    import random
    from concurrent.futures import ThreadPoolExecutor

    _, _, cmap = small
    start, goal = _free_pair(cmap)
    jobs = [
        (name, seed)
        for name in ("RRTConnect", "RRT", "KPIECE1", "LBKPIECE1", "BITstar", "RRTstar")
        for seed in range(1, 7)
    ]

    def run(job):
        r = plan(cmap, start, goal, planner=job[0], seed=job[1], time_limit=20.0)
        assert r.status == "exact" and r.certified, (job, r.status, r.reason)
        return r.path

    alone = {job: run(job) for job in jobs}
    # the seeds matter (else equal paths would prove nothing)
    assert len({alone[(n, s)].tobytes() for n, s in jobs if n == "RRT"}) > 3
    mixed = jobs + [(name, None) for name in ("RRT", "RRTConnect", "KPIECE1")] * 4
    random.Random(5).shuffle(mixed)
    with ThreadPoolExecutor(4) as pool:
        together = dict(zip(mixed, pool.map(run, mixed)))
    differ = [job for job in jobs if not np.array_equal(together[job], alone[job])]
    assert not differ, "%d of %d seeded plans differ under threads: %s" % (len(differ), len(jobs), differ)


def test_a_map_whose_bits_lie_is_caught_by_the_exact_checker(problem):
    """A map that claims free cells the robot collides in (here: every cell of the real map's grid
    marked free, its recorded robot and scene kept, as a resealed forged file would read) never
    yields a certified path when plan() has the exact checker: the path is re-checked densely and
    the map refused (MapError); the real map's path passes the same check."""
    from cspace_planner import MapError
    from cspace_planner.engine.cmap import CSpaceMap
    from cspace_planner.planning.planner import first_collision

    chain, scene, cmap, exact = problem
    q = scene.query("around_the_pillar")
    forged = CSpaceMap(
        np.ones(cmap.shape, bool), cmap.joint_names, cmap.lower, cmap.upper, wrap=cmap.wrap, meta=cmap.meta
    )
    unchecked = plan(forged, q.start, q.goal, seed=1)  # without the checker the map's word is all there is
    assert unchecked.certified and first_collision(exact, unchecked.path) is not None
    with pytest.raises(MapError, match="certifies a path that the exact checker finds colliding"):
        plan(forged, q.start, q.goal, seed=1, exact=exact)
    padded = ExactChecker(chain, scene, padding=0.01)  # the dense check leaves the padding out
    margin_map = CSpaceMap(
        cmap.free, cmap.joint_names, cmap.lower, cmap.upper, wrap=cmap.wrap, meta={**cmap.meta, "margin": 0.01}
    )
    for m, checker in ((cmap, exact), (margin_map, padded)):
        r = plan(m, q.start, q.goal, seed=1, exact=checker)
        assert r.certified and first_collision(exact, r.path) is None


def test_plan_refuses_a_resealed_map_file_whose_bits_lie(problem, tmp_path, capsys, monkeypatch):
    """The command line too: a map file written anew with every cell marked free (a well-formed
    file: the checksum cannot tell a deliberate edit) exits 2 with one error line, never
    `certified yes`."""
    from cspace_planner.cli.main import main
    from cspace_planner.engine.cmap import CSpaceMap

    chain, scene, cmap, exact = problem
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    forged = CSpaceMap(
        np.ones(cmap.shape, bool), cmap.joint_names, cmap.lower, cmap.upper, wrap=cmap.wrap, meta=cmap.meta
    )
    forged.save(tmp_path / "forged.cspace")
    code = main(
        [
            "plan",
            str(ROBOTS / "paper_arm.urdf"),
            "--scene",
            str(SCENES / "paper_case.yaml"),
            "--query",
            "around_the_pillar",
            "--map",
            str(tmp_path / "forged.cspace"),
            "--seed",
            "1",
            "-o",
            str(tmp_path / "path.json"),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 2 and "certified yes" not in out and not (tmp_path / "path.json").exists()
    assert err.startswith("error: map ") and "finds colliding" in err and err.count("\n") == 1, err
