"""Shapes as point sets and distance fields, with the error bounds the engine certifies.

Pure functions of arrays. ``surface_samples`` returns points that cover a shape's
surface to a guaranteed radius (every surface point lies within ``cover`` of a
sample); ``solid_distance`` returns a lower bound of the distance to the solid
shape (0 inside), exact for primitives; ``contains`` tests points against the solid.

With a window (a ball), only the part of the surface that can lie inside the ball
is parametrised and sampled, so time and memory follow the surface area inside the
window, not the size of the shape; a surface that would need more than
``MAX_SAMPLES`` points raises :class:`~cspace_planner.errors.BuildError`.
"""

from __future__ import annotations

import numpy as np

from ..errors import BuildError
from ..model.geometry import TWO_PI, Shape, ShapeKind

SQRT2 = np.sqrt(2.0)

# the most sample points one surface_samples call makes (24 bytes each): beyond it the
# call raises BuildError instead of exhausting memory
MAX_SAMPLES = 20_000_000

# mesh triangles subdivided into at most this many parts per edge use the similar-
# triangle lattice; larger ones a grid in their plane clipped to the window
_LATTICE_MAX = 8


class _Budget:
    """Counts the sample points a call is about to make; past ``limit`` raises BuildError."""

    def __init__(self, what, limit: int):
        self.what, self.limit, self.used = what, int(limit), 0

    def take(self, count) -> None:
        self.used += int(count)
        self.need(0)

    def need(self, at_least) -> None:
        """Raise now if ``at_least`` more points (a lower bound) would pass the limit."""
        if self.used + at_least > self.limit:
            raise BuildError(
                self.what() + " needs more than %d surface sample points (limit "
                "rasterise.MAX_SAMPLES); use a coarser resolution, split the shape, "
                "or keep it farther from the robot" % self.limit
            )


def _grid_steps(lo: float, hi: float, step: float) -> tuple[int, float]:
    """(n, w): ceil((hi - lo) / step) equal cells of width w tiling [lo, hi]."""
    n = max(1, int(np.ceil((hi - lo) / step - 1e-12)))
    return n, (hi - lo) / n


def _grid(lo: float, hi: float, step: float, keep=None) -> np.ndarray:
    """Centres of ceil((hi - lo) / step) equal cells tiling [lo, hi]; with ``keep = (a, b)``
    only the cells that meet [a, b]."""
    n, w = _grid_steps(lo, hi, step)
    if keep is None:
        return lo + (np.arange(n) + 0.5) * w
    if not keep[0] <= keep[1]:
        return np.zeros(0)
    first = int(max(0.0, np.floor((keep[0] - lo) / w))) if w > 0 else 0
    last = int(min(n - 1.0, np.floor((keep[1] - lo) / w))) if w > 0 else n - 1
    return lo + (np.arange(first, last + 1) + 0.5) * w


def _face_grid(u_len: float, v_len: float, cover: float, keep_u=None, keep_v=None, *, budget: _Budget) -> np.ndarray:
    """(m, 2) centres of a grid on a u_len × v_len rectangle centred at 0, half-diagonal ≤ cover."""
    step = cover * SQRT2
    u = _grid(-u_len / 2, u_len / 2, step, keep_u)
    v = _grid(-v_len / 2, v_len / 2, step, keep_v)
    budget.take(len(u) * len(v))
    return np.stack(np.meshgrid(u, v, indexing="ij"), axis=-1).reshape(-1, 2)


def _box_surface(size, cover: float, window=None, *, budget: _Budget) -> np.ndarray:
    """Box faces; with ``window = (centre (3,), radius)`` in the box frame, only the grid
    cells that meet the window's bounding box."""
    out = []
    for axis in range(3):
        rest = [i for i in range(3) if i != axis]
        for sign in (-1.0, 1.0):
            keep_u = keep_v = None
            if window is not None:
                c, r = window
                if abs(c[axis] - sign * size[axis] / 2) > r:
                    continue
                keep_u = (c[rest[0]] - r, c[rest[0]] + r)
                keep_v = (c[rest[1]] - r, c[rest[1]] + r)
                if (
                    keep_u[1] < -size[rest[0]] / 2
                    or keep_u[0] > size[rest[0]] / 2
                    or keep_v[1] < -size[rest[1]] / 2
                    or keep_v[0] > size[rest[1]] / 2
                ):
                    continue
            uv = _face_grid(size[rest[0]], size[rest[1]], cover, keep_u, keep_v, budget=budget)
            p = np.empty((len(uv), 3))
            p[:, rest[0]] = uv[:, 0]
            p[:, rest[1]] = uv[:, 1]
            p[:, axis] = sign * size[axis] / 2
            out.append(p)
    return np.concatenate(out) if out else np.zeros((0, 3))


def _chart_cells(
    n: int, lo: float, w: float, image, centre, reach: float, budget, leaf: int = 256
) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j), sorted, of the cells of an n × n grid of square cells of width w
    (cell i spans [lo + i w, lo + (i + 1) w] on both axes) whose centre's image may lie
    within ``reach`` of ``centre``, under a 1-Lipschitz map ``image((u, v)) -> (m, 3)``.

    A quadtree over blocks of cells: a block whose centre's image is farther than
    ``reach`` plus the block's half-diagonal from ``centre`` holds no such cell and is
    dropped whole, so the work follows the number of cells kept (plus their border).
    """
    slack = 1e-12 * (abs(lo) + n * w + float(np.linalg.norm(centre)) + reach) + 1e-300
    blocks = np.array([[0, n, 0, n]], dtype=np.int64)
    done = []
    while len(blocks):
        i0, i1, j0, j1 = blocks.T
        uc = lo + 0.5 * (i0 + i1) * w
        vc = lo + 0.5 * (j0 + j1) * w
        half = 0.5 * w * np.hypot(i1 - i0, j1 - j0)
        d = np.linalg.norm(image(uc, vc) - centre, axis=1)
        near = d <= reach + half + slack
        blocks, d, half = blocks[near], d[near], half[near]
        i0, i1, j0, j1 = blocks.T
        cells = (i1 - i0) * (j1 - j0)
        whole = (cells <= leaf) | (d + half <= reach)
        budget.take(cells[whole].sum())
        done.append(blocks[whole])
        b = blocks[~whole]
        mi = (b[:, 0] + b[:, 1]) // 2
        mj = (b[:, 2] + b[:, 3]) // 2
        kids = np.concatenate(
            [
                np.stack([b[:, 0], mi, b[:, 2], mj], axis=1),
                np.stack([mi, b[:, 1], b[:, 2], mj], axis=1),
                np.stack([b[:, 0], mi, mj, b[:, 3]], axis=1),
                np.stack([mi, b[:, 1], mj, b[:, 3]], axis=1),
            ]
        )
        blocks = kids[(kids[:, 1] > kids[:, 0]) & (kids[:, 3] > kids[:, 2])]
    blocks = np.concatenate(done)
    si, sj = blocks[:, 1] - blocks[:, 0], blocks[:, 3] - blocks[:, 2]
    counts = si * sj
    owner = np.repeat(np.arange(len(blocks)), counts)
    k = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    ii = blocks[owner, 0] + k // sj[owner]
    jj = blocks[owner, 2] + k % sj[owner]
    order = np.lexsort((jj, ii))
    return ii[order], jj[order]


def _sphere_surface(radius: float, cover: float, window=None, *, budget: _Budget) -> np.ndarray:
    # the radial projection of a cube of half-size r onto the sphere is 1-Lipschitz
    # and onto, so a cover of the cube's surface projects to a cover of the sphere
    if window is None:
        pts = _box_surface((2 * radius,) * 3, cover, budget=budget)
        return radius * pts / np.linalg.norm(pts, axis=1, keepdims=True)
    # the same cube-face cells, only those whose projected centre may lie within
    # radius + cover of the window centre (every cell that meets the window does)
    c, r = window
    n, w = _grid_steps(-radius, radius, cover * SQRT2)
    # the projected cells cover the sphere inside the window and each has an area ≤ w^2:
    # at least (area of that cap) / w^2 of them
    dist = float(np.linalg.norm(c))
    if dist + radius <= r:
        cap = 4 * np.pi * radius**2
    else:
        cos_a = np.clip((radius**2 + dist**2 - r**2) / (2 * radius * max(dist, 1e-300)), -1.0, 1.0)
        cap = TWO_PI * radius**2 * (1.0 - cos_a)
    budget.need(cap / w**2)
    out = []
    for axis in range(3):
        rest = [i for i in range(3) if i != axis]
        for sign in (-1.0, 1.0):

            def face(u, v, axis=axis, rest=rest, sign=sign):
                p = np.empty((len(u), 3))
                p[:, rest[0]] = u
                p[:, rest[1]] = v
                p[:, axis] = sign * radius
                return radius * p / np.linalg.norm(p, axis=1, keepdims=True)

            ii, jj = _chart_cells(n, -radius, w, face, c, r + cover, budget)
            if len(ii):
                out.append(face(-radius + (ii + 0.5) * w, -radius + (jj + 0.5) * w))
    return np.concatenate(out) if out else np.zeros((0, 3))


def _arc_halfwidth(rho_lo, rho_hi, rho_c: float, reach: float) -> np.ndarray:
    """Half-width (rad) of the range of polar angles, about the angle of a point at distance
    ``rho_c`` from the origin, at which some point of radius in [rho_lo, rho_hi] (arrays)
    lies within ``reach`` of it: np.pi for every angle, NaN for none."""
    rho_lo, rho_hi = np.asarray(rho_lo, dtype=float), np.asarray(rho_hi, dtype=float)
    # the widest angle is at the tangent radius sqrt(rho_c^2 - reach^2), clipped to the
    # radii both in [rho_lo, rho_hi] and within reach; by the law of cosines
    # sin^2(delta / 2) = (reach^2 - (rho - rho_c)^2) / (4 rho rho_c)
    lo, hi = np.maximum(rho_lo, rho_c - reach), np.minimum(rho_hi, rho_c + reach)
    rho = np.clip(np.sqrt(max(rho_c - reach, 0.0) * (rho_c + reach)), lo, hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        s2 = (reach - rho + rho_c) * (reach + rho - rho_c) / (4.0 * rho * rho_c)
        delta = 2.0 * np.arcsin(np.sqrt(np.clip(s2, 0.0, 1.0)))
    delta = np.where((s2 >= 1.0) | ~(rho > 0) | (rho_lo <= reach - rho_c), np.pi, delta)
    return np.where(lo > hi, np.nan, delta)


def _arc_runs(n: np.ndarray, phi_c: float, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start, count): per ring of n[i] equal angular cells (cell j spans [j, j + 1] * 2 pi / n),
    the run of cells start, start + 1, ... (mod n) that meets [phi_c - delta, phi_c + delta],
    with one cell to spare on each side; count 0 where delta is NaN."""
    width = TWO_PI / n
    with np.errstate(invalid="ignore"):
        first = np.floor((phi_c - delta) / width) - 1
        last = np.floor((phi_c + delta) / width) + 1
        whole = (delta >= np.pi) | (last - first + 1 >= n)
    none = np.isnan(delta)
    start = np.where(whole | none, 0, np.nan_to_num(first)).astype(np.int64)
    count = np.where(none, 0, np.where(whole, n, np.nan_to_num(last - first + 1))).astype(np.int64)
    return start, count


def _ring_count(radius: float, cover: float) -> int:
    """Angular cells on a circle of ``radius``: arcs ≤ sqrt(2) cover, so that with height
    steps ≤ sqrt(2) cover a cell's points lie within cover of its centre."""
    return max(3, int(np.ceil(np.pi * radius / (cover / SQRT2))))


def _disc(radius: float, z: float, cover: float, window=None, *, budget: _Budget) -> np.ndarray:
    keep_u = keep_v = None
    if window is not None:
        c, reach = window
        if abs(c[2] - z) > reach:
            return np.zeros((0, 3))
        keep_u, keep_v = (c[0] - reach, c[0] + reach), (c[1] - reach, c[1] + reach)
    uv = _face_grid(2 * radius, 2 * radius, cover, keep_u, keep_v, budget=budget)
    # keep the grid cells that meet the disc: centres within radius + half-diagonal
    keep = np.linalg.norm(uv, axis=1) <= radius + cover
    uv = uv[keep]
    return np.column_stack([uv, np.full(len(uv), z)])


def _cylinder_surface(radius: float, length: float, cover: float, window=None, *, budget: _Budget) -> np.ndarray:
    # side: cells of height dz and arc ≤ radius * dphi; half-diagonal ≤ cover (chord ≤ arc)
    step = cover * SQRT2
    n = _ring_count(radius, cover)
    if window is None:
        z = _grid(-length / 2, length / 2, step)
        start, count = 0, n
    else:
        # the cells that may hold a point within reach = radius + cover of the centre
        c, r = window
        reach = r + cover
        z = _grid(-length / 2, length / 2, step, (c[2] - reach, c[2] + reach))
        start, count = _arc_runs(
            np.array([n]), np.arctan2(c[1], c[0]), _arc_halfwidth([radius], [radius], np.hypot(c[0], c[1]), reach)
        )
        start, count = int(start[0]), int(count[0])
        window = (c, reach)
    budget.take(len(z) * count)
    cells = np.sort((start + np.arange(count)) % n)
    phi = (cells + 0.5) * TWO_PI / n
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    side = np.stack([radius * np.cos(pp), radius * np.sin(pp), zz], axis=-1).reshape(-1, 3)
    return np.concatenate(
        [
            side,
            _disc(radius, -length / 2, cover, window, budget=budget),
            _disc(radius, length / 2, cover, window, budget=budget),
        ]
    )


def _cone_surface(radius: float, length: float, cover: float, window=None, *, budget: _Budget) -> np.ndarray:
    # side: rings at slant steps ds ≤ sqrt(2) cover; a ring's radius shrinks linearly to
    # the apex at +z. A side point at slant distance ≤ ds / 2 from ring i, radius ρ ≤ ρ_max
    # (the band's outer radius) and angle ≤ π / n_i from a ring sample of radius ρ_i lies
    # within sqrt(ds^2 / 4 + ρ ρ_i (π / n_i)^2) ≤ cover of it when n_i ≥ sqrt(2) π ρ_max / cover.
    slant = np.hypot(radius, length)
    n_s, ds = _grid_steps(0.0, slant, cover * SQRT2)  # s: distance from the base rim along the slant
    base_window = None
    if window is None:
        first, last = 0, n_s - 1
    else:
        c, r = window
        reach = r + cover
        rho_c, phi_c = np.hypot(c[0], c[1]), np.arctan2(c[1], c[0])
        # the slant range whose height and radius can lie within reach
        s_lo = max((c[2] - reach + length / 2) / length, 1.0 - (rho_c + reach) / radius) * slant
        s_hi = min((c[2] + reach + length / 2) / length, 1.0 - (rho_c - reach) / radius) * slant
        first = int(max(0.0, np.floor(s_lo / ds) - 1))
        last = int(min(n_s - 1.0, np.floor(s_hi / ds) + 1))
        base_window = (c, reach)
    side = []
    for chunk in range(first, last + 1, 1 << 16):  # rings in chunks: bounded memory before the budget
        idx = np.arange(chunk, min(chunk + (1 << 16), last + 1))
        s = (idx + 0.5) * ds
        rho = radius * (1.0 - s / slant)
        z = -length / 2 + length * (s / slant)
        rho_max = radius * (1.0 - np.maximum(s - ds / 2, 0.0) / slant)
        rho_min = radius * (1.0 - np.minimum(s + ds / 2, slant) / slant)
        n = np.maximum(3, np.ceil(SQRT2 * np.pi * rho_max / cover)).astype(np.int64)
        if window is None:
            start, count = np.zeros(len(idx), dtype=np.int64), n
        else:
            start, count = _arc_runs(n, phi_c, _arc_halfwidth(rho_min, rho_max, rho_c, reach))
        budget.take(count.sum())
        ring = np.repeat(np.arange(len(idx)), count)
        k = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        phi = ((start[ring] + k) % n[ring] + 0.5) * TWO_PI / n[ring]
        side.append(np.column_stack([rho[ring] * np.cos(phi), rho[ring] * np.sin(phi), z[ring]]))
    side = np.concatenate(side) if side else np.zeros((0, 3))
    return np.concatenate(
        [_disc(radius, -length / 2, cover, base_window, budget=budget), side, np.array([[0.0, 0.0, length / 2]])]
    )


def _lattice(tri: np.ndarray, n_sub: np.ndarray, *, budget: _Budget) -> list:
    """Vertices of the subdivision of each triangle tri[t] (t, 3, 3) into n_sub[t]^2 similar
    triangles (those with n_sub > 1), grouped by n_sub in increasing order."""
    out = []
    levels = np.unique(n_sub)
    budget.take(sum(int((n_sub == n).sum()) * (n + 1) * (n + 2) // 2 for n in levels if n > 1))
    for n in levels:
        if n == 1:
            continue
        sel = tri[n_sub == n]
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j) <= n
        a = (i[keep] / n)[:, None]
        b = (j[keep] / n)[:, None]
        w = np.hstack([1 - a - b, a, b])  # (k, 3) barycentric
        out.append(np.einsum("kb,tbd->tkd", w, sel).reshape(-1, 3))
    return out


def _closest_in_triangle(p: np.ndarray, length: float, cu: float, h: float) -> np.ndarray:
    """(m, 2) the points of the triangle (0, 0), (length, 0), (cu, h), h ≥ 0, nearest to p (m, 2)."""
    corners = np.array([[0.0, 0.0], [length, 0.0], [cu, h]])
    best = p.copy()
    best_d = np.full(len(p), np.inf)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        e = corners[b] - corners[a]
        t = np.clip(((p - corners[a]) @ e) / max(e @ e, 1e-300), 0.0, 1.0)
        q = corners[a] + t[:, None] * e
        d = np.linalg.norm(p - q, axis=1)
        closer = d < best_d
        best[closer], best_d[closer] = q[closer], d[closer]
    # inside (on the left of every edge, counter-clockwise): the point itself
    x, y = p[:, 0], p[:, 1]
    inside = (y >= 0) & (h * x - cu * y >= 0) & ((length - cu) * y + h * (x - length) <= 0)
    best[inside] = p[inside]
    return best


def _clipped_triangle(tri: np.ndarray, cover: float, window, budget) -> np.ndarray:
    """Samples covering the part of triangle tri (3, 3) within the window ball ``(c, reach)``:
    centres of a square grid in the triangle's plane (half-diagonal ≤ cover, aligned with its
    longest edge) over the cells that meet both the triangle and the window's disc in that
    plane, each moved to the nearest point of the triangle (a 1-Lipschitz map that fixes the
    triangle, so every triangle point in a kept cell lies within cover of its sample)."""
    c, reach = window
    edges = np.linalg.norm(tri - np.roll(tri, 1, axis=0), axis=1)  # edge k: vertex k-1 -> k
    k = int(np.argmax(edges))
    a, b, o = tri[k - 1], tri[k], tri[(k + 1) % 3]
    length = float(edges[k])
    e1 = (b - a) / length
    normal = np.cross(b - a, o - a)
    norm = np.linalg.norm(normal)
    if not norm > 1e-12 * length * length:  # a sliver of no width: any normal will do
        normal = np.cross(e1, np.eye(3)[int(np.argmin(np.abs(e1)))])
        norm = np.linalg.norm(normal)
    normal = normal / norm
    e2 = np.cross(normal, e1)
    cu, h = float((o - a) @ e1), max(float((o - a) @ e2), 0.0)
    dist = float((c - a) @ normal)
    if abs(dist) > reach:
        return np.zeros((0, 3))
    rw = np.sqrt(max(reach * reach - dist * dist, 0.0))
    wc = np.array([(c - a) @ e1, (c - a) @ e2])
    step = cover * SQRT2
    u_lo, u_hi = min(0.0, cu), max(length, cu)
    u = _grid(u_lo, u_hi, step, (wc[0] - rw, wc[0] + rw))
    v = _grid(0.0, h, step, (wc[1] - rw, wc[1] + rw))
    budget.take(len(u) * len(v))
    if not len(u) or not len(v):
        return np.zeros((0, 3))
    half = 0.5 * np.hypot(_grid_steps(u_lo, u_hi, step)[1], _grid_steps(0.0, h, step)[1])
    p = np.stack(np.meshgrid(u, v, indexing="ij"), axis=-1).reshape(-1, 2)
    p = p[np.linalg.norm(p - wc, axis=1) <= rw + half]  # cells that may meet the window's disc
    q = _closest_in_triangle(p, length, cu, h)
    q = q[np.linalg.norm(p - q, axis=1) <= half * (1 + 1e-9) + 1e-12 * length]  # cells that meet it
    return a + q[:, :1] * e1 + q[:, 1:] * e2


def _mesh_surface(vertices: np.ndarray, faces: np.ndarray, cover: float, window=None, *, budget: _Budget) -> np.ndarray:
    # subdivide each triangle into n^2 similar triangles with edges ≤ 1.5 cover; a
    # triangle is covered by its vertices to within (longest edge) / sqrt(3). With a
    # window ``(c, r)``: only triangles whose bounding ball meets the ball of radius
    # reach = r + cover about c, and those subdivided more than _LATTICE_MAX times are
    # sampled only within the window (_clipped_triangle)
    vertices = np.asarray(vertices, dtype=float)
    tri = vertices[faces]
    out = [vertices]
    if window is None:
        edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
        n_sub = np.maximum(1, np.ceil(edges / (1.5 * cover))).astype(int)
        return np.concatenate(out + _lattice(tri, n_sub, budget=budget))
    c, r = window
    reach = r + cover
    # bounding balls about the centroids, in chunks (bounded memory for large meshes)
    near = np.zeros(len(tri), dtype=bool)
    for s in range(0, len(tri), 1 << 16):
        t = tri[s : s + (1 << 16)]
        g = t.mean(axis=1)
        rad = np.linalg.norm(t - g[:, None], axis=2).max(axis=1)
        slack = 1e-12 * (np.abs(g).max(axis=1) + rad + reach)
        near[s : s + len(t)] = np.linalg.norm(g - c, axis=1) <= reach + rad + slack
    tri = tri[near]
    edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    n_sub = np.maximum(1, np.ceil(edges / (1.5 * cover))).astype(int)
    small = n_sub <= _LATTICE_MAX
    out += _lattice(tri[small], n_sub[small], budget=budget)
    out += [_clipped_triangle(t, cover, (c, reach), budget) for t in tri[~small]]
    return np.concatenate(out)


def _where(shape: Shape, pose: np.ndarray, cover: float, window) -> str:
    """The surface a sample budget is spent on, for BuildError messages."""
    s = "the surface of %s at (%.6g, %.6g, %.6g)" % ((shape.describe(),) + tuple(pose[:3, 3]))
    if window is not None:
        s += " within %.6g m of (%.6g, %.6g, %.6g)" % ((float(window[1]),) + tuple(window[0]))
    return s + ", sampled every %.3g m," % cover


def surface_samples(shape: Shape, pose: np.ndarray, cover: float, window=None) -> np.ndarray:
    """(m, 3) float — points that cover the surface of ``shape`` at ``pose`` to within ``cover`` m.

    window : ``(centre (3,), radius)`` in the same frame as ``pose``, optional — only the
        part of the surface inside that ball needs covering: every surface point inside
        it lies within ``cover`` of a returned point, and only that part of the surface
        (with a border of a few cells) is sampled; points farther than radius + cover
        from the centre are dropped (boxes keep those of the grid cells that meet the
        ball's bounding box).

    Raises BuildError when that needs more than ``MAX_SAMPLES`` points.
    """
    if not cover > 0:
        raise ValueError("cover must be positive")
    k = shape.kind
    local_window = None
    if window is not None:
        centre, radius = np.asarray(window[0], dtype=float), float(window[1])
        c_local = (centre - pose[:3, 3]) @ pose[:3, :3]
        if np.linalg.norm(c_local) > radius + shape.bounding_radius():
            return np.zeros((0, 3))
        local_window = (c_local, radius)
    budget = _Budget(lambda: _where(shape, pose, cover, window), MAX_SAMPLES)
    if k is ShapeKind.BOX:
        local = _box_surface(shape.size, cover, local_window, budget=budget)
    elif k is ShapeKind.SPHERE:
        local = _sphere_surface(shape.radius, cover, local_window, budget=budget)
    elif k is ShapeKind.CYLINDER:
        local = _cylinder_surface(shape.radius, shape.length, cover, local_window, budget=budget)
    elif k is ShapeKind.CONE:
        local = _cone_surface(shape.radius, shape.length, cover, local_window, budget=budget)
    else:
        local = _mesh_surface(shape.vertices, shape.faces, cover, local_window, budget=budget)
    if local_window is not None and k is not ShapeKind.BOX:
        c_local, radius = local_window
        local = local[np.linalg.norm(local - c_local, axis=1) <= radius + cover]
    return local @ pose[:3, :3].T + pose[:3, 3]


def _profile_distance(rho: np.ndarray, z: np.ndarray, radius: float, length: float, cone: bool) -> np.ndarray:
    """Distance in the (rho, z) half-plane to the profile of a cylinder or cone solid."""
    h = length / 2
    if not cone:
        dr = np.maximum(rho - radius, 0.0)
        dz = np.maximum(np.abs(z) - h, 0.0)
        return np.hypot(dr, dz)
    # triangle (0, -h), (radius, -h), (0, h); inside when below the slant and above the base
    inside = (z >= -h) & (z <= h) & (rho <= radius * (h - z) / length)
    # distance to the three edges
    d_base = np.hypot(np.maximum(rho - radius, 0.0), z + h)  # base edge from (0,-h) to (radius,-h)
    ax, az, bx, bz = radius, -h, 0.0, h
    ex, ez = bx - ax, bz - az
    t = np.clip(((rho - ax) * ex + (z - az) * ez) / (ex * ex + ez * ez), 0.0, 1.0)
    d_slant = np.hypot(rho - (ax + t * ex), z - (az + t * ez))
    d_axis = np.where((z >= -h) & (z <= h), rho, np.inf)  # the axis edge (only matters for rho < 0: never)
    d = np.minimum(np.minimum(d_base, d_slant), d_axis)
    return np.where(inside, 0.0, d)


def solid_distance(
    shape: Shape, pose: np.ndarray, points: np.ndarray, *, mesh_index=None, upper: float = np.inf
) -> np.ndarray:
    """(m,) float — a lower bound of the distance (m) from ``points`` (m, 3) to the solid shape at ``pose``.

    Exact for primitives. For meshes, ``mesh_index`` (from :func:`mesh_distance_index`)
    gives the distance to dense surface samples minus their cover radius, and 0 inside
    a watertight mesh; a mesh distance beyond ``upper`` may come back as +inf (the
    nearest-sample search stops there, which is what makes mesh links affordable).
    """
    local = (points - pose[:3, 3]) @ pose[:3, :3]
    k = shape.kind
    if k is ShapeKind.BOX:
        q = np.abs(local) - 0.5 * np.asarray(shape.size)
        return np.linalg.norm(np.maximum(q, 0.0), axis=1)
    if k is ShapeKind.SPHERE:
        return np.maximum(np.linalg.norm(local, axis=1) - shape.radius, 0.0)
    if k in (ShapeKind.CYLINDER, ShapeKind.CONE):
        rho = np.hypot(local[:, 0], local[:, 1])
        return _profile_distance(rho, local[:, 2], shape.radius, shape.length, k is ShapeKind.CONE)
    if mesh_index is None:
        mesh_index = mesh_distance_index(shape)
    tree, cover, mesh = mesh_index
    bound = (upper + cover) * (1.0 + 1e-9) + 1e-12 if np.isfinite(upper) else np.inf
    d, _ = tree.query(local, workers=-1, distance_upper_bound=bound)
    d = np.maximum(d - cover, 0.0)
    if mesh is not None:
        d[mesh.contains(local)] = 0.0
    return d


def mesh_distance_index(shape: Shape, cover: float | None = None):
    """A KD-tree over dense surface samples of a mesh (and the mesh for inside tests when watertight)."""
    import trimesh
    from scipy.spatial import cKDTree

    if cover is None:
        ext = np.ptp(shape.vertices, axis=0).max() if len(shape.vertices) else 1.0
        cover = max(ext / 200.0, 1e-4)
    budget = _Budget(lambda: _where(shape, np.eye(4), cover, None), MAX_SAMPLES)
    pts = _mesh_surface(np.asarray(shape.vertices), np.asarray(shape.faces), cover, budget=budget)
    mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
    return cKDTree(pts), cover, (mesh if mesh.is_watertight else None)


def contains(shape: Shape, pose: np.ndarray | None, points: np.ndarray) -> np.ndarray:
    """(m,) bool — points (m, 3) inside the solid shape at ``pose`` (None: the points are in the
    shape's frame already); meshes only when watertight, else False."""
    local = points if pose is None else (points - pose[:3, 3]) @ pose[:3, :3]
    k = shape.kind
    if k is ShapeKind.BOX:
        return np.all(np.abs(local) <= 0.5 * np.asarray(shape.size), axis=1)
    if k is ShapeKind.SPHERE:
        return np.linalg.norm(local, axis=1) <= shape.radius
    if k in (ShapeKind.CYLINDER, ShapeKind.CONE):
        rho = np.hypot(local[:, 0], local[:, 1])
        return _profile_distance(rho, local[:, 2], shape.radius, shape.length, k is ShapeKind.CONE) == 0.0
    import trimesh

    mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
    if not mesh.is_watertight:
        return np.zeros(len(points), dtype=bool)
    return mesh.contains(local)


def can_enclose(shape: Shape) -> bool:
    """Whether the shape is a solid that something could sit inside (false for open meshes)."""
    if shape.kind is not ShapeKind.MESH:
        return True
    import trimesh

    return trimesh.Trimesh(shape.vertices, shape.faces, process=False).is_watertight


def reference_points(shape: Shape) -> np.ndarray:
    """(r, 3) float — one point inside or on each connected part of the shape, in its frame."""
    if shape.kind is not ShapeKind.MESH:
        return np.zeros((1, 3))
    import trimesh

    mesh = trimesh.Trimesh(shape.vertices, shape.faces, process=False)
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))
    firsts = np.unique(labels, return_index=True)[1]
    return np.asarray(shape.vertices)[np.asarray(shape.faces)[firsts, 0]]
