"""One level of the deconstruction: link k's bins, error bounds and FFT spectra.

Level k evaluates body k in frame F_{k-1}, where it depends on q_k alone. This
module owns everything about a level that does not depend on the prefix
(q_1 … q_{k-1}): the grid of bins about joint k's axis (cylindrical for a
revolute joint, Cartesian for a prismatic one), the bound on how far prefix
motion inside a cell can move a point of the link, and the link's conservative
occupancy of the bins, swept over one cell of q_k, grouped into distinct rows
whose conjugate spectra the row evaluation multiplies with.

Certification (docs/design.md, section 6): a bin is marked occupied by the link when some
point of it lies within ``t`` of the link swept over the cell's interval, with
``t = e + s (+ margin)``: ``e`` bounds the prefix motion, ``s`` the cover radius
of the obstacle samples. The test is evaluated on sub-cell centres with the
sub-cell half-diagonal added, so it errs only towards "occupied".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.fft

from ..model.geometry import TWO_PI, Shape
from ..model.kinematics import joint_origins
from . import rasterise
from .options import EngineOptions


class Window(NamedTuple):
    """A ball in the world: the region of obstacle points a body can meet (see
    ``build._reach_window``); ``rasterise.surface_samples`` takes it as its window."""

    centre: np.ndarray  # (3,) float, m
    radius: float  # m


@dataclass(frozen=True)
class WorkBudget:
    """How a level's bins were sized (see ``build._choose_bins``): the budget of obstacle-point
    × row pairs, the points one row sees at the default cover, and the scale applied to the
    default bin size and cover."""

    pairs: float
    points_per_row: float
    scale: float


@dataclass
class Level:
    """Everything about level k that does not depend on the prefix."""

    k: int  # 1-based joint / body index
    prismatic: bool
    n_cells: int
    width: float  # cell width, rad or m
    variable: np.ndarray  # (N_k,) DH variable at the cell centres (theta or d)
    pitch: float  # bin pitch along the joint's own coordinate (rad or m)
    n_fft: int  # FFT length (circular phi bins, or zero-padded z bins)
    shifts: np.ndarray  # (N_k,) int — correlation shift of each cell
    sweep: float  # half-width of the swept interval, rad or m
    ref: float  # DH variable of the reference pose the profile is computed at
    # cross-section bins: revolute (rho, z); prismatic (x, y) with z along the joint
    size: float = 0.0  # bin size in the cross-section, m
    n_a: int = 0  # rho bins or x bins
    n_b: int = 0  # z bins (revolute) or y bins (prismatic)
    lo_a: float = 0.0  # 0 for rho; x origin
    lo_b: float = 0.0  # z origin (revolute) or y origin
    lo_z: float = 0.0  # prismatic: z origin of the point bins
    n_zb: int = 0  # prismatic: z bins of the points (≤ n_fft)
    n_link: int = 0  # prismatic: z bins of the link profile
    cover: float = 0.0  # obstacle sample cover radius, m
    bound_c: float = 0.0  # prefix motion bound e(x) <= C + D |x - P_k|
    bound_d: float = 0.0
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))  # P_k in F_{k-1}
    reach: float = 0.0  # max distance of the link from P_k, m
    inherent: float = 0.0  # prefix bound at the far end of the link + its own cell sweep, m
    rho_link: float = 0.0  # largest distance of the link from the axis, m
    link_lo: np.ndarray = field(default_factory=lambda: np.zeros(3))  # link bounding box in F_{k-1}
    link_hi: np.ndarray = field(default_factory=lambda: np.zeros(3))
    poses: list = field(default_factory=list)  # body k's geometry poses in F_{k-1} at the reference
    halves: np.ndarray = field(default_factory=lambda: np.zeros(0))  # prefix cell half-widths
    prefix_revolute: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    motion_floor: float = 0.0  # prismatic prefix motion, m
    second_order: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (k-1,) h_j eps_j of motion_bound
    bound_d2: float = 0.0  # the revolute joints' second_order summed (see motion_bound)
    motion_levels: np.ndarray = field(default_factory=lambda: np.zeros(1))  # caps of the point classes, m
    profiles: dict = field(default_factory=dict)  # (class key, motion level) -> (n_bins,) int32 group, -1 empty
    group_rows: np.ndarray | None = None  # (G, P) bool — the link profile row of every group
    n_groups: int = 0
    spectra: np.ndarray | None = None  # (G_total, n_fft // 2 + 1) complex, all sets concatenated
    empty: bool = False  # body k has no collision geometry
    # set by the engine when it plans the level:
    window: Window | None = None  # the world ball of obstacle points body k can meet
    budget: WorkBudget | None = None  # how the bins were sized

    @property
    def n_bins(self) -> int:
        return self.n_a * self.n_b


class PrefixBound(NamedTuple):
    """``e(x) <= c + d |x - P_k|``: how far the prefix joints moving within their cells can move
    a point x of body k (see :func:`prefix_bound`)."""

    c: float  # m
    d: float  # m per m
    axis_bounds: np.ndarray  # (k - 1,) float: per prefix joint, the distance bound R_j of P_k from its axis


def prefix_bound(chain, k: int, widths: np.ndarray) -> PrefixBound:
    """The :class:`PrefixBound` of body k, for cells of ``widths`` (docs/design.md, section 6.2).

    When the prefix joints move within their cells (half-widths ``widths / 2``), a
    point at distance r from revolute axis j moves at most (Δ_j / 2) r, and a
    prismatic joint moves it by Δ_j / 2. The distance of x to axis j is bounded
    through the URDF joint origins P_i (each fixed in the bodies on both sides of
    its revolute joint): dist(P_{j+1}, axis_j) + Σ_{i=j+1}^{k-1} |P_{i+1} - P_i| + |x - P_k|
    (``kinematics.JointOrigins.axis_to_origin``).
    ``axis_bounds`` holds that bound without the |x - P_k| term, per prefix joint.
    """
    if k == 1:
        return PrefixBound(0.0, 0.0, np.zeros(0))
    origins = joint_origins(chain)
    c = d = 0.0
    bounds = np.zeros(k - 1)
    for j in range(k - 1):  # prefix joints, 0-based
        half = widths[j] / 2.0
        bounds[j] = origins.axis_to_origin(j, k - 1)
        if chain.prismatic[j]:
            c += half
            continue
        c += half * bounds[j]
        d += half
    return PrefixBound(c, d, bounds)


def _reference_and_shifts(variable: np.ndarray, pitch: float, circular: bool, n_fft: int):
    """Reference value and integer shifts with residuals |variable - ref - shift * pitch|."""
    ref = float(variable[0])
    raw = (variable - ref) / pitch
    shifts = np.rint(raw).astype(np.int64)
    resid = float(np.abs(raw - shifts).max()) * pitch
    if circular:
        shifts %= n_fft
    return ref, shifts, resid


def cell_widths(lower, upper, resolution) -> np.ndarray:
    """(n,) float — the cell widths of a grid of ``resolution`` cells per joint over
    ``[lower, upper]``, rad or m."""
    return (np.asarray(upper) - np.asarray(lower)) / np.asarray(resolution)


def cell_centres(lower: float, width: float, cells) -> np.ndarray:
    """One joint's values at the centres of its cells ``cells`` (int array): ``lower + (i + 1/2)
    width``, for the joint's lower limit and cell width."""
    return lower + (cells + 0.5) * width


def plan_level(chain, k: int, grid_lower, grid_upper, resolution, options: EngineOptions) -> Level:
    """Level k (1-based) without bins: cells, DH values, bounds and the link's extent."""
    j = k - 1
    n_cells = int(resolution[j])
    widths = cell_widths(grid_lower, grid_upper, resolution)
    width = float(widths[j])
    q = cell_centres(grid_lower[j], width, np.arange(n_cells))
    prismatic = bool(chain.prismatic[j])
    dh = chain.dh
    variable = dh.sign[j] * q + (dh.d[j] if prismatic else dh.theta[j])
    bound_c, bound_d, _ = prefix_bound(chain, k, widths)
    level = Level(
        k=k,
        prismatic=prismatic,
        n_cells=n_cells,
        width=width,
        variable=variable,
        pitch=width,
        n_fft=1,
        shifts=np.zeros(n_cells, np.int64),
        sweep=width / 2,
        ref=float(variable[0]),
        bound_c=bound_c,
        bound_d=bound_d,
        center=np.asarray(chain.axis_points[j], dtype=float),
    )
    if not chain.bodies[k].collisions:
        level.empty = True
        return level
    _set_joint_coordinate(level, options)
    _set_link_extent(level, chain)
    _set_motion_classes(level, chain, widths, options)
    return level


def _set_joint_coordinate(level: Level, options: EngineOptions) -> None:
    """The bins along the joint's own coordinate: their pitch and FFT length, the reference
    value, each cell's shift and the sweep that covers the residuals (docs/design.md, 3.3)."""
    width, variable = level.width, level.variable
    m = max(1, int(options.oversample))
    if level.prismatic:
        level.pitch = width / m
        level.ref = float(variable.min())
        raw = (variable - level.ref) / level.pitch
        level.shifts = np.rint(raw).astype(np.int64)
        level.sweep = width / 2 + float(np.abs(raw - level.shifts).max()) * level.pitch
    else:
        turns = TWO_PI / width
        if abs(turns - round(turns)) < 1e-6 * turns:  # cells tile the turn: bins align with cells
            level.n_fft = int(round(turns)) * m
        else:
            level.n_fft = scipy.fft.next_fast_len(int(np.ceil(turns * m)), real=True)
        level.pitch = TWO_PI / level.n_fft
        level.ref, level.shifts, resid = _reference_and_shifts(variable, level.pitch, True, level.n_fft)
        level.sweep = width / 2 + resid


def _set_link_extent(level: Level, chain) -> None:
    """Body k at the reference value in F_{k-1}: its geometry poses, bounding box, reach from
    P_k, largest distance from the axis, and the level's inherent slack."""
    level.poses = link_poses(chain, level.k, level.ref)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for g, pose in zip(chain.bodies[level.k].collisions, level.poses):
        a, b = g.shape.aabb(pose)
        lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T
    level.link_lo, level.link_hi = lo, hi
    level.reach = float(np.linalg.norm(corners - level.center, axis=1).max())
    level.rho_link = float(np.hypot(corners[:, 0], corners[:, 1]).max())
    own = level.width / 2 if level.prismatic else level.rho_link * level.width / 2
    level.inherent = level.bound_c + level.bound_d * level.reach + own


def _set_motion_classes(level: Level, chain, widths, options: EngineOptions) -> None:
    """What the per-point dilation needs (see motion_bound): the prefix half-widths, the
    prismatic motion, the second-order terms, and the caps of the motion levels."""
    k = level.k
    halves = widths[: k - 1] / 2.0
    rev = ~np.asarray(chain.prismatic[: k - 1], bool)
    level.halves, level.prefix_revolute = halves, rev
    level.motion_floor = float(halves[~rev].sum())
    # second-order terms of the vector bound (motion_bound): joint j's stage turns through at most
    # h_j (chord vs tangent: h_j (1/2 + h_j / 6) per unit distance) about an axis the earlier
    # revolute stages have turned by at most theta_j = sum of their h_i
    theta = np.concatenate([[0.0], np.cumsum(np.where(rev, halves, 0.0))[:-1]]) if k > 1 else np.zeros(0)
    level.second_order = halves * (np.where(rev, halves * (0.5 + halves / 6.0), 0.0) + theta)
    level.bound_d2 = float(level.second_order[rev].sum())
    top = level.bound_c + level.bound_d * level.reach
    n_lv = max(1, int(options.dilation_levels)) if k > 1 else 1
    level.motion_levels = np.linspace(level.motion_floor, top, n_lv + 1)[1:] if n_lv > 1 else np.array([top])


def link_poses(chain, k: int, value: float) -> list:
    """(4, 4) poses in F_{k-1} of body k's collision geometry at DH variable ``value``."""
    t = chain.dh.joint_transform(k - 1, value)
    return [t @ g.pose for g in chain.bodies[k].collisions]


def set_bins(level: Level, size: float, cover: float, margin: float) -> Level:
    """Fix the cross-section bin size and the obstacle sample cover (m); lay out the bins."""
    level.size, level.cover = float(size), float(cover)
    t_max = level.bound_c + level.bound_d * level.reach + cover + max(margin, 0.0)
    pad = t_max + size
    lo, hi = level.link_lo, level.link_hi
    if level.prismatic:
        level.lo_a, level.lo_b = float(lo[0] - pad), float(lo[1] - pad)
        level.n_a = int(np.ceil((hi[0] + pad - level.lo_a) / size))
        level.n_b = int(np.ceil((hi[1] + pad - level.lo_b) / size))
        # z bins: the link profile spans [lo_z, lo_z + n_link * pitch); points need n_link + max shift
        level.lo_z = float(lo[2] - pad - level.sweep)
        level.n_link = int(np.ceil((hi[2] + pad + level.sweep - level.lo_z) / level.pitch))
        level.n_zb = level.n_link + int(level.shifts.max())
        level.n_fft = scipy.fft.next_fast_len(level.n_zb, real=True)
    else:
        level.lo_a = 0.0
        level.n_a = int(np.ceil((level.rho_link + pad) / size))
        level.lo_b = float(lo[2] - pad)
        level.n_b = int(np.ceil((hi[2] + pad - level.lo_b) / size))
    return level


def build_profiles(level: Level, chain, self_masks, options: EngineOptions) -> Level:
    """The link's occupancy and conjugate spectra for every class of obstacle points and
    every level of prefix motion (see :func:`motion_bound`).

    self_masks : list of (key, mask, extra) — classes of obstacle points, the subset of
        body k's geometries each is checked against, and the margin added to it
    ``level.profiles[(key, motion level index)]`` gives each cross-section bin's group in
    one list of groups shared by the whole level (see :func:`merge_groups`), -1 where empty. The swept
    distance field is computed once per distinct subset of geometries; each class and
    level only thresholds it.
    """
    geoms = chain.bodies[level.k].collisions
    K = max(1, int(options.sub))
    indices = {}
    fields = {}
    occupancies = {}
    worst = max(max(extra, 0.0) for _, _, extra in self_masks) if self_masks else 0.0
    t_far, sigma = _thresholds(level, level.cover + worst, K, None)
    reach_d = float((t_far + sigma).max())
    for key, mask, extra in self_masks:
        sel = tuple(i for i in range(len(geoms)) if mask[i])
        if not sel:
            continue
        if sel not in fields:
            fields[sel] = _swept_distance(
                level, [geoms[i].shape for i in sel], [level.poses[i] for i in sel], reach_d, options, indices
            )
        wmin = fields[sel]
        for li, cap in enumerate(level.motion_levels):
            last = li == len(level.motion_levels) - 1
            t, sigma = _thresholds(level, level.cover + max(extra, 0.0), K, None if last else float(cap))
            occ = wmin <= (t + sigma)[:, :, None]
            if level.prismatic:
                full = np.zeros(occ.shape[:2] + (level.n_fft,), dtype=bool)
                full[:, :, : level.n_link] = occ
                occ = full
            occupancies[(key, li)] = occ.reshape(-1, occ.shape[-1])
    # one list of distinct rows for the whole level, merged into supersets where that costs little
    rows = [o for o in occupancies.values()]
    stacked = np.concatenate(rows) if rows else np.zeros((0, level.n_fft), bool)
    group, uniq = merge_groups(stacked, options.merge_tolerance)
    start = 0
    for key, occ in occupancies.items():
        level.profiles[key] = group[start : start + len(occ)]
        start += len(occ)
    level.group_rows = uniq
    level.n_groups = len(uniq)
    level.spectra = np.conj(scipy.fft.rfft(uniq.astype(np.float64), n=level.n_fft, axis=1))
    return level


def merge_groups(rows: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Group the non-empty rows (r, P) bool: ``(group (r,) int32, -1 for empty rows; groups (G, P))``.

    Identical rows share a group. A row may also join a group whose row is a superset of
    it with at most ``tolerance`` (a fraction of its own count, at least one) more bins:
    its points are then correlated against a slightly larger link profile, which only
    marks more cells colliding — certification is kept, and fewer groups mean fewer FFTs.
    """
    group = np.full(len(rows), -1, dtype=np.int32)
    nonempty = np.flatnonzero(rows.any(axis=1))
    if len(nonempty) == 0:
        return group, np.zeros((0, rows.shape[1]), dtype=bool)
    packed = np.packbits(rows[nonempty], axis=1)
    seen: dict = {}
    first = []
    inverse = np.empty(len(nonempty), dtype=np.int64)
    for n, key in enumerate(map(bytes, packed)):
        if key not in seen:
            seen[key] = len(seen)
            first.append(n)
        inverse[n] = seen[key]
    uniq = rows[nonempty[first]]
    pop = uniq.sum(axis=1)
    rep_of = np.arange(len(uniq))
    if tolerance > 0 and len(uniq) > 1:
        order = np.argsort(-pop, kind="stable")  # large rows first: they become the groups
        reps: list = []
        for i in order:
            best, best_extra = -1, None
            allow = max(1, int(tolerance * pop[i]))
            for r in reps:
                extra = pop[r] - pop[i]
                if extra < 0 or extra > allow or (best_extra is not None and extra >= best_extra):
                    continue
                if not np.any(uniq[i] & ~uniq[r]):
                    best, best_extra = r, extra
            if best < 0:
                reps.append(i)
            else:
                rep_of[i] = best
    keep = np.unique(rep_of)
    new_id = np.full(len(uniq), -1, dtype=np.int64)
    new_id[keep] = np.arange(len(keep))
    group[nonempty] = new_id[rep_of[inverse]]
    return group, uniq[keep]


def motion_bound(level: Level, pts: np.ndarray, axes, first=None) -> np.ndarray:
    """(m,) float — prefix motion to cover near obstacle points ``pts`` (m, 3), from the prefix
    joints' axes ``axes`` (k-1 pairs (a_j, u_j): a point of the axis and its unit direction, in the
    points' frame, at the row's centre configuration).

    Move the prefix joints from the row's centre c to any q in the cell one at a time, in
    chain order: while joint j turns, the joints after it are still at c, so a link point x
    turns at distance d_j(x; c) from axis j and moves at most (Δ_j / 2) d_j(x; c) (a prismatic
    joint moves it Δ_j / 2). With d_j(x; c) <= d_j(p; c) + |x - p| the total is at most
    the sum (L1) bound(p) + D |x - p|; the D |x - p| part is divided out by the dilation.
    Earlier bodies move along with the joints before them, so the bound covers them too.

    The bound is also taken as a vector sum, which is smaller when the joints move points in
    different directions (a yaw and a pitch joint: at right angles). Stage j moves x by
    M_j (R_j(δ_j) - I)(x - a_j), M_j the rotation of the earlier stages (angle at most
    theta_j = Σ_{i<j revolute} h_i, h_j = Δ_j / 2). Against δ_j w_j(x), w_j = u_j x (x - a_j),
    it differs by at most h_j d_j (h_j (1/2 + h_j/6) + theta_j) (chord against tangent, then the
    turned frame); a prismatic stage (w_j = u_j) by h_j theta_j. The first-order part over the
    cell's box of δ is at most sqrt(Σ_ij h_i h_j |w_i(p)·w_j(p)|) (its maximum is at a corner s:
    |Σ s_j h_j w_j|² <= that sum), and w_j(x) - w_j(p) adds D |x - p| as before; the
    second-order part adds ``level.bound_d2`` |x - p| (the thresholds divide by
    1 - D - bound_d2). The smaller of the two bounds is returned.

    ``first`` (m,) int, optional: for a point of an earlier body j, j — the stages 0 … j - 1
    (joints 1 … j) move body j and body k together and leave their relative pose unchanged,
    so only the stages from j on count for it (the D and second-order terms of the
    thresholds are those of all stages, which only over-covers).
    """
    if len(axes) == 0:
        return np.full(len(pts), level.motion_floor)
    h, rev = level.halves, level.prefix_revolute
    if first is not None:
        counts = np.arange(len(axes))[None, :] >= np.asarray(first)[:, None]  # (m, k-1)
        return _relative_bound(level, pts, axes, counts)
    turns = np.empty((len(axes), 3, len(pts)))  # h_j w_j(p), per component
    dist = np.zeros((len(pts), len(axes)))  # d_j(p) = |w_j(p)| (revolute joints; unused otherwise)
    for j, (a, u) in enumerate(axes):
        if rev[j]:
            v = pts - a
            w = np.stack(
                [u[1] * v[:, 2] - u[2] * v[:, 1], u[2] * v[:, 0] - u[0] * v[:, 2], u[0] * v[:, 1] - u[1] * v[:, 0]]
            )
            dist[:, j] = np.sqrt((w * w).sum(axis=0))
            turns[j] = h[j] * w
        else:
            turns[j] = (h[j] * np.asarray(u, float))[:, None]
    l1 = dist[:, rev] @ h[rev] + level.motion_floor
    gram = (turns * turns).sum(axis=(0, 1))
    for i in range(len(axes)):
        for j in range(i + 1, len(axes)):
            gram += 2.0 * np.abs((turns[i] * turns[j]).sum(axis=0))
    second = dist[:, rev] @ level.second_order[rev] + float(level.second_order[~rev].sum())
    return np.minimum(l1, np.sqrt(gram) + second)


def _relative_bound(level: Level, pts, axes, counts) -> np.ndarray:
    """:func:`motion_bound` with only the stages ``counts`` (m, k-1) bool of each point."""
    h, rev = level.halves, level.prefix_revolute
    turns = np.zeros((len(axes), 3, len(pts)))
    dist = np.zeros((len(pts), len(axes)))
    for j, (a, u) in enumerate(axes):
        on = counts[:, j]
        if rev[j]:
            v = pts - a
            w = np.stack(
                [u[1] * v[:, 2] - u[2] * v[:, 1], u[2] * v[:, 0] - u[0] * v[:, 2], u[0] * v[:, 1] - u[1] * v[:, 0]]
            )
            dist[:, j] = np.sqrt((w * w).sum(axis=0)) * on
            turns[j] = h[j] * w * on
        else:
            turns[j] = (h[j] * np.asarray(u, float))[:, None] * on
    floor = counts[:, ~rev] @ h[~rev] if (~rev).any() else np.zeros(len(pts))
    l1 = dist[:, rev] @ h[rev] + floor
    gram = (turns * turns).sum(axis=(0, 1))
    for i in range(len(axes)):
        for j in range(i + 1, len(axes)):
            gram += 2.0 * np.abs((turns[i] * turns[j]).sum(axis=0))
    second = dist[:, rev] @ level.second_order[rev] + counts[:, ~rev] @ level.second_order[~rev]
    return np.minimum(l1, np.sqrt(gram) + second)


def profile_work(level: Level, options: EngineOptions) -> float:
    """Distance evaluations the occupancy of one class takes at the current bins (upper bound)."""
    K = max(1, int(options.sub))
    along = level.n_fft if not level.prismatic else level.n_link
    return float(level.n_a * level.n_b) * K**3 * along


def _thresholds(level, s, K, motion_cap=None):
    """Per cross-section bin: the dilation ``t`` and the sub-cell cover ``sigma``, (n_a, n_b) each.

    motion_cap : prefix motion the point class needs covered at most (see motion_bound); None:
        the global bound C + D |x - P_k|
    """
    size, step = level.size, level.pitch / K
    dc, dd = level.bound_c, level.bound_d
    ia, ib = np.arange(level.n_a), np.arange(level.n_b)
    half = size / (2 * K)
    if level.prismatic:
        xa = level.lo_a + np.stack([ia, ia + 1], 1) * size
        yb = level.lo_b + np.stack([ib, ib + 1], 1) * size
        rx = np.abs(xa - level.center[0]).max(1)
        ry = np.abs(yb - level.center[1]).max(1)
        # a bin's points span the whole z range of the point bins (conservative)
        rz = max(abs(level.lo_z - level.center[2]), abs(level.lo_z + level.n_zb * level.pitch - level.center[2]))
        rmax = np.sqrt(rx[:, None] ** 2 + ry[None, :] ** 2 + rz**2)
        sigma = np.full(rmax.shape, np.sqrt(2 * half**2 + (step / 2) ** 2))
    else:
        rho_hi = (ia + 1) * size
        zb = level.lo_b + np.stack([ib, ib + 1], 1) * size
        rz = np.abs(zb - level.center[2]).max(1)
        rmax = np.sqrt(rho_hi[:, None] ** 2 + rz[None, :] ** 2)
        # sub-cell centre to any of its points: radial + arc (chord <= arc), then axial
        sigma = np.sqrt((half + rho_hi[:, None] * step / 2) ** 2 + half**2) * np.ones((1, level.n_b))
    t = np.full(rmax.shape, dc + s + dd * level.reach)
    if dd < 1.0:
        t = np.minimum(t, (dc + s + dd * rmax) / (1.0 - dd))
        if motion_cap is not None and dd + level.bound_d2 < 1.0:  # the class bound (motion_bound)
            t = np.minimum(t, (motion_cap + s) / (1.0 - dd - level.bound_d2))
    return t, sigma


def _cross_section_bounds(level, shapes, poses):
    """(n_a, n_b) float — a lower bound of the distance from each cross-section bin
    (swept over the whole joint coordinate) to the link, from the elements' bounding boxes."""
    size = level.size
    ia, ib = np.arange(level.n_a), np.arange(level.n_b)
    a_lo, a_hi = level.lo_a + ia * size, level.lo_a + (ia + 1) * size
    b_lo, b_hi = level.lo_b + ib * size, level.lo_b + (ib + 1) * size
    best = np.full((level.n_a, level.n_b), np.inf)
    for shape, pose in zip(shapes, poses):
        lo, hi = shape.aabb(pose)
        if level.prismatic:  # bins in x, y; the joint coordinate z is free
            ea, eb = (lo[0], hi[0]), (lo[1], hi[1])
        else:  # bins in rho, z
            cx = np.clip(0.0, lo[0], hi[0])
            cy = np.clip(0.0, lo[1], hi[1])
            corners = np.array(np.meshgrid(*zip(lo[:2], hi[:2]), indexing="ij")).reshape(2, -1).T
            ea = (float(np.hypot(cx, cy)), float(np.hypot(corners[:, 0], corners[:, 1]).max()))
            eb = (lo[2], hi[2])
        da = np.maximum(0.0, np.maximum(ea[0] - a_hi, a_lo - ea[1]))
        db = np.maximum(0.0, np.maximum(eb[0] - b_hi, b_lo - eb[1]))
        best = np.minimum(best, np.hypot(da[:, None], db[None, :]))
    return best


def _swept_distance(level, shapes, poses, reach_d, options, indices) -> np.ndarray:
    """(n_a, n_b, n_along) float32 — for every bin, a lower bound of the distance from the
    bin's points to the link swept over ±sweep along the joint coordinate (inf beyond
    ``reach_d``, where no threshold can mark it).

    The distance to the link is evaluated at sub-cell centres (K per bin and axis) and the
    sub-cell cover is added by the thresholds; only the cross-section bins whose box bound
    allows it, and only the samples along the joint within reach of each element, are
    evaluated.
    """
    K = max(1, int(options.sub))
    size = level.size
    need = _cross_section_bounds(level, shapes, poses) <= reach_d + size
    n_along = level.n_fft * K if not level.prismatic else level.n_link * K
    step = level.pitch / K
    along = (np.arange(n_along) + 0.5) * step
    if level.prismatic:
        along = level.lo_z + along
    sub = (np.arange(K) + 0.5) * size / K
    n_out = level.n_fft if not level.prismatic else level.n_link
    wmin = np.full((level.n_a, level.n_b, n_out), np.inf, dtype=np.float32)
    A = int(np.ceil(level.sweep / step - 1e-9))
    win = K + 2 * A
    if not level.prismatic:  # the bins' angles, once: every element reads its window of them
        cos_along, sin_along = np.cos(along), np.sin(along)
    elems = []
    for shape, pose in zip(shapes, poses):
        key = id(shape)
        if shape.kind.value == "mesh" and key not in indices:
            indices[key] = rasterise.mesh_distance_index(shape, cover=size / (4 * K))
        elems.append((shape, pose, indices.get(key), pose[:3, 3], shape.bounding_radius() + reach_d))
    for ia in np.flatnonzero(need.any(axis=1)):
        cols = np.flatnonzero(need[ia])
        ua = level.lo_a + ia * size + sub  # (K,)
        ub = (level.lo_b + cols[:, None] * size + sub[None]).reshape(-1)  # (c * K,)
        dist = np.full((K, len(ub), n_along), np.inf)
        for shape, pose, index, c, radius in elems:
            sel = _along_window(level, ua, ub, along, c, radius)  # samples within reach of the element
            if sel is None:
                continue
            m = len(sel)
            pts = np.empty((K, len(ub), m, 3))
            if level.prismatic:
                pts[..., 0] = ua[:, None, None]
                pts[..., 1] = ub[None, :, None]
                pts[..., 2] = along[sel][None, None, :]
            else:
                pts[..., 0] = ua[:, None, None] * cos_along[sel][None, None, :]
                pts[..., 1] = ua[:, None, None] * sin_along[sel][None, None, :]
                pts[..., 2] = ub[None, :, None]
            pts = pts.reshape(-1, 3)
            d = rasterise.solid_distance(shape, pose, pts, mesh_index=index, upper=reach_d).reshape(K, len(ub), -1)
            dist[:, :, sel] = np.minimum(dist[:, :, sel], d)
        f = dist.reshape(K, len(cols), K, n_along).min(axis=(0, 2)).astype(np.float32)  # (c, n_along)
        # window along the joint coordinate: sub-cells covering [m p - sweep, (m + 1) p + sweep]
        if level.prismatic:
            pad_l = np.full((len(cols), A), np.inf, np.float32)
            pad_r = np.full((len(cols), A + K), np.inf, np.float32)
        elif A >= n_along:  # a cell's sweep spans the whole turn: every window is all of it
            wmin[ia, cols] = f.min(axis=1)[:, None]
            continue
        else:
            pad_l, pad_r = f[:, n_along - A :], f[:, : A + K]
        padded = np.concatenate([pad_l, f, pad_r], axis=1)
        view = np.lib.stride_tricks.sliding_window_view(padded, win, axis=1)[:, ::K][:, :n_out]
        wmin[ia, cols] = view.min(axis=-1)
    return wmin


def _along_window(level, ua, ub, along, centre, radius):
    """Indices of the samples along the joint coordinate that can lie within ``radius`` of
    ``centre`` for some cross-section sample (ua, ub); None when none can."""
    if level.prismatic:
        dxy = np.hypot(
            np.clip(centre[0], ua.min(), ua.max()) - centre[0], np.clip(centre[1], ub.min(), ub.max()) - centre[1]
        )
        if dxy > radius:
            return None
        half = np.sqrt(radius**2 - dxy**2)
        sel = np.flatnonzero(np.abs(along - centre[2]) <= half)
        return sel if len(sel) else None
    rho_e = float(np.hypot(centre[0], centre[1]))
    dz = float(np.clip(centre[2], ub.min(), ub.max()) - centre[2])
    rho = ua
    # |p - c|^2 = rho^2 + rho_e^2 - 2 rho rho_e cos(dphi) + dz^2 <= radius^2 for some sub-ring
    with np.errstate(divide="ignore", invalid="ignore"):
        cosmin = (rho**2 + rho_e**2 + dz**2 - radius**2) / (2 * rho * rho_e)
    cosmin = float(np.nanmin(np.where(np.isfinite(cosmin), cosmin, -np.inf)))
    if cosmin > 1.0:
        return None
    if cosmin <= -1.0 or rho_e == 0.0:
        return np.arange(len(along))
    half = float(np.arccos(cosmin))
    phi_e = float(np.arctan2(centre[1], centre[0]))
    gap = np.abs((along - phi_e + np.pi) % TWO_PI - np.pi)
    sel = np.flatnonzero(gap <= half)
    return sel if len(sel) else None


class Widths(NamedTuple):
    """Bounds of a shape's size, m (see :func:`shape_widths`)."""

    min_lower: float  # a lower bound of its smallest width
    min_upper: float  # an upper bound of its smallest width
    diameter: float  # a lower bound of its diameter


def shape_widths(shape: Shape) -> Widths:
    """The :class:`Widths` of a shape — for "could this element sit inside that obstacle?" (it
    can only if its smallest width and its diameter do not exceed the obstacle's)."""
    k = shape.kind.value
    if k == "box":
        w = float(min(shape.size))
        return Widths(w, w, float(max(shape.size)))
    if k == "sphere":
        return Widths(2.0 * shape.radius, 2.0 * shape.radius, 2.0 * shape.radius)
    if k in ("cylinder", "cone"):
        r, h = shape.radius, shape.length
        upper = float(min(2.0 * r, h))
        lower = upper if k == "cylinder" else 2.0 * r * h / (r + np.hypot(r, h))  # cone: inscribed ball
        return Widths(lower, upper, float(max(2.0 * r, h)))
    ext = np.ptp(shape.vertices, axis=0) if len(shape.vertices) else np.zeros(3)
    return Widths(0.0, float(ext.min()), float(ext.max()))
