"""Planning on a real robot's certified map: every planner, every path checked by ExactChecker."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

from conftest import ROBOTS, SCENES
from cspace_planner import load_robot, load_scene
from cspace_planner.engine import build_cspace
from cspace_planner.exact import ExactChecker
from cspace_planner.planning import PLANNERS, plan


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
    done = 0
    for start in lonely[:6]:
        try:
            r = plan(cmap, start, goal, time_limit=5.0, seed=1, exact=exact)
        except Exception:
            continue  # no certified cell reachable from this one: an error, never a wrong path
        if r.status == "exact":
            assert "start" in r.meta["attached"] and r.certified
            assert not exact.in_collision_batch(dense(r.path, chain)).any()
            done += 1
    assert done >= 2


def _stat(pid) -> list[str] | None:
    """The fields of /proc/<pid>/stat after the command name (state, parent, ...), or None."""
    try:
        with open("/proc/%s/stat" % pid) as f:
            stat = f.read()
    except OSError:
        return None
    return stat[stat.rindex(")") + 2:].split()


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
    proc = subprocess.Popen([sys.executable, "-m", "cspace_planner.cli", "plan", str(ROBOTS / "planar_2r.urdf"),
                             "--scene", str(SCENES / "planar_maze.yaml"), "--query", "2r_elbow_flip_under_wall_north",
                             "--resolution", "128", "--view"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, start_new_session=True,  # its own process group, as in a terminal
                            preexec_fn=_terminal_signals)
    servers = []
    try:
        url = None
        deadline = time.time() + 120
        while time.time() < deadline and url is None:
            line = proc.stdout.readline()
            if not line:
                break
            if "http://" in line:
                url = line[line.index("http://"):].split()[0]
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
