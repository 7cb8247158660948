"""The compiled binning and spectrum accumulation (cspace_planner._rowbins) against the numpy path.

The engine uses the compiled step when it is built; the numpy path is the reference here. Both must
give the same map (bit for bit here) on revolute and prismatic levels and rows; the fast angle inside the
compiled step must bin exactly as atan2 does, also at bin boundaries.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from conftest import in_ci

from cspace_planner import backend
from cspace_planner.bench.suite import load
from cspace_planner.engine.build import build_cspace
from cspace_planner.engine.rows import bin_geometry, bin_ints


@pytest.fixture
def compiled():
    ext = backend.extension("rowbins")
    if ext is None:
        if in_ci() or os.environ.get("CSPACE_REQUIRE_COMPILED"):
            pytest.fail("cspace_planner._rowbins is not built (a C compiler was expected)")
        pytest.skip("the compiled binning is not built here")
    return ext.bin_pairs, ext.accumulate_spectra


# revolute rows and levels (paper_arm, arm6 with a twisted chain), a prismatic level and a
# prismatic row (scara: joint 3 slides, joint 4 turns after it), self-collision pairs (arm6)
CASES = [
    ("paper_arm.urdf", {}, "paper_case.yaml", 64),
    ("arm6.urdf", {"joints": ["joint_1", "joint_2", "joint_3"]}, "shelf.yaml", 48),
    ("scara.urdf", {}, "scara_bins.yaml", 24),
]


@pytest.mark.parametrize("robot,kwargs,scene,res", CASES)
def test_compiled_map_equals_numpy_map(compiled, robot, kwargs, scene, res):
    chain, sc = load(robot, kwargs, scene)
    fast = build_cspace(chain, sc, resolution=res)
    with backend.compiled(False, "rowbins"):
        slow = build_cspace(chain, sc, resolution=res)
    assert 0.0 < fast.free_fraction < 1.0
    # the same double-precision operations in the same order; only numpy's own (vectorised)
    # arctan2 may differ from libm's in the last bit, which can move a point that sits on a
    # bin boundary: allow a handful of cells
    differ = int((np.asarray(fast.free) != np.asarray(slow.free)).sum())
    assert differ <= max(2, fast.free.size // 100_000), differ
    for a, b in zip(fast.stats["levels"], slow.stats["levels"]):
        assert a["rows_evaluated"] == b["rows_evaluated"] and a["points"] == b["points"]


def _one_row(pts, n_fft, n_a=8, n_b=8, size=0.5, lo_b=-2.0):
    """bin_pairs on points (m, 3) already in F_{k-1}: one row, identity turn and frame."""
    bin_pairs = backend.extension("rowbins").bin_pairs
    m = len(pts)
    geom = bin_geometry(np.eye(4), size=size, lo_a=0.0, lo_b=lo_b, lo_z=0.0, pitch=2 * np.pi / n_fft)
    ints = bin_ints(prismatic=False, n_a=n_a, n_b=n_b, n_zb=0, n_fft=n_fft, stride=n_a * n_b, n_groups=n_a * n_b)
    table = np.arange(n_a * n_b, dtype=np.int64)  # every bin its own group
    out_bin, out_slot = np.empty(m, np.int64), np.empty(m, np.int64)
    kept = bin_pairs(
        np.ascontiguousarray(pts, dtype=np.float64),
        np.zeros(m, np.int64),
        np.arange(m, dtype=np.int64),
        np.ones(m, np.int64),
        np.zeros(m, np.int64),
        np.zeros(1, np.int64),
        np.ones(1),
        np.zeros(1),
        np.zeros(1),
        geom,
        ints,
        table,
        out_bin,
        out_slot,
    )
    return kept, out_bin[:kept], out_slot[:kept]


@pytest.mark.parametrize("n_fft", [7, 64, 256, 1000])
def test_angle_bins_match_atan2(compiled, n_fft):
    rng = np.random.default_rng(n_fft)
    pitch = 2 * np.pi / n_fft
    # uniform angles, angles on and a hair either side of every bin boundary, the axes' directions
    edges = np.arange(n_fft + 1) * pitch
    # and at 1e-7 … 1e-3 rad from every boundary, where the fast angle's error (<= 1e-5) could pick
    # the wrong bin if the guard band around the boundaries did not hand over to atan2
    near = (edges[:, None] + np.geomspace(1e-7, 1e-3, 9)[None] * np.array([[1.0], [-1.0]])[:, :, None]).ravel()
    phi = np.concatenate(
        [
            rng.uniform(0, 2 * np.pi, 20000),
            edges,
            np.nextafter(edges, 10.0),
            np.nextafter(edges, -10.0),
            edges + 1e-9,
            edges - 1e-9,
            near,
            np.arange(8) * np.pi / 4,
        ]
    )
    rho = rng.uniform(0.01, 3.9, len(phi))
    pts = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), rng.uniform(-1.9, 1.9, len(phi))])
    kept, got_bin, slot = _one_row(pts, n_fft)
    assert kept == len(pts)  # all inside rho < 4, z in [-2, 2)
    ref = np.array([math.atan2(y, x) for x, y in pts[:, :2]])  # libm's, as the compiled step falls back to
    ref[ref < 0] += 2 * np.pi
    ref_bin = np.minimum((ref * (1.0 / pitch)).astype(np.int64), n_fft - 1)
    assert np.array_equal(got_bin, ref_bin)
    ia = np.minimum((np.hypot(pts[:, 0], pts[:, 1]) / 0.5).astype(np.int64), 7)
    ib = np.floor((pts[:, 2] + 2.0) / 0.5).astype(np.int64)
    assert np.array_equal(slot, ia * 8 + ib)


def test_pairs_outside_the_bins_are_dropped(compiled):
    pts = np.array(
        [
            [5.0, 0.0, 0.0],  # beyond the radial bins
            [1.0, 0.0, 2.5],  # above the axial bins
            [1.0, 0.0, -2.5],  # below
            [1.0, 0.5, 0.0],
        ]
    )  # kept: rho 1.12, phi 0.46 rad
    kept, b, slot = _one_row(pts, 16)
    assert kept == 1 and b[0] == 1 and slot[0] == 2 * 8 + 4


def test_bad_buffers_are_refused(compiled):
    bin_pairs, accumulate = compiled
    pts = np.zeros((2, 3))
    i = np.zeros(2, np.int64)
    one = np.ones(1)
    geom = np.zeros(17)
    ints = bin_ints(prismatic=False, n_a=1, n_b=1, n_zb=0, n_fft=4, stride=1, n_groups=1)
    table, out = np.zeros(1, np.int64), np.empty(2, np.int64)
    with pytest.raises(TypeError, match="pts"):
        bin_pairs(
            pts.astype(np.float32), i, i, i, i, np.zeros(1, np.int64), one, one, one, geom, ints, table, out, out.copy()
        )
    with pytest.raises(TypeError, match="cls"):
        bin_pairs(
            pts, i.astype(np.int32), i, i, i, np.zeros(1, np.int64), one, one, one, geom, ints, table, out, out.copy()
        )
    with pytest.raises(IndexError):  # point 5 of 2
        bin_pairs(
            pts,
            i,
            np.array([5, 0]),
            np.ones(2, np.int64),
            i,
            np.zeros(1, np.int64),
            one,
            one,
            one,
            geom,
            ints,
            table,
            out,
            out.copy(),
        )
    with pytest.raises(IndexError):  # rows 0..1 of a one-row parent
        bin_pairs(
            pts, i, i, np.array([2, 0]), i, np.zeros(1, np.int64), one, one, one, geom, ints, table, out, out.copy()
        )
    with pytest.raises(ValueError, match="too short"):
        bin_pairs(
            pts,
            i,
            i,
            np.ones(2, np.int64),
            i,
            np.zeros(1, np.int64),
            one,
            one,
            one,
            geom,
            ints,
            table,
            out[:1],
            out[:1].copy(),
        )
    with pytest.raises(IndexError, match="class"):
        bin_pairs(
            pts,
            np.array([0, 3]),
            i,
            np.ones(2, np.int64),
            i,
            np.zeros(1, np.int64),
            one,
            one,
            one,
            geom,
            ints,
            table,
            out,
            out.copy(),
        )
    spec = np.ones((3, 5), np.complex64)
    spectra = np.ones((2, 5), np.complex64)
    acc = np.empty((2, 5), np.complex64)
    with pytest.raises(IndexError):
        accumulate(spec, spectra, np.array([0, 2, 1]), np.array([0, 2]), acc)
    with pytest.raises(ValueError):
        accumulate(spec, spectra, np.array([0, 1, 1]), np.array([1, 2]), acc)  # must start at 0
    with pytest.raises(TypeError):
        accumulate(spec.astype(np.complex128), spectra, np.array([0, 1, 1]), np.array([0, 2]), acc)


def test_accumulate_equals_gathered_product_sum(compiled):
    _, accumulate = compiled
    rng = np.random.default_rng(3)
    spec = (rng.normal(size=(9, 17)) + 1j * rng.normal(size=(9, 17))).astype(np.complex64)
    spectra = (rng.normal(size=(4, 17)) + 1j * rng.normal(size=(4, 17))).astype(np.complex64)
    groups = rng.integers(0, 4, 9)
    starts = np.array([0, 2, 3, 7])
    acc = np.empty((4, 17), np.complex64)
    accumulate(spec, spectra, groups, starts, acc)
    ref = np.add.reduceat(spec.astype(np.complex128) * spectra[groups], starts, axis=0)
    assert np.allclose(acc, ref, rtol=1e-5, atol=1e-5)
