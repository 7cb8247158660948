"""Seeded plan() returns the paths it returned before its per-map set-up was cached.

The expected paths were computed by plan() as of commit 923b3a2 (every OMPL object and lookup
made afresh in each call) and are stored here as literals; each case is planned repeatedly, in
turn with the others and from several threads, so that what plan() keeps per map between calls
cannot change a result.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest
from conftest import ROBOTS, SCENES

from cspace_planner import load_robot, load_scene
from cspace_planner.engine.build import build_cspace
from cspace_planner.engine.cmap import CSpaceMap
from cspace_planner.planning.planner import plan

PI = math.pi


def wall_2d():
    free = np.ones((40, 40), bool)
    free[18:22, :] = False
    free[18:22, 30:34] = True
    return CSpaceMap(free, ["a", "b"], [-1, -1], [1, 1])


def wall_3d():
    free = np.ones((16, 16, 16), bool)
    free[7:9] = False
    free[7:9, 11:14, 2:5] = True
    return CSpaceMap(free, ["a", "b", "c"], [-1, -2, 0], [1, 2, 0.5])


def seam():
    free = np.ones((64, 20), bool)
    free[26:38, :] = False
    return CSpaceMap(free, ["th", "x"], [-PI, -1], [PI, 1], wrap=[True, False])


CASES = [  # (map, start, goal, plan keyword arguments)
    ("wall_2d", [-0.8, -0.8], [0.8, -0.8], dict(seed=1)),
    ("wall_2d", [-0.8, -0.8], [0.8, -0.8], dict(seed=2, planner="RRT", simplify=False)),
    ("wall_3d", [-0.8, -1.5, 0.1], [0.8, -1.5, 0.1], dict(seed=4)),
    ("seam", [-1.5, 0.0], [1.5, 0.2], dict(seed=5)),
    ("seam", [-1.5, 0.0], [1.5, 0.2], dict(seed=6, planner="BITstar")),
    ("seam", [-1.5, 0.0], [1.5, 0.2], dict(seed=7, planner="KPIECE1")),
    ("paper", [-0.63, 0.70, -1.73], [0.51, 0.66, -1.91], dict(seed=1)),
    ("paper", [1.14, 0.61, -1.23], [2.51, 1.11, -1.80], dict(seed=1)),
    ("paper", [-0.11, 1.60, -0.80], [0.11, 0.75, -0.82], dict(seed=1)),
    ("paper", [1.14, 0.61, -1.23], [2.51, 1.11, -1.80], dict(seed=3, planner="RRTstar")),
]


@pytest.fixture(scope="module")
def maps():
    paper = build_cspace(load_robot(ROBOTS / "paper_arm.urdf"), load_scene(SCENES / "paper_case.yaml"), resolution=96)
    return {"wall_2d": wall_2d(), "wall_3d": wall_3d(), "seam": seam(), "paper": paper}


def _check(result, expected):
    status, certified, formulation, path = expected
    assert (result.status, result.certified, result.formulation) == (status, certified, formulation)
    np.testing.assert_allclose(result.path, np.array(path), rtol=0, atol=1e-12)


def test_seeded_plans_repeat_the_pinned_paths(maps):
    for _ in range(3):  # the first round on fresh maps, then with whatever plan() kept
        for (name, start, goal, kw), expected in zip(CASES, EXPECTED):
            _check(plan(maps[name], start, goal, time_limit=5.0, **kw), expected)


def test_seeded_plans_repeat_the_pinned_paths_in_threads(maps):
    errors = []

    def run(order):
        try:
            for i in order:
                name, start, goal, kw = CASES[i]
                _check(plan(maps[name], start, goal, time_limit=5.0, **kw), EXPECTED[i])
        except Exception as exc:  # reported by the main thread
            errors.append(exc)

    n = len(CASES)
    threads = [threading.Thread(target=run, args=(order,)) for order in (range(n), range(n - 1, -1, -1), range(n))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors[0]


EXPECTED = [
    (
        "exact",
        True,
        "real_vector",
        [
            [-0.8, -0.8],
            [-0.1026326042971892, 0.5743668828935383],
            [0.1663988340572822, 0.4787640455084289],
            [0.8, -0.8],
        ],
    ),
    (
        "exact",
        True,
        "real_vector",
        [
            [-0.8, -0.8],
            [-0.6562471365815938, -0.7190789666069263],
            [-0.6452961071291218, -0.5299449971139107],
            [-0.5651956338514483, 0.030040640363241722],
            [-0.39057361727199746, 0.5680993279854435],
            [0.17445668896363165, 0.5953161065470446],
            [0.7382781140868002, 0.6412007507330825],
            [0.6204383731182254, 0.08792523577831846],
            [0.7325649543693142, -0.46653633166972663],
            [0.6675505584385384, -0.9037466496169875],
            [0.7275612374355374, -0.94114438507947],
            [0.8, -0.8],
        ],
    ),
    (
        "exact",
        True,
        "real_vector",
        [
            [-0.8, -1.5, 0.1],
            [-0.2542056955769849, 0.8219157645964685, 0.12680663498244726],
            [0.09887800447615591, 0.8360614742872823, 0.12665257036630526],
            [0.29802458548798444, 0.432604722903328, 0.12284596221464916],
            [0.8, -1.5, 0.1],
        ],
    ),
    (
        "exact",
        True,
        "so2",
        [
            [-1.5, 0.0],
            [-1.9930599192936058, -0.10670777910689991],
            [-4.783185307179586, 0.2],
        ],
    ),
    (
        "exact",
        True,
        "cover(1)",
        [
            [-1.5, 0.0],
            [-3.141592653589793, 0.1],
            [-4.783185307179586, 0.2],
        ],
    ),
    (
        "exact",
        True,
        "so2",
        [
            [-1.5, 0.0],
            [-2.1504370004308613, 0.12442093873940455],
            [-4.783185307179586, 0.2],
        ],
    ),
    (
        "exact",
        True,
        "real_vector",
        [
            [-0.63, 0.7, -1.73],
            [-0.4441229884240585, 0.7152248688323047, -1.292014627308478],
            [0.35310360503432625, 0.6142756695668214, -0.8939590774090851],
            [0.5030822132180431, 0.5894635162427124, -0.841894844301744],
            [0.6234326055565107, 0.5658016510012602, -0.8259422117673607],
            [0.7253176100729861, 0.5776841140799391, -1.1181783730786525],
            [0.6519391680384414, 0.6176839542775321, -1.5447690460050922],
            [0.51, 0.66, -1.91],
        ],
    ),
    (
        "exact",
        True,
        "real_vector",
        [
            [1.14, 0.61, -1.23],
            [1.4053914096340687, 1.0310804124157231, -2.1358786250585835],
            [0.8383027929556732, 2.2305681728672067, -2.3180032338338896],
            [0.7902076191727667, 2.50796111747892, -2.2791267389643632],
            [1.0449922373372442, 2.4858103409003265, -1.960148966198878],
            [1.1048400734763255, 2.4378369326023352, -1.9049371051576245],
            [2.085698523128877, 1.6623869107616276, -1.200134060425028],
            [2.1188982640961758, 1.6230806585667659, -1.236812034334529],
            [2.2303183522442396, 1.481158274658551, -1.3861276013771242],
            [2.51, 1.11, -1.8],
        ],
    ),
    (
        "exact",
        True,
        "real_vector",
        [
            [-0.11, 1.6, -0.8],
            [-1.1891334987824211, 1.563609133421649, -0.7372951474459282],
            [-1.6196987016108957, 1.2286647644795292, -0.9834090379815944],
            [-1.4020857477770425, 0.8813368288572774, -1.161258536133437],
            [-1.2183224105067123, 0.7530111212637253, -1.1926107390354137],
            [0.11, 0.75, -0.82],
        ],
    ),
    (
        "exact",
        True,
        "real_vector",
        [
            [1.14, 0.61, -1.23],
            [0.7072723425028447, 0.6310621020098073, -0.9375180366077869],
            [-1.2986960822652929, -0.0782830095593744, 0.772846048434302],
            [-1.594113013275457, -0.26757110218982094, 1.7071433457262644],
            [-1.0846774185246078, -0.1234917551165794, 2.561957124868231],
            [0.05093070919842502, 0.2630458907634869, 2.3844926273664653],
            [0.8665884904745609, 0.5045225986549489, 2.189748652545607],
            [1.3412828276954514, 0.643345730214278, 1.9472153036025577],
            [2.108649015676961, 0.9742042850579882, 0.5020196762168038],
            [2.51, 1.11, -1.8],
        ],
    ),
]
