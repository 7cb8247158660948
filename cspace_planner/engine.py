"""The deconstruction engine: certified C-obstacle bitmaps by per-link FFT correlation.

``build_cspace`` runs the paper's method level by level (DESIGN.md, "The method,
precisely"): level k evaluates body k in frame F_{k-1} for every prefix cell
(q_1 … q_{k-1}) still free after the earlier levels (pruning). For one prefix the
whole row over q_k is a circular cross-correlation along phi (linear along z for
a prismatic joint) of the obstacle occupancy of the bins with the link's swept
occupancy, summed over the cross-section bins: batches of FFTs. Obstacle points
are culled per parent prefix to the region link k can reach (the disk of
interest), earlier non-adjacent bodies join as obstacles, and every error source
is covered by dilation (levels.py), so a cell marked free is free throughout.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import scipy.fft

from . import rasterise
from .cmap import CSpaceMap
from .errors import BuildError
from .geometry import invert
from .kinematics import DHTable, dh_matrix, forward
from .levels import EngineOptions, Level, build_level, shape_max_width, shape_min_diameter, shape_min_width

log = logging.getLogger(__name__)

ENGINE_VERSION = "1.0"
MAX_JOINTS = 4
MEMORY_BUDGET = 8 << 30  # bytes the dense map and its working arrays may take
TWO_PI = 2.0 * np.pi


@dataclass
class _Class:
    """A class of obstacle points: the subset of body k's geometry they are checked against."""

    key: str
    mask: np.ndarray
    extra: float  # margin added to the dilation
    sources: list  # [(j or None, shape, pose in body j's frame / world)]


def resolution_of(chain, resolution) -> np.ndarray:
    """(n,) int cell counts from one int or one per joint; BuildError when unusable."""
    res = np.atleast_1d(np.asarray(resolution))
    if res.size == 1:
        res = np.repeat(res, chain.n)
    if res.size != chain.n or not np.all(np.equal(np.mod(res, 1), 0)):
        raise BuildError("resolution must be one integer or %d integers (one per joint: %s), got %s"
                         % (chain.n, ", ".join(chain.joint_names), resolution))
    res = res.astype(np.int64)
    if np.any(res < 2):
        raise BuildError("resolution must be at least 2 cells per joint, got %s" % res.tolist())
    return res


def _check_size(chain, res) -> None:
    if chain.n > MAX_JOINTS:
        raise BuildError(
            "the dense C-space map supports up to %d active joints; %s has %d (%s). Lock joints with "
            "fixed={name: value} (CLI: --fix name=value) or choose joints=[...] (--joints a,b,c)"
            % (MAX_JOINTS, chain.source.name if chain.source else "the chain", chain.n,
               ", ".join(chain.joint_names)))
    cells = int(np.prod(res.astype(object)))
    need = cells * 3  # free bits unpacked, first-colliding labels, one level's working copy
    if need > MEMORY_BUDGET:
        raise BuildError("a %s grid has %d cells and needs about %.1f GiB of memory (limit %.0f GiB); "
                         "lower the resolution" % ("x".join(map(str, res)), cells, need / 2**30,
                                                   MEMORY_BUDGET / 2**30))


def _canonical(chain, j, n_cells):
    """Cells of joint j that repeat an earlier cell mod 2 pi: (canon (N,), reps (U,))."""
    width = (chain.upper[j] - chain.lower[j]) / n_cells
    if chain.prismatic[j] or chain.upper[j] - chain.lower[j] <= TWO_PI + 1e-9:
        idx = np.arange(n_cells)
        return idx, idx
    per_turn = TWO_PI / width
    if abs(per_turn - round(per_turn)) > 1e-6 * per_turn:
        idx = np.arange(n_cells)  # cells are not aligned with the turn: no two are the same interval
        return idx, idx
    m = int(round(per_turn))
    canon = np.arange(n_cells) % m
    return canon, np.arange(min(m, n_cells))


def build_cspace(chain, scene, *, resolution=64, margin=0.0, self_collision=True, allowed_pairs=(), srdf=None,
                 progress=None, options: EngineOptions | None = None) -> CSpaceMap:
    """Build the certified C-space bitmap of ``chain`` among ``scene``'s obstacles.

    chain : Chain with at most 4 active joints
    scene : Scene (``.obstacles`` with ``.shape`` and world ``.pose``)
    resolution : int, or (n,) ints — cells per joint; cells tile each joint's limits
    margin : float — extra clearance around every obstacle, m
    self_collision : bool — check non-adjacent bodies against each other
    allowed_pairs : iterable of (link, link) — URDF link pairs whose contact is allowed
    srdf : path of a MoveIt SRDF whose ``disable_collisions`` pairs are allowed too
    progress : callable ``(level, done, total)``, optional
    returns CSpaceMap whose free cells are collision-free for every configuration inside
    """
    from .selfcollision import SelfCollisionRules

    t_start = time.perf_counter()
    options = options or EngineOptions()
    res = resolution_of(chain, resolution)
    _check_size(chain, res)
    if margin < 0 or not np.isfinite(margin):
        raise BuildError("margin must be a finite non-negative distance in metres, got %r" % margin)
    rules = SelfCollisionRules(chain, allowed_pairs=allowed_pairs, srdf=srdf) if self_collision else None
    lower, upper = chain.lower.astype(float), chain.upper.astype(float)
    n = chain.n
    stats = {"levels": [], "engine_version": ENGINE_VERSION, "resolution": res.tolist(),
             "margin": float(margin), "self_collision": bool(self_collision), "obstacles": len(scene.obstacles)}

    base_hits = _base_collisions(chain, scene, margin)
    if base_hits:
        stats["base_in_collision"] = [list(p) for p in base_hits]
        stats["time_s"] = time.perf_counter() - t_start
        log.warning("the robot's base touches %s: every configuration collides",
                    ", ".join(sorted({b for _, b in base_hits})))
        free = np.zeros(tuple(res), dtype=bool)
        level_map = np.full(tuple(res), 255, dtype=np.uint8)
        return CSpaceMap(free, chain.joint_names, lower, upper, wrap=chain.wrap, level=level_map,
                         meta={"stats": stats})

    canon, reps = zip(*(_canonical(chain, j, int(res[j])) for j in range(n)))
    free_red = np.ones((), dtype=bool)  # free prefix cells on the reduced grid
    collided = []  # per level: (reduced prefix..., N_k) bool, newly colliding at that level
    sample_cache = {}
    for k in range(1, n + 1):
        t0 = time.perf_counter()
        classes = _point_classes(chain, k, rules, margin)
        level = build_level(chain, k, lower, upper, res,
                            self_masks=[(c.key, c.mask, c.extra) for c in classes], margin=margin,
                            options=options)
        rows_total = int(np.prod(res[:k - 1])) if k > 1 else 1
        free_full_count = int(free_red.astype(np.int64)[np.ix_(*canon[:k - 1])].sum()) if k > 1 else 1
        if level.empty or level.n_groups == 0:
            hit = np.zeros(free_red.shape + (int(res[k - 1]),), dtype=bool)
            lstats = {"rows_evaluated": 0, "points": 0}
        else:
            hit, lstats = _evaluate_level(chain, scene, level, classes, free_red, reps, lower, res, options,
                                          sample_cache, progress)
        new_free = free_red[..., None] & ~hit
        collided.append(hit & free_red[..., None])
        lstats.update({
            "level": k, "joint": chain.joint_names[k - 1], "body": chain.bodies[k].name,
            "rows_total": rows_total, "rows_pruned": rows_total - free_full_count,
            "rows_reused": free_full_count - lstats.get("rows_evaluated", 0),
            "fft_length": level.n_fft, "groups": level.n_groups, "bins": [level.n_a, level.n_b],
            "bin_size_m": level.size, "cover_m": level.cover, "sweep": level.sweep,
            "prefix_bound": [level.bound_c, level.bound_d], "time_s": time.perf_counter() - t0,
        })
        stats["levels"].append(lstats)
        log.info("level %d (%s): %s", k, chain.joint_names[k - 1], lstats)
        free_red = new_free if k == n else new_free[..., reps[k - 1]]

    # expand the reduced prefix axes back to the full grid
    free = free_red[np.ix_(*canon[:n - 1], np.arange(int(res[n - 1])))] if n > 1 else free_red
    level_map = np.zeros(tuple(res), dtype=np.uint8)
    for k, hit in enumerate(collided, start=1):
        full = hit[np.ix_(*canon[:k - 1], np.arange(int(res[k - 1])))] if k > 1 else hit
        full = full.reshape(full.shape + (1,) * (n - k))
        level_map[np.broadcast_to(full, level_map.shape) & (level_map == 0)] = k
    stats["time_s"] = time.perf_counter() - t_start
    stats["free_fraction"] = float(free.mean())
    return CSpaceMap(free, chain.joint_names, lower, upper, wrap=chain.wrap, level=level_map,
                     meta={"stats": stats})


def _base_collisions(chain, scene, margin) -> list:
    """Obstacles the fixed base (body 0) touches: every configuration collides then."""
    if not chain.bodies[0].collisions or not scene.obstacles:
        return []
    from .exact import ExactChecker

    checker = ExactChecker(chain, scene, self_collision=False, padding=margin)
    base_links = set(chain.bodies[0].links)
    q = np.clip(np.zeros(chain.n), chain.lower, chain.upper)
    return [p for p in checker.colliding_pairs(q) if p[0] in base_links or p[1] in base_links]


def _point_classes(chain, k, rules, margin) -> list:
    """Obstacle point classes of level k: the world (with margin) and earlier bodies."""
    body = chain.bodies[k]
    nk = len(body.collisions)
    world = _Class("world", np.ones(nk, dtype=bool), float(margin), [])
    classes = {"world": world}
    if rules is not None:
        for j, gi, mask in rules.obstacle_geometries_for(k):
            key = "self:" + "".join("1" if m else "0" for m in mask)
            cls = classes.setdefault(key, _Class(key, np.asarray(mask, bool), 0.0, []))
            g = chain.bodies[j].collisions[gi]
            cls.sources.append((j, g.shape, g.pose))
    return list(classes.values())


def _samples(classes, scene, level, cache) -> list:
    """Per class: (points (m, 3), body index per point or -1 for the world)."""
    out = []
    for cls in classes:
        pts, owner = [], []
        if cls.key == "world":
            for ob in scene.obstacles:
                key = (id(ob), level.cover)
                if key not in cache:
                    cache[key] = rasterise.surface_samples(ob.shape, ob.pose, level.cover)
                pts.append(cache[key])
                owner.append(np.full(len(cache[key]), -1))
        for j, shape, pose in cls.sources:
            key = (id(shape), id(pose), level.cover)
            if key not in cache:
                cache[key] = rasterise.surface_samples(shape, pose, level.cover)
            pts.append(cache[key])
            owner.append(np.full(len(cache[key]), j))
        if pts:
            out.append((np.concatenate(pts), np.concatenate(owner)))
        else:
            out.append((np.zeros((0, 3)), np.zeros(0, dtype=np.int64)))
    return out


def _sub_table(dh: DHTable, m: int) -> DHTable:
    return DHTable(a=dh.a[:m], alpha=dh.alpha[:m], d=dh.d[:m], theta=dh.theta[:m], sign=dh.sign[:m],
                   prismatic=dh.prismatic[:m])


def _cull_region(chain, level: Level):
    """Bounds ``(rho_lo, rho_hi, z_lo, z_hi)`` about axis k-1 (z of F_{k-2}) of every point
    that can fall in level k's bins, for any value of joint k - 1."""
    k = level.k
    j = k - 2  # joint k-1, 0-based
    dh = chain.dh
    # the bin grid of level k in F_{k-1}, as a segment on its axis plus a radius, or a box
    if level.prismatic:
        xs = level.lo_a + np.array([0.0, level.n_a * level.size])
        ys = level.lo_b + np.array([0.0, level.n_b * level.size])
        zs = level.lo_z + np.array([0.0, level.n_zb * level.pitch])
        pts = np.array(np.meshgrid(xs, ys, zs, indexing="ij")).reshape(3, -1).T
        radius = 0.0
        seg = pts
    else:
        zs = level.lo_b + np.array([0.0, level.n_b * level.size])
        seg = np.array([[0.0, 0.0, zs[0]], [0.0, 0.0, zs[1]]])
        radius = level.n_a * level.size
    # into F_{k-2} at the joint's reference value (revolute: the region revolves about z)
    if dh.prismatic[j]:
        ds = dh.sign[j] * np.array([chain.lower[j], chain.upper[j]]) + dh.d[j]
        t = dh_of(dh, j, theta=dh.theta[j], d=0.0)
    else:
        ds = np.array([dh.d[j], dh.d[j]])
        t = dh_of(dh, j, theta=0.0, d=0.0)
    p = seg @ t[:3, :3].T + t[:3, 3]
    axis = t[:3, 2]
    spread = radius * np.sqrt(max(0.0, 1.0 - axis[2] ** 2))
    z_lo = p[:, 2].min() - spread + ds.min()
    z_hi = p[:, 2].max() + spread + ds.max()
    rho = np.hypot(p[:, 0], p[:, 1])
    rho_hi = rho.max() + radius
    if len(p) == 2:
        rho_min = _segment_distance_2d(p[0, :2], p[1, :2])
    else:
        rho_min = 0.0 if len(p) > 2 else rho.min()
    rho_lo = max(0.0, rho_min - radius)
    if dh.prismatic[j]:
        return 0.0, rho_hi, z_lo, z_hi  # a sliding joint does not revolve: keep the whole disc
    return rho_lo, rho_hi, z_lo, z_hi


def _segment_distance_2d(a, b) -> float:
    ab = b - a
    denom = float(np.dot(ab, ab))
    t = 0.0 if denom == 0 else float(np.clip(-np.dot(a, ab) / denom, 0.0, 1.0))
    return float(np.linalg.norm(a + t * ab))


def dh_of(dh: DHTable, j: int, *, theta: float, d: float | None) -> np.ndarray:
    from .kinematics import dh_matrix

    return dh_matrix(dh.a[j], dh.alpha[j], dh.d[j] if d is None else d, theta)


def _evaluate_level(chain, scene, level: Level, classes, free_red, reps, lower, res, options, cache, progress):
    """Rows of level k for every free reduced prefix: (reduced prefix..., N_k) bool colliding."""
    k = level.k
    n_k = int(res[k - 1])
    hit = np.zeros(free_red.shape + (n_k,), dtype=bool)
    stats = {"rows_evaluated": 0, "points": 0}
    class_pts = _samples(classes, scene, level, cache)
    cls_offsets = [level.profiles[c.key].offset if c.key in level.profiles else -1 for c in classes]
    cls_groups = [level.profiles[c.key].group_of_bin if c.key in level.profiles else None for c in classes]
    widths = (chain.upper - chain.lower) / res

    def centres(j, idx):
        return lower[j] + (reps[j][idx] + 0.5) * widths[j]

    cands = _containment_candidates(chain, scene, level, classes)
    stats["containment_pairs"] = len(cands)
    if k == 1:
        frames0 = chain.base[None]
        batch = _RowBatch(level, cls_offsets, cls_groups, options)
        pts, cls_id, owner = _gather_points(class_pts, frames0[0], None, None)
        local = (pts - chain.base[:3, 3]) @ chain.base[:3, :3]
        batch.add_local(local[None], cls_id, ((),))
        for index, row in batch.flush():
            hit[index] |= row
        hit |= _contained(cands, level, frames0, None, False, None, None, chain.dh)[0]
        stats["rows_evaluated"] = 1
        stats["points"] = int(len(local))
        return hit, stats

    parents_shape = free_red.shape[:-1]
    any_free = free_red.reshape(int(np.prod(parents_shape, dtype=np.int64)), -1).any(axis=1)
    parent_ids = np.nonzero(any_free)[0]
    sub = _sub_table(chain.dh, k - 2)
    region = _cull_region(chain, level)
    dh = chain.dh
    jr = k - 2  # the row joint (joint k-1), 0-based
    # the part of T_{k-2,k-1} after the joint's own motion: Tz(d) Tx(a) Rx(alpha) for a revolute
    # joint, Tx(a) Rx(alpha) for a prismatic one (its d is the motion)
    t_const = dh_of(dh, jr, theta=0.0, d=0.0 if dh.prismatic[jr] else None)
    inv_const = invert(t_const)
    batch = _RowBatch(level, cls_offsets, cls_groups, options)
    total_rows = int(free_red.sum())
    done = 0
    block = 256
    for start in range(0, len(parent_ids), block):
        ids = parent_ids[start:start + block]
        idx = np.array(np.unravel_index(ids, parents_shape)).T if parents_shape else np.zeros((len(ids), 0), int)
        qp = np.column_stack([centres(j, idx[:, j]) for j in range(k - 2)]) if k > 2 else np.zeros((len(ids), 0))
        frames = forward(chain.base, sub, qp)  # (b, k-1, 4, 4): F_0 .. F_{k-2}
        for b, pid in enumerate(ids):
            pidx = tuple(int(i) for i in idx[b])
            rows = np.nonzero(free_red[pidx])[0]
            fr = frames[b]
            pts, cls_id, _ = _gather_points(class_pts, fr[-1], fr, region)
            qr = centres(jr, rows)
            value = dh.sign[jr] * qr + (dh.d[jr] if dh.prismatic[jr] else dh.theta[jr])
            if cands:
                inside = _contained(cands, level, fr, value, bool(dh.prismatic[jr]), None, region, dh)
                hit[pidx][rows] |= inside
            if len(pts) == 0:
                stats["rows_evaluated"] += len(rows)
                done += len(rows)
                continue
            for r0 in range(0, len(rows), max(1, options.pair_budget // max(1, len(pts)))):
                sl = slice(r0, r0 + max(1, options.pair_budget // max(1, len(pts))))
                local = _row_local(pts, value[sl], bool(dh.prismatic[jr]), dh.theta[jr], inv_const)
                batch.add_local(local, cls_id, [pidx + (int(r),) for r in rows[sl]])
                stats["points"] += local.shape[0] * local.shape[1]
                if batch.pairs >= options.pair_budget:
                    for index, row in batch.flush():
                        hit[index] |= row
            stats["rows_evaluated"] += len(rows)
            done += len(rows)
        if progress is not None:
            progress(k, done, total_rows)
    for index, row in batch.flush():
        hit[index] |= row
    if progress is not None:
        progress(k, total_rows, total_rows)
    return hit, stats


def _gather_points(class_pts, frame_g, frames, region):
    """Obstacle points of every class in the group frame ``frame_g`` (F_{k-2}), culled to ``region``."""
    inv = invert(frame_g)
    out, cls_ids, owners = [], [], []
    for ci, (pts, owner) in enumerate(class_pts):
        if len(pts) == 0:
            continue
        if frames is None:
            local = pts
        else:
            local = np.empty_like(pts)
            for j in np.unique(owner):
                sel = owner == j
                t = inv if j < 0 else inv @ frames[j]
                local[sel] = pts[sel] @ t[:3, :3].T + t[:3, 3]
        if region is not None:
            rho_lo, rho_hi, z_lo, z_hi = region
            rho2 = local[:, 0] ** 2 + local[:, 1] ** 2
            keep = (local[:, 2] >= z_lo) & (local[:, 2] <= z_hi) & (rho2 <= rho_hi ** 2) & (rho2 >= rho_lo ** 2)
            local = local[keep]
        out.append(local)
        cls_ids.append(np.full(len(local), ci, dtype=np.int64))
    if not out:
        return np.zeros((0, 3)), np.zeros(0, np.int64), None
    return np.concatenate(out), np.concatenate(cls_ids), None


def _row_local(pts, value, prismatic, theta_const, inv_const):
    """(r, m, 3) — points (m, 3) of F_{k-2} in F_{k-1} for the row joint's DH values (r,)."""
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    if prismatic:
        c, s = np.cos(theta_const), np.sin(theta_const)
        x1 = np.broadcast_to(c * x + s * y, (len(value), len(x)))
        y1 = np.broadcast_to(-s * x + c * y, (len(value), len(x)))
        z1 = z[None, :] - value[:, None]
    else:
        c, s = np.cos(value)[:, None], np.sin(value)[:, None]
        x1 = c * x[None] + s * y[None]
        y1 = -s * x[None] + c * y[None]
        z1 = np.broadcast_to(z[None], x1.shape)
    # then the constant part: inverse of Tz(d) Tx(a) Rx(alpha) (d of a revolute joint inside inv_const)
    r = inv_const[:3, :3]
    tr = inv_const[:3, 3]
    out = np.empty(x1.shape + (3,))
    out[..., 0] = r[0, 0] * x1 + r[0, 1] * y1 + r[0, 2] * z1 + tr[0]
    out[..., 1] = r[1, 0] * x1 + r[1, 1] * y1 + r[1, 2] * z1 + tr[1]
    out[..., 2] = r[2, 0] * x1 + r[2, 1] * y1 + r[2, 2] * z1 + tr[2]
    return out


class _RowBatch:
    """Accumulates rows (points in F_{k-1} with their class) and correlates them in one FFT batch."""

    def __init__(self, level: Level, cls_offsets, cls_groups, options):
        self.level = level
        self.cls_offsets = cls_offsets
        self.cls_groups = cls_groups
        self.items = []  # (keys (m,), row index tuple)
        self.index = []
        self.keys = []
        self.pairs = 0
        self.spectra32 = level.spectra.astype(np.complex64)
        if not hasattr(level, "group_norms"):
            rows = np.concatenate([ps.rows for ps in level.profiles.values()]) if level.profiles else np.zeros((0, 1))
            level.group_norms = np.sqrt(rows.sum(axis=1)).astype(np.float64)

    def add_local(self, local, cls_id, indices) -> None:
        """local (r, m, 3) for r rows, cls_id (m,), indices: r row index tuples."""
        lv = self.level
        x, y, z = local[..., 0], local[..., 1], local[..., 2]
        if lv.prismatic:
            ia = np.floor((x - lv.lo_a) / lv.size)
            ib = np.floor((y - lv.lo_b) / lv.size)
            m = np.floor((z - lv.lo_z) / lv.pitch)
            valid = (ia >= 0) & (ia < lv.n_a) & (ib >= 0) & (ib < lv.n_b) & (m >= 0) & (m < lv.n_zb)
        else:
            rho = np.hypot(x, y)
            ia = np.floor(rho / lv.size)
            ib = np.floor((z - lv.lo_b) / lv.size)
            phi = np.arctan2(y, x)
            m = np.floor(np.mod(phi, TWO_PI) / lv.pitch)
            m = np.minimum(m, lv.n_fft - 1)
            valid = (ia < lv.n_a) & (ib >= 0) & (ib < lv.n_b)
        r_idx, p_idx = np.nonzero(valid)
        if len(r_idx) == 0:
            for ind in indices:
                self.index.append(ind)
                self.keys.append(np.zeros(0, np.int64))
            return
        bins = (ia[r_idx, p_idx] * lv.n_b + ib[r_idx, p_idx]).astype(np.int64)
        cls = cls_id[p_idx]
        groups = np.full(len(bins), -1, dtype=np.int64)
        for ci in np.unique(cls):
            if self.cls_groups[ci] is None:
                continue
            sel = cls == ci
            g = self.cls_groups[ci][bins[sel]]
            groups[sel] = np.where(g >= 0, g + self.cls_offsets[ci], -1)
        ok = groups >= 0
        key = (groups[ok] * lv.n_fft + m[r_idx, p_idx][ok].astype(np.int64))
        rows = r_idx[ok]  # np.nonzero lists row-major: already sorted by row
        bounds = np.searchsorted(rows, np.arange(len(indices) + 1))
        for i, ind in enumerate(indices):
            self.index.append(ind)
            self.keys.append(key[bounds[i]:bounds[i + 1]])
        self.pairs += local.shape[0] * local.shape[1]

    def flush(self):
        """Yield ``(row index tuple, (N_k,) bool colliding)`` for the accumulated rows.

        Only the (row, group) pairs that hold obstacle points are transformed: the
        obstacle occupancy of a group is binary, its spectrum is multiplied by the
        group's conjugate link spectrum, the products are summed per row, and one
        inverse FFT per row gives the correlation at every shift of q_k.
        """
        lv = self.level
        if not self.index:
            return
        n_rows = len(self.index)
        G, P = lv.n_groups, lv.n_fft
        lens = np.array([len(kk) for kk in self.keys])
        colliding = np.zeros((n_rows, lv.n_cells), dtype=bool)
        if lens.sum():
            row_of = np.repeat(np.arange(n_rows, dtype=np.int64), lens)
            keys = np.concatenate(self.keys)
            rg = row_of * G + keys // P  # (row, group) pair of every point
            pairs, inverse = np.unique(rg, return_inverse=True)
            occ = np.zeros((len(pairs), P), dtype=np.float32)
            occ[inverse.reshape(-1), keys % P] = 1.0
            spec = scipy.fft.rfft(occ, axis=1)
            spec *= self.spectra32[pairs % G]
            rows = pairs // G
            starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
            total = np.add.reduceat(spec, starts, axis=0)
            corr = scipy.fft.irfft(total, n=P, axis=1)
            bound = _fft_error_bound(occ, lv, pairs % G, starts)
            if bound >= 0.25:  # float32 round-off could blur the threshold: redo in float64
                spec = scipy.fft.rfft(occ.astype(np.float64), axis=1) * lv.spectra[pairs % G]
                corr = scipy.fft.irfft(np.add.reduceat(spec, starts, axis=0), n=P, axis=1)
            colliding[rows[starts]] = corr[:, lv.shifts] > 0.5
        index, self.index, self.keys, self.pairs = self.index, [], [], 0
        for i, ind in enumerate(index):
            yield ind, colliding[i]


def _fft_error_bound(occ, level, groups, starts) -> float:
    """A bound on the float32 FFT correlation's round-off per output (binary inputs)."""
    eps = float(np.finfo(np.float32).eps)
    nnz = occ.sum(axis=1)
    per_row = np.add.reduceat(np.sqrt(nnz) * level.group_norms[groups], starts)
    return float(8.0 * eps * np.log2(max(2, level.n_fft)) * per_row.max()) if len(per_row) else 0.0


def _containment_candidates(chain, scene, level: Level, classes) -> list:
    """(element, obstacle) pairs where element gi of body k could sit wholly inside the obstacle.

    The FFT rows see obstacle surfaces only. If link k meets no surface anywhere in a
    cell, each of its (connected) elements is inside an obstacle for the whole cell or
    for none of it, so one reference point per element at the cell centre decides.
    Only pairs whose sizes allow it are kept (the element's smallest width must not
    exceed the obstacle's).
    """
    body = chain.bodies[level.k]
    out = []
    for gi, g in enumerate(body.collisions):
        w = shape_min_width(g.shape)
        refs = g.pose[:3, :3] @ rasterise.reference_points(g.shape).T + g.pose[:3, 3:4]  # (3, r) body frame
        targets = [(None, ob.shape, ob.pose) for ob in scene.obstacles]
        for cls in classes:
            if cls.key != "world" and cls.mask[gi]:
                targets.extend(cls.sources)
        span = shape_min_diameter(g.shape)
        for j, shape, pose in targets:
            if (w <= shape_max_width(shape) + 1e-12 and span <= 2.0 * shape.bounding_radius() + 1e-12
                    and rasterise.can_enclose(shape)):
                out.append((gi, refs.T, j, shape, pose, shape.bounding_radius()))
    return out


def _contained(cands, level: Level, frames, row_values, row_joint_prismatic, t_row_const, region, dh):
    """(r, N_k) bool — cell centres of these rows where a reference point is inside an obstacle.

    frames : (k - 1, 4, 4) F_0 … F_{k-2} of the parent (or just [F_0] at level 1)
    row_values : (r,) DH variable of joint k - 1 per row (None at level 1)
    """
    k = level.k
    n_rows = 1 if row_values is None else len(row_values)
    out = np.zeros((n_rows, level.n_cells), dtype=bool)
    if not cands:
        return out
    g_inv = invert(frames[-1])
    jk = k - 1
    for gi, refs, j, shape, pose, radius in cands:
        t_obj = g_inv @ (pose if j is None else frames[j] @ pose)
        if region is not None:
            rho_lo, rho_hi, z_lo, z_hi = region
            c = t_obj[:3, 3]
            rc = float(np.hypot(c[0], c[1]))
            if c[2] + radius < z_lo or c[2] - radius > z_hi or rc - radius > rho_hi or rc + radius < rho_lo:
                continue
        # reference points in F_{k-1} for every cell of joint k: (N_k * r, 3)
        if level.prismatic:
            tk = dh_matrix(dh.a[jk], dh.alpha[jk], level.variable, dh.theta[jk])
        else:
            tk = dh_matrix(dh.a[jk], dh.alpha[jk], dh.d[jk], level.variable)
        pk = (np.einsum("nij,rj->nri", tk[:, :3, :3], refs) + tk[:, None, :3, 3]).reshape(-1, 3)
        # F_{k-1} → the obstacle's own frame, per row: (rows, 4, 4)
        if row_values is None:
            to_obj = invert(t_obj)[None]
        else:
            if row_joint_prismatic:
                ta = dh_matrix(dh.a[k - 2], dh.alpha[k - 2], row_values, dh.theta[k - 2])
            else:
                ta = dh_matrix(dh.a[k - 2], dh.alpha[k - 2], dh.d[k - 2], row_values)
            to_obj = invert(t_obj) @ ta
        pts = _apply(to_obj, pk)
        inside = rasterise.contains(shape, np.eye(4), pts.reshape(-1, 3))
        out |= inside.reshape(n_rows, level.n_cells, -1).any(axis=2)
    return out


def _apply(t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(r, m, 3) — rigid transforms t (r, 4, 4) applied to points (m, 3), written out per
    component (a batched 3 x 3 matmul is far slower in numpy)."""
    x, y, z = pts[:, 0][None], pts[:, 1][None], pts[:, 2][None]
    out = np.empty((len(t), len(pts), 3))
    for i in range(3):
        out[..., i] = (t[:, i, 0, None] * x + t[:, i, 1, None] * y + t[:, i, 2, None] * z
                       + t[:, i, 3, None])
    return out
