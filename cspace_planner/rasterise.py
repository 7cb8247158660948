"""Shapes as point sets and distance fields, with the error bounds the engine certifies.

Pure functions of arrays. ``surface_samples`` returns points that cover a shape's
surface to a guaranteed radius (every surface point lies within ``cover`` of a
sample); ``solid_distance`` returns a lower bound of the distance to the solid
shape (0 inside), exact for primitives; ``contains`` tests points against the solid.
"""

from __future__ import annotations

import numpy as np

from .geometry import Shape, ShapeKind

SQRT2 = np.sqrt(2.0)


def _grid(lo: float, hi: float, step: float, keep=None) -> np.ndarray:
    """Centres of ceil((hi - lo) / step) equal cells tiling [lo, hi]; with ``keep = (a, b)``
    only the cells that meet [a, b]."""
    n = max(1, int(np.ceil((hi - lo) / step - 1e-12)))
    w = (hi - lo) / n
    if keep is None:
        return lo + (np.arange(n) + 0.5) * w
    first = max(0, int(np.floor((keep[0] - lo) / w)))
    last = min(n - 1, int(np.floor((keep[1] - lo) / w)))
    return lo + (np.arange(first, last + 1) + 0.5) * w


def _face_grid(u_len: float, v_len: float, cover: float, keep_u=None, keep_v=None) -> np.ndarray:
    """(m, 2) centres of a grid on a u_len × v_len rectangle centred at 0, half-diagonal ≤ cover."""
    step = cover * SQRT2
    u = _grid(-u_len / 2, u_len / 2, step, keep_u)
    v = _grid(-v_len / 2, v_len / 2, step, keep_v)
    return np.stack(np.meshgrid(u, v, indexing="ij"), axis=-1).reshape(-1, 2)


def _box_surface(size, cover: float, window=None) -> np.ndarray:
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
                if keep_u[1] < -size[rest[0]] / 2 or keep_u[0] > size[rest[0]] / 2 or \
                        keep_v[1] < -size[rest[1]] / 2 or keep_v[0] > size[rest[1]] / 2:
                    continue
            uv = _face_grid(size[rest[0]], size[rest[1]], cover, keep_u, keep_v)
            p = np.empty((len(uv), 3))
            p[:, rest[0]] = uv[:, 0]
            p[:, rest[1]] = uv[:, 1]
            p[:, axis] = sign * size[axis] / 2
            out.append(p)
    return np.concatenate(out) if out else np.zeros((0, 3))


def _sphere_surface(radius: float, cover: float) -> np.ndarray:
    # the radial projection of a cube of half-size r onto the sphere is 1-Lipschitz
    # and onto, so a cover of the cube's surface projects to a cover of the sphere
    pts = _box_surface((2 * radius,) * 3, cover)
    return radius * pts / np.linalg.norm(pts, axis=1, keepdims=True)


def _ring(radius: float, z: np.ndarray, cover: float) -> np.ndarray:
    """Points on a cylinder side of ``radius`` at heights ``z``: angular steps with chord ≤ cover."""
    n = max(3, int(np.ceil(np.pi * radius / (cover / SQRT2))))
    phi = (np.arange(n) + 0.5) * 2 * np.pi / n
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    return np.stack([radius * np.cos(pp), radius * np.sin(pp), zz], axis=-1).reshape(-1, 3)


def _disc(radius: float, z: float, cover: float) -> np.ndarray:
    uv = _face_grid(2 * radius, 2 * radius, cover)
    # keep the grid cells that meet the disc: centres within radius + half-diagonal
    keep = np.linalg.norm(uv, axis=1) <= radius + cover
    uv = uv[keep]
    return np.column_stack([uv, np.full(len(uv), z)])


def _cylinder_surface(radius: float, length: float, cover: float) -> np.ndarray:
    # side: cells of height dz and arc ≤ radius * dphi; half-diagonal ≤ cover
    step = cover * SQRT2
    z = _grid(-length / 2, length / 2, step)
    return np.concatenate([_ring(radius, z, cover), _disc(radius, -length / 2, cover),
                           _disc(radius, length / 2, cover)])


def _cone_surface(radius: float, length: float, cover: float) -> np.ndarray:
    # side: rings at slant steps; a ring's radius shrinks linearly to the apex at +z
    slant = np.hypot(radius, length)
    step = cover * SQRT2
    s = _grid(0.0, slant, step)  # distance from the base rim along the slant
    pts = [_disc(radius, -length / 2, cover)]
    for si in s:
        frac = si / slant
        r = radius * (1.0 - frac)
        z = -length / 2 + length * frac
        if r <= cover / SQRT2:
            pts.append(np.array([[0.0, 0.0, z]]))
        else:
            pts.append(_ring(r, np.array([z]), cover))
    pts.append(np.array([[0.0, 0.0, length / 2]]))
    return np.concatenate(pts)


def _mesh_surface(vertices: np.ndarray, faces: np.ndarray, cover: float) -> np.ndarray:
    # subdivide each triangle into n^2 similar triangles with edges ≤ 1.5 cover; a
    # triangle is covered by its vertices to within (longest edge) / sqrt(3)
    tri = vertices[faces]
    edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    n_sub = np.maximum(1, np.ceil(edges / (1.5 * cover))).astype(int)
    out = [vertices]
    for n in np.unique(n_sub):
        if n == 1:
            continue
        sel = tri[n_sub == n]
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j) <= n
        a = (i[keep] / n)[:, None]
        b = (j[keep] / n)[:, None]
        w = np.hstack([1 - a - b, a, b])  # (k, 3) barycentric
        out.append(np.einsum("kb,tbd->tkd", w, sel).reshape(-1, 3))
    return np.concatenate(out)


def surface_samples(shape: Shape, pose: np.ndarray, cover: float, window=None) -> np.ndarray:
    """(m, 3) float — points that cover the surface of ``shape`` at ``pose`` to within ``cover`` m.

    window : ``(centre (3,), radius)`` in the same frame as ``pose``, optional — only the
        part of the surface inside that ball needs covering (samples elsewhere are dropped).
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
    if k is ShapeKind.BOX:
        local = _box_surface(shape.size, cover, local_window)
    elif k is ShapeKind.SPHERE:
        local = _sphere_surface(shape.radius, cover)
    elif k is ShapeKind.CYLINDER:
        local = _cylinder_surface(shape.radius, shape.length, cover)
    elif k is ShapeKind.CONE:
        local = _cone_surface(shape.radius, shape.length, cover)
    else:
        local = _mesh_surface(shape.vertices, shape.faces, cover)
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


def solid_distance(shape: Shape, pose: np.ndarray, points: np.ndarray, *, mesh_index=None,
                   upper: float = np.inf) -> np.ndarray:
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
    pts = _mesh_surface(np.asarray(shape.vertices), np.asarray(shape.faces), cover)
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
