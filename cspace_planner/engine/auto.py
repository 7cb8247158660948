"""The 'auto' map of a chain: cells per joint balanced by lever arm, and the bin budget that
goes with them. What ``--resolution auto`` (the command line's default) and
``build_cspace(..., resolution="auto")`` build."""

from __future__ import annotations

import numpy as np

from ..model.geometry import TWO_PI
from ..model.kinematics import joint_levers
from .options import EngineOptions

# rows of the engine's last level that 'auto' resolution aims at, per number of active joints.
# Every margin of the map (prefix motion, link sweep, bins, obstacle cover) scales with the cell
# width, so a finer grid frees narrow passages that a larger bin budget frees only at a higher
# build cost.
ROW_BUDGET = {2: 1024, 3: 26_000, 4: 150_000}

# the bin budget (EngineOptions.pairs_per_cell) of 'auto' maps without --bin-budget, per number of
# active joints; others get the engine's default (6). With 3 joints the default leaves the last
# level's bins and obstacle cover coarse; the tighter map costs a longer build, paid once per robot
# and scene (cached). A fixed --resolution keeps the engine's default, which bench build measures.
AUTO_BIN_BUDGET = {3: 24.0}


def auto_resolution(chain) -> list:
    """Cells per joint balanced by lever arm: every cell of a prefix joint moves the robot's
    farthest point by about the same distance, within a budget of rows for the engine's
    last level; the last joint (whose row costs one FFT whatever its length) gets cells
    half that size. Joints spanning more than a turn keep the per-turn density."""
    levers = joint_levers(chain)
    span = np.asarray(chain.upper - chain.lower, dtype=float)
    per_turn = np.where(chain.prismatic, span, np.minimum(span, TWO_PI))
    motion = per_turn * levers  # workspace motion of the farthest point over the joint's (one-turn) range
    n = chain.n
    if n == 1:
        eps = motion[0] / 2048
    else:
        eps = (float(np.prod(motion[:-1])) / ROW_BUDGET.get(n, 250_000)) ** (1.0 / (n - 1))
    cells = motion / eps
    cells[-1] *= 2.0
    out = []
    for k in range(n):
        turns = span[k] / per_turn[k] if not chain.prismatic[k] else 1.0
        c = int(np.clip(np.round(cells[k]), 8, 1024))
        out.append(int(2 * round(c * turns / 2)) if turns > 1 else c)
    return out


def tree_resolution(chain, dense: int) -> list:
    """Cells per joint of an 'auto' level tree whose first ``dense`` levels are dense: the
    dense joints as :func:`auto_resolution` gives them for a chain of ``dense`` joints (the
    same lever-arm balance and row budget), and every deeper joint at the same workspace
    motion per cell, the last joint at half of it."""
    levers = joint_levers(chain)
    span = np.asarray(chain.upper - chain.lower, dtype=float)
    per_turn = np.where(chain.prismatic, span, np.minimum(span, TWO_PI))
    motion = per_turn * levers
    m = max(1, min(dense, chain.n))
    if m == 1:
        eps = motion[0] / 2048
    else:
        eps = (float(np.prod(motion[: m - 1])) / ROW_BUDGET.get(m, 250_000)) ** (1.0 / (m - 1))
    cells = motion / eps
    cells[-1] *= 2.0
    out = []
    for k in range(chain.n):
        turns = span[k] / per_turn[k] if not chain.prismatic[k] else 1.0
        c = int(np.clip(np.round(cells[k]), 8, 1024))
        out.append(int(2 * round(c * turns / 2)) if turns > 1 else c)
    return out


def auto_options(chain) -> EngineOptions | None:
    """The engine options of an 'auto' map without ``--bin-budget`` (AUTO_BIN_BUDGET), or None
    for the engine's defaults."""
    budget = AUTO_BIN_BUDGET.get(chain.n)
    return None if budget is None else EngineOptions(pairs_per_cell=budget)


def budget_text() -> str:
    """The auto bin budgets in words, for help texts and tables: "24 for 3 joints"."""
    return ", ".join("%g for %d joints" % (b, n) for n, b in sorted(AUTO_BIN_BUDGET.items()))


def is_auto(resolution) -> bool:
    """True for the resolution 'auto' (any case; None, the command line's unset value, too)."""
    return resolution is None or (isinstance(resolution, str) and resolution.strip().lower() == "auto")


def resolve(chain, resolution, options, *, dense: int | None = None):
    """``(resolution, options)`` with 'auto' replaced by its cells and, unless options are
    given, its bin budget; anything else is returned as it is. ``dense``: the dense levels of
    a level tree (:func:`tree_resolution`; its options stay the engine's defaults)."""
    if resolution is not None and is_auto(resolution):
        if dense is not None:
            return tree_resolution(chain, dense), options
        return auto_resolution(chain), options if options is not None else auto_options(chain)
    return resolution, options
