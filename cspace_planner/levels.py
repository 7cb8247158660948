"""One level of the deconstruction: link k's bins, error bounds and FFT spectra.

Level k evaluates body k in frame F_{k-1}, where it depends on q_k alone. This
module owns everything about a level that does not depend on the prefix
(q_1 … q_{k-1}): the grid of bins about joint k's axis (cylindrical for a
revolute joint, Cartesian for a prismatic one), the bound on how far prefix
motion inside a cell can move a point of the link, and the link's conservative
occupancy of the bins, swept over one cell of q_k, grouped into distinct rows
whose conjugate spectra the row evaluation multiplies with.

Certification (DESIGN.md §7): a bin is marked occupied by the link when some
point of it lies within ``t`` of the link swept over the cell's interval, with
``t = e + s (+ margin)``: ``e`` bounds the prefix motion, ``s`` the cover radius
of the obstacle samples. The test is evaluated on sub-cell centres with the
sub-cell half-diagonal added, so it errs only towards "occupied".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.fft

from . import rasterise
from .geometry import Shape
from .kinematics import dh_matrix

TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class EngineOptions:
    """Knobs of the engine (defaults are what the benchmarks and tests use).

    oversample : bins per cell along the joint's own coordinate (phi or z)
    bin_scale : radial/axial bin size as a fraction of the level's inherent slack
    cover_scale : obstacle sample cover radius as a fraction of that slack
    sub : sub-cells per bin and axis for the link occupancy test
    min_size : smallest bin / cover size, m
    pair_budget : obstacle-point × row pairs per batch (memory bound)
    """

    oversample: int = 2
    bin_scale: float = 0.5
    cover_scale: float = 0.35
    sub: int = 2
    min_size: float = 2e-3
    pair_budget: int = 3_000_000


@dataclass
class ProfileSet:
    """Link occupancy of one level against one class of obstacle points.

    group_of_bin : (n_bins,) int32 — distinct-row group of each cross-section bin, -1 when empty
    spectra : (G, P // 2 + 1) complex — conjugate spectra of the group rows
    rows : (G, P) bool — the group rows themselves
    """

    group_of_bin: np.ndarray
    spectra: np.ndarray
    rows: np.ndarray
    offset: int = 0  # index of this set's first group in the level's concatenated groups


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
    profiles: dict = field(default_factory=dict)  # key -> ProfileSet
    n_groups: int = 0
    spectra: np.ndarray | None = None  # (G_total, n_fft // 2 + 1) complex, all sets concatenated
    empty: bool = False  # body k has no collision geometry

    @property
    def n_bins(self) -> int:
        return self.n_a * self.n_b


def prefix_bound(chain, k: int, widths: np.ndarray) -> tuple[float, float]:
    """``(C, D)`` with ``e(x) <= C + D |x - P_k|`` for every point x of body k (DESIGN §7a).

    When the prefix joints move within their cells (half-widths ``widths / 2``), a
    point at distance r from revolute axis j moves at most (Δ_j / 2) r, and a
    prismatic joint moves it by Δ_j / 2. The distance of x to axis j is bounded
    through the URDF joint origins P_i (each fixed in the bodies on both sides of
    its revolute joint): dist(P_{j+1}, axis_j) + Σ_{i=j+1}^{k-1} |P_{i+1} - P_i| + |x - P_k|.
    """
    if k == 1:
        return 0.0, 0.0
    frames = chain.fk(np.zeros(chain.n))  # any configuration: the distances used are invariant
    axis_pts = [frames[i] @ np.append(chain.axis_points[i], 1.0) for i in range(chain.n)]
    axis_pts = [p[:3] for p in axis_pts]
    axis_dir = [frames[i][:3, 2] for i in range(chain.n)]
    prism = chain.prismatic
    travel = np.maximum(np.abs(chain.lower), np.abs(chain.upper))

    def link_len(i):  # |P_{i+1} - P_i| (0-based joints i, i+1), worst case over a prismatic joint i
        d = float(np.linalg.norm(axis_pts[i + 1] - axis_pts[i]))
        return d + (travel[i] if prism[i] else 0.0)

    c = d = 0.0
    for j in range(k - 1):  # prefix joints, 0-based
        half = widths[j] / 2.0
        if prism[j]:
            c += half
            continue
        p_next = axis_pts[j + 1]
        v = p_next - axis_pts[j]
        radial = float(np.linalg.norm(v - np.dot(v, axis_dir[j]) * axis_dir[j]))
        if prism[j + 1] if j + 1 < k - 1 else False:
            radial += travel[j + 1]
        chain_len = sum(link_len(i) for i in range(j + 1, k - 1))
        c += half * (radial + chain_len)
        d += half
    return c, d


def _reference_and_shifts(variable: np.ndarray, pitch: float, circular: bool, n_fft: int):
    """Reference value and integer shifts with residuals |variable - ref - shift * pitch|."""
    ref = float(variable[0])
    raw = (variable - ref) / pitch
    shifts = np.rint(raw).astype(np.int64)
    resid = float(np.abs(raw - shifts).max()) * pitch
    if circular:
        shifts %= n_fft
    return ref, shifts, resid


def build_level(chain, k: int, grid_lower, grid_upper, resolution, *, self_masks, margin: float,
                options: EngineOptions) -> Level:
    """Precompute level k (1-based): bins, bounds and link spectra.

    self_masks : list of (key, mask) — classes of obstacle points and the subset of
        body k's geometries each is checked against; the key "world" gets ``margin``.
    """
    j = k - 1
    body = chain.bodies[k]
    n_cells = int(resolution[j])
    width = float(grid_upper[j] - grid_lower[j]) / n_cells
    q = grid_lower[j] + (np.arange(n_cells) + 0.5) * width
    prismatic = bool(chain.prismatic[j])
    dh = chain.dh
    variable = dh.sign[j] * q + (dh.d[j] if prismatic else dh.theta[j])
    widths = (np.asarray(grid_upper) - np.asarray(grid_lower)) / np.asarray(resolution)
    bound_c, bound_d = prefix_bound(chain, k, widths)
    center = np.asarray(chain.axis_points[j], dtype=float)
    geoms = body.collisions
    if not geoms:
        return Level(k=k, prismatic=prismatic, n_cells=n_cells, width=width, variable=variable, pitch=width,
                     n_fft=1, shifts=np.zeros(n_cells, np.int64), sweep=width / 2, ref=0.0, empty=True)

    # the link at the reference pose (DH variable = ref), in F_{k-1}
    def link_poses(value):
        theta = dh.theta[j] if prismatic else value
        d = value if prismatic else dh.d[j]
        t = dh_matrix(dh.a[j], dh.alpha[j], d, theta)
        return [t @ g.pose for g in geoms]

    # extent of the link about P_k (any pose: rotation about / shift along the axis keeps it)
    poses0 = link_poses(float(variable[0]))
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for g, pose in zip(geoms, poses0):
        a, b = g.shape.aabb(pose)
        lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    corners = np.array(np.meshgrid(*zip(lo, hi), indexing="ij")).reshape(3, -1).T
    reach = float(np.linalg.norm(corners - center, axis=1).max())
    rho_link = float(np.hypot(corners[:, 0], corners[:, 1]).max())

    if prismatic:
        inherent = bound_c + bound_d * reach + width / 2
    else:
        inherent = bound_c + bound_d * reach + rho_link * width / 2
    size = max(options.min_size, options.bin_scale * inherent)
    cover = max(options.min_size, options.cover_scale * inherent)
    t_max = bound_c + bound_d * reach + cover + max(margin, 0.0)

    level = Level(k=k, prismatic=prismatic, n_cells=n_cells, width=width, variable=variable, pitch=width,
                  n_fft=1, shifts=np.zeros(n_cells, np.int64), sweep=width / 2, ref=float(variable[0]),
                  cover=cover, bound_c=bound_c, bound_d=bound_d, center=center, reach=reach, size=size)
    if prismatic:
        _prismatic_grid(level, lo, hi, t_max, size, width, options)
    else:
        _revolute_grid(level, lo, hi, rho_link, t_max, size, width, options)

    poses = link_poses(level.ref)
    indices = {}
    offset = 0
    spectra = []
    for key, mask, extra in self_masks:
        sel = [i for i in range(len(geoms)) if mask[i]]
        if not sel:
            continue
        occ = _occupancy(level, [geoms[i].shape for i in sel], [poses[i] for i in sel], extra, options, indices)
        ps = _group_rows(occ, level.n_fft, prismatic)
        ps.offset = offset
        offset += len(ps.rows)
        level.profiles[key] = ps
        spectra.append(ps.spectra)
    level.n_groups = offset
    level.spectra = np.concatenate(spectra) if spectra else np.zeros((0, level.n_fft // 2 + 1), complex)
    return level


def _revolute_grid(level, lo, hi, rho_link, t_max, size, width, options):
    m = max(1, int(options.oversample))
    turns = TWO_PI / width
    if abs(turns - round(turns)) < 1e-6 * turns:  # cells tile the turn: bins align with cells
        n_fft = int(round(turns)) * m
    else:
        n_fft = scipy.fft.next_fast_len(int(np.ceil(turns * m)), real=True)
    pitch = TWO_PI / n_fft
    ref, shifts, resid = _reference_and_shifts(level.variable, pitch, True, n_fft)
    level.pitch, level.n_fft, level.shifts, level.ref = pitch, n_fft, shifts, ref
    level.sweep = width / 2 + resid
    pad = t_max + size
    level.n_a = int(np.ceil((rho_link + pad) / size))
    level.lo_a = 0.0
    level.lo_b = float(lo[2] - pad)
    level.n_b = int(np.ceil((hi[2] + pad - level.lo_b) / size))


def _prismatic_grid(level, lo, hi, t_max, size, width, options):
    m = max(1, int(options.oversample))
    pitch = width / m
    var = level.variable
    ref = float(var.min())
    shifts = np.rint((var - ref) / pitch).astype(np.int64)
    resid = float(np.abs((var - ref) / pitch - shifts).max()) * pitch
    pad = t_max + size
    level.pitch, level.ref, level.shifts = pitch, ref, shifts
    level.sweep = width / 2 + resid
    level.lo_a, level.lo_b = float(lo[0] - pad), float(lo[1] - pad)
    level.n_a = int(np.ceil((hi[0] + pad - level.lo_a) / size))
    level.n_b = int(np.ceil((hi[1] + pad - level.lo_b) / size))
    # z bins: the link profile spans [lo_z, lo_z + n_link * pitch); points need n_link + max shift
    level.lo_z = float(lo[2] - pad - level.sweep)
    n_link = int(np.ceil((hi[2] + pad + level.sweep - level.lo_z) / pitch))
    level.n_zb = n_link + int(shifts.max())
    level.n_fft = scipy.fft.next_fast_len(level.n_zb, real=True)
    level.n_link = n_link


def _thresholds(level, s, K):
    """Per cross-section bin: the dilation ``t`` and the sub-cell cover ``sigma``, (n_a, n_b) each."""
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
        rmax = np.sqrt(rx[:, None] ** 2 + ry[None, :] ** 2 + rz ** 2)
        sigma = np.full(rmax.shape, np.sqrt(2 * half ** 2 + (step / 2) ** 2))
    else:
        rho_hi = (ia + 1) * size
        zb = level.lo_b + np.stack([ib, ib + 1], 1) * size
        rz = np.abs(zb - level.center[2]).max(1)
        rmax = np.sqrt(rho_hi[:, None] ** 2 + rz[None, :] ** 2)
        # sub-cell centre to any of its points: radial + arc (chord <= arc), then axial
        sigma = np.sqrt((half + rho_hi[:, None] * step / 2) ** 2 + half ** 2) * np.ones((1, level.n_b))
    t = np.full(rmax.shape, dc + s + dd * level.reach)
    if dd < 1.0:
        t = np.minimum(t, (dc + s + dd * rmax) / (1.0 - dd))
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


def _occupancy(level, shapes, poses, extra, options, indices) -> np.ndarray:
    """(n_a, n_b, n_fft) bool — bins within ``t`` of the link swept over ±sweep.

    The distance to the link is evaluated at sub-cell centres (K per bin and axis),
    for the cross-section bins whose box bound does not already rule them out.
    """
    K = max(1, int(options.sub))
    size = level.size
    t, sigma = _thresholds(level, level.cover + max(extra, 0.0), K)
    need = _cross_section_bounds(level, shapes, poses) <= t + sigma + size
    n_along = level.n_fft * K if not level.prismatic else level.n_link * K
    step = level.pitch / K
    along = (np.arange(n_along) + 0.5) * step
    if level.prismatic:
        along = level.lo_z + along
    sub = (np.arange(K) + 0.5) * size / K
    wmin = np.full((level.n_a, level.n_b, level.n_fft if not level.prismatic else level.n_link), np.inf,
                   dtype=np.float32)
    A = int(np.ceil(level.sweep / step - 1e-9))
    win = K + 2 * A
    for ia in np.flatnonzero(need.any(axis=1)):
        cols = np.flatnonzero(need[ia])
        ua = level.lo_a + ia * size + sub  # (K,)
        ub = (level.lo_b + cols[:, None] * size + sub[None]).reshape(-1)  # (c * K,)
        if level.prismatic:
            X, Y, Z = np.meshgrid(ua, ub, along, indexing="ij")
        else:
            R, B, P = np.meshgrid(ua, ub, along, indexing="ij")
            X, Y, Z = R * np.cos(P), R * np.sin(P), B
        pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
        dist = np.full(len(pts), np.inf)
        for shape, pose in zip(shapes, poses):
            key = id(shape)
            if shape.kind.value == "mesh" and key not in indices:
                indices[key] = rasterise.mesh_distance_index(shape, cover=size / (4 * K))
            dist = np.minimum(dist, rasterise.solid_distance(shape, pose, pts, mesh_index=indices.get(key)))
        f = dist.reshape(K, len(cols), K, n_along).min(axis=(0, 2)).astype(np.float32)  # (c, n_along)
        # window along the joint coordinate: sub-cells covering [m p - sweep, (m + 1) p + sweep]
        if level.prismatic:
            pad_l = np.full((len(cols), A), np.inf, np.float32)
            pad_r = np.full((len(cols), A + K), np.inf, np.float32)
            n_out = level.n_link
        else:
            pad_l, pad_r = f[:, n_along - A:], f[:, :A + K]
            n_out = level.n_fft
        padded = np.concatenate([pad_l, f, pad_r], axis=1)
        view = np.lib.stride_tricks.sliding_window_view(padded, win, axis=1)[:, ::K][:, :n_out]
        wmin[ia, cols] = view.min(axis=-1)
    occ = wmin <= (t + sigma)[:, :, None]
    if level.prismatic:
        full = np.zeros(occ.shape[:2] + (level.n_fft,), dtype=bool)
        full[:, :, :level.n_link] = occ
        occ = full
    return occ


def _group_rows(occ: np.ndarray, n_fft: int, prismatic: bool) -> ProfileSet:
    rows = occ.reshape(-1, occ.shape[-1])
    nonempty = rows.any(axis=1)
    group = np.full(len(rows), -1, dtype=np.int32)
    if nonempty.any():
        uniq, inverse = np.unique(rows[nonempty], axis=0, return_inverse=True)
        group[nonempty] = inverse.reshape(-1)
    else:
        uniq = np.zeros((0, occ.shape[-1]), dtype=bool)
    spectra = np.conj(scipy.fft.rfft(uniq.astype(np.float64), n=n_fft, axis=1))
    return ProfileSet(group_of_bin=group, spectra=spectra, rows=uniq)


def shape_min_width(shape: Shape) -> float:
    """A lower bound of the shape's smallest width (for "can it sit inside an obstacle?")."""
    k = shape.kind.value
    if k == "box":
        return float(min(shape.size))
    if k == "sphere":
        return 2.0 * shape.radius
    if k == "cylinder":
        return float(min(2.0 * shape.radius, shape.length))
    if k == "cone":
        r, h = shape.radius, shape.length
        return 2.0 * r * h / (r + np.hypot(r, h))  # inscribed-ball diameter
    return 0.0


def shape_max_width(shape: Shape) -> float:
    """An upper bound of the shape's smallest width."""
    k = shape.kind.value
    if k == "box":
        return float(min(shape.size))
    if k == "sphere":
        return 2.0 * shape.radius
    if k in ("cylinder", "cone"):
        return float(min(2.0 * shape.radius, shape.length))
    return float(np.ptp(shape.vertices, axis=0).min()) if len(shape.vertices) else 0.0


def shape_min_diameter(shape: Shape) -> float:
    """A lower bound of the shape's diameter (largest distance between two of its points)."""
    k = shape.kind.value
    if k == "box":
        return float(max(shape.size))
    if k == "sphere":
        return 2.0 * shape.radius
    if k in ("cylinder", "cone"):
        return float(max(2.0 * shape.radius, shape.length))
    return float(np.ptp(shape.vertices, axis=0).max()) if len(shape.vertices) else 0.0
