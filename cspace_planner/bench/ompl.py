"""Benchmarks of the OMPL adapter: cost per state check and per motion check.

Pure functions returning numbers (medians over interleaved repeats, ratios
against baselines measured in the same run); nothing is printed. OMPL objects
are created inside the functions and released before they return.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
from ompl import base as ob

from ..planning.ompl_adapter import (
    CSpaceMotionValidator,
    CSpaceValidityChecker,
    joint_info,
    q_to_state,
    state_slots,
    state_space,
    validity_function,
)


class _Empty(ob.StateValidityChecker):
    """The floor: a Python checker subclass that does nothing."""

    def isValid(self, state):
        return True


class _EmptyMotion(ob.MotionValidator):
    """The floor for motions: a Python motion validator subclass that does nothing."""

    def checkMotion(self, s1, s2):
        return True


def _random_q(cmap, m: int, rng: np.random.Generator) -> np.ndarray:
    _, lower, upper, wrap = joint_info(cmap)
    lo = np.where(wrap, -math.pi, lower)
    hi = np.where(wrap, math.pi, upper)
    return rng.uniform(lo, hi, size=(m, len(lower)))


def _loop(fn, states, n_calls: int) -> float:
    """Seconds per call of ``fn(state)`` over ``states``, about ``n_calls`` calls."""
    k = max(1, n_calls // len(states))
    t0 = time.perf_counter()
    for _ in range(k):
        for s in states:
            fn(s)
    return (time.perf_counter() - t0) / (k * len(states))


def _loop2(fn, pairs, n_calls: int) -> float:
    k = max(1, n_calls // len(pairs))
    t0 = time.perf_counter()
    for _ in range(k):
        for a, b in pairs:
            fn(a, b)
    return (time.perf_counter() - t0) / (k * len(pairs))


def _array_checker(slots, fn):
    """An OMPL callable checker that builds the (n,) joint-value array and calls ``fn``."""

    def check(s):
        return bool(fn(np.array([s[i] if c is None else (s[c].value if so2 else s[c][i]) for c, i, so2 in slots])))

    return check


def bench_validity(
    cmap,
    n_calls: int = 1_000_000,
    *,
    validity_fn=None,
    n_calls_fn: int = 20_000,
    repeats: int = 7,
    n_states: int = 1000,
    seed: int = 0,
) -> dict:
    """Cost of one state check through ``si.isValid``, µs, on the same random states.

    cmap : CSpaceMap
    n_calls : calls per timing of the Python loop (about 1e6 for stable numbers)
    validity_fn : optional callable ``(n,) float -> bool`` (True when free), or an object
        with ``in_collision(q)`` such as an ``ExactChecker``; measured as a plain OMPL
        callable that builds the joint-value array from the state
    n_calls_fn : calls per timing of ``validity_fn`` (it is usually much slower)
    repeats : interleaved repeats; medians are reported (ratios: the median over repeats of
        the ratio within a repeat, robust to a machine whose speed drifts)
    returns dict with, in µs per call: ``floor_us`` (empty Python subclass),
        ``lambda_us`` (``lambda s: True``), ``cspace_us`` (CSpaceValidityChecker),
        ``plain_us`` (the same test as a plain function, :func:`validity_function`),
        ``fn_us`` (validity_fn, if given), ``loop_us`` (the Python loop itself); ratios
        ``ratio`` = cspace/floor and ``ratio_net`` = the same with the loop subtracted,
        ``fn_ratio``; and the C++-driven figures from ``si.probabilityOfValidState``
        (OMPL samples a state and checks it): ``cpp_sample_us`` (with OMPL's C++
        all-valid checker), ``cpp_floor_us``, ``cpp_cspace_us``, ``cpp_plain_us``,
        ``cpp_ratio_net`` = (cspace - sample) / (floor - sample) and ``cpp_plain_ratio_net``;
        ``plain_ratio`` = plain / floor.
    """
    rng = np.random.default_rng(seed)
    Q = _random_q(cmap, n_states, rng)
    space = state_space(cmap)
    si = ob.SpaceInformation(space)
    checker = CSpaceValidityChecker(si, cmap)
    plain = validity_function(si, cmap)
    empty = _Empty(si)
    lam = lambda s: True  # noqa: E731
    if validity_fn is not None and hasattr(validity_fn, "in_collision"):  # e.g. an ExactChecker
        exact = validity_fn
        validity_fn = lambda q: not exact.in_collision(q)  # noqa: E731
    fn_checker = None if validity_fn is None else _array_checker(state_slots(space), validity_fn)
    si.setStateValidityChecker(empty)
    si.setup()
    states = [q_to_state(space, q) for q in Q]
    is_valid = si.isValid
    res = {
        k: []
        for k in (
            "floor",
            "lambda",
            "cspace",
            "plain",
            "fn",
            "loop",
            "cpp_sample",
            "cpp_floor",
            "cpp_cspace",
            "cpp_plain",
        )
    }
    cpp_n = max(1000, n_calls // 5)
    allvalid = ob.AllValidStateValidityChecker(si)
    for _ in range(repeats):
        res["loop"].append(_loop(id, states, n_calls))
        for key, chk in (("floor", empty), ("lambda", lam), ("cspace", checker), ("plain", plain)):
            si.setStateValidityChecker(chk)
            res[key].append(_loop(is_valid, states, n_calls))
            t0 = time.perf_counter()
            if key != "lambda":
                si.probabilityOfValidState(cpp_n)
                res["cpp_" + key].append((time.perf_counter() - t0) / cpp_n)
        si.setStateValidityChecker(allvalid)
        t0 = time.perf_counter()
        si.probabilityOfValidState(cpp_n)
        res["cpp_sample"].append((time.perf_counter() - t0) / cpp_n)
        if fn_checker is not None:
            si.setStateValidityChecker(fn_checker)
            res["fn"].append(_loop(is_valid, states, n_calls_fn))
    si.setStateValidityChecker(lam)  # drop our Python checkers before the OMPL objects go
    out = {
        "n_calls": n_calls,
        "repeats": repeats,
        "ndim": cmap.ndim,
        "shape": tuple(cmap.shape),
        "wrap": tuple(bool(w) for w in cmap.wrap),
    }
    for k, v in res.items():
        if v:
            out[k + "_us"] = statistics.median(v) * 1e6

    def ratio(num, den, base=None):  # median over repeats of the ratio measured in the same repeat
        sub = res[base] if base else [0.0] * len(res[num])
        return statistics.median([(x - z) / (y - z) for x, y, z in zip(res[num], res[den], sub)])

    out["ratio"] = ratio("cspace", "floor")
    out["ratio_net"] = ratio("cspace", "floor", "loop")
    out["plain_ratio"] = ratio("plain", "floor")
    out["cpp_ratio_net"] = ratio("cpp_cspace", "cpp_floor", "cpp_sample")
    out["cpp_plain_ratio_net"] = ratio("cpp_plain", "cpp_floor", "cpp_sample")
    if res["fn"]:
        out["fn_ratio"] = ratio("fn", "floor")
    return out


def bench_motion(cmap, n_calls: int = 20_000, *, repeats: int = 5, n_pairs: int = 500, seed: int = 0) -> dict:
    """Cost of one ``checkMotion`` through ``si.checkMotion``, µs, by motion length.

    Motions start at random states and move by ``c`` cell widths along a random
    direction, for c in 0.3 (mostly within one cell), 3, 10 and 30 cells, and between
    two independent random states ("random"). Lengths are clipped to the limits.
    returns dict: per kind ``<kind>_us`` (median µs per call), ``<kind>_cells`` (mean
        cell widths moved, summed over joints: about the boundaries crossed), ``<kind>_valid``
        (fraction accepted); ``floor_us`` (an empty Python MotionValidator subclass).
    """
    rng = np.random.default_rng(seed)
    _, lower, upper, wrap = joint_info(cmap)
    space = state_space(cmap)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: True)
    mv = CSpaceMotionValidator(si, cmap)
    si.setMotionValidator(mv)
    si.setup()
    cell = np.asarray(cmap.cell_size, dtype=float)
    kinds = {}
    for c in (0.3, 3.0, 10.0, 30.0, None):
        q0 = _random_q(cmap, n_pairs, rng)
        if c is None:
            q1 = _random_q(cmap, n_pairs, rng)
            name = "random"
        else:
            v = rng.normal(size=q0.shape)
            v /= np.linalg.norm(v, axis=1, keepdims=True)
            q1 = q0 + c * v * cell
            q1 = np.where(wrap, q1, np.clip(q1, lower, upper))
            name = "cells_%g" % c
        d = np.abs(q1 - q0)
        d = np.where(wrap, np.minimum(d, 2 * math.pi - d), d)
        kinds[name] = (
            [(q_to_state(space, a), q_to_state(space, b)) for a, b in zip(q0, q1)],
            float(np.mean(np.sum(d / cell, axis=1))),
        )
    check = si.checkMotion
    empty = _EmptyMotion(si)
    times = {k: [] for k in kinds}
    floor = []
    for _ in range(repeats):
        si.setMotionValidator(empty)
        floor.append(_loop2(check, kinds["random"][0], n_calls))
        si.setMotionValidator(mv)
        for k, (pairs, _) in kinds.items():
            times[k].append(_loop2(check, pairs, n_calls))
    out = {
        "n_calls": n_calls,
        "repeats": repeats,
        "ndim": cmap.ndim,
        "shape": tuple(cmap.shape),
        "floor_us": statistics.median(floor) * 1e6,
    }
    for k, (pairs, cells) in kinds.items():
        out[k + "_us"] = statistics.median(times[k]) * 1e6
        out[k + "_cells"] = cells
        out[k + "_valid"] = float(np.mean([check(a, b) for a, b in pairs]))
    return out
