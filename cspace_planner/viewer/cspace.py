"""The joint-space view of a C-space map, for the browser replay: a 2- or 3-joint map whole, a
larger one as its projection onto its first two or three joints.

This module owns how a map is drawn beside the robot: a box about 1 m wide in
which joint i runs from its lower limit (0) to its upper limit (1); the
C-obstacle cells coloured by the body found colliding (``CSpaceMap.level``);
the path as a line; and a marker at the current configuration, moved by the
replay's animation. To keep the page light, 2 joints are drawn as one flat
layer of quads (a quad per run of colliding cells along a row) and 3 joints as
the faces between colliding and free cells only (translucent, with the faces
where C-obstacles meet the joint limits drawn fainter still); maps finer than
``MAX_CELLS_2D`` / ``MAX_CELLS_3D`` cells per joint are reduced by blocks.

What is drawn is a :class:`ViewGrid` (:func:`view_grid`). A dense map of 2 or 3 joints is drawn
whole. A level tree (``engine.tree.LevelTree``) is drawn through its dense levels: the grid of
its first ``dense`` joints (normally 3) free for bodies 1 … dense, which the distal joints do not
move — a *projection*, which says nothing of the distal bodies. A dense map of 4 joints with its
levels projects onto its first three in the same way (a prefix cell that bodies 1–3 hit is
labelled 1–3 along the whole fourth axis).

The grid geometry is pure numpy (``quads_2d``, ``exposed_faces_3d``, ...,
each returning a :class:`GridMesh`); :func:`draw_cspace` turns it into meshcat objects.
"""

from __future__ import annotations

from typing import NamedTuple

import meshcat.geometry as mg
import numpy as np

from ..errors import ViewerError
from ..io.mapfile import BASE_LEVEL
from . import shapes as vs

# Largest number of cells drawn along one joint; finer maps are reduced by
# blocks (a block is drawn colliding when any of its cells collides).
MAX_CELLS_2D = 128
MAX_CELLS_3D = 64

# Colours of the bodies found colliding (level 1, 2, ...): no red, which the
# replay keeps for the obstacles.
PALETTE = np.array(
    [
        (0.12, 0.47, 0.71),
        (1.00, 0.50, 0.05),
        (0.17, 0.63, 0.17),
        (0.58, 0.40, 0.74),
        (0.55, 0.34, 0.29),
        (0.89, 0.47, 0.76),
        (0.74, 0.74, 0.13),
        (0.09, 0.75, 0.81),
    ]
)
BASE_COLOR = np.array((0.35, 0.35, 0.38))  # level BASE_LEVEL (255): the fixed base
UNKNOWN_COLOR = np.array((0.42, 0.48, 0.60))  # a map without levels


class GridMesh(NamedTuple):
    """Coloured triangles of a drawn grid, in the unit square or cube."""

    vertices: np.ndarray  # (V, 3) float
    faces: np.ndarray  # (F, 3) int, indices into vertices
    colors: np.ndarray  # (V, 3) float in [0, 1], one per vertex


class CSpaceView(NamedTuple):
    """What :func:`draw_cspace` returns."""

    marker: np.ndarray  # (f, 3) float: the marker's position in the view's frame at every animation frame
    lo: np.ndarray  # (3,) float: the world bounds of the view (box and labels), m
    hi: np.ndarray


class ViewGrid(NamedTuple):
    """The grid the C-space view draws (:func:`view_grid`): d = 2 or 3 joints."""

    free: np.ndarray  # (N_1, ..., N_d) bool: True where the drawn cell is free
    level: np.ndarray | None  # (N_1, ..., N_d) uint8: first body colliding (0 free, 255 the base), or None
    joint_names: tuple[str, ...]  # the d joints drawn, the map's first d
    lower: np.ndarray  # (d,) float — their limits, rad or m
    upper: np.ndarray  # (d,) float
    wrap: np.ndarray  # (d,) bool — continuous joints
    hidden: tuple[str, ...]  # the map's joints not drawn: () when the map is drawn whole

    @property
    def projection(self) -> bool:
        """True when the grid is a projection (bodies 1 … d only), not the map's whole C-space."""
        return bool(self.hidden)


VIEW_JOINTS = 3  # a larger map is projected onto its first VIEW_JOINTS joints


def view_grid(cmap, *, robot: str = "the robot") -> ViewGrid:
    """What the C-space view draws of ``cmap``.

    cmap : CSpaceMap (``free`` (N_1, ..., N_n) bool, ``level`` uint8 or None) or level tree
        (``dense_free`` (N_1, ..., N_dense) bool, ``dense_labels`` uint8 or None); both with
        ``joint_names``, ``lower``, ``upper``, ``wrap`` ((n,) each)
    robot : the robot's name, for the messages
    Returns the map whole for a dense map of 2 or 3 joints; the tree's dense levels for a level
    tree of 2 or 3 dense levels (a projection when the tree has more joints); the projection onto
    the first three joints of a dense map (or of a tree's dense levels) of 4 or more joints, which
    needs the levels.
    Raises ViewerError for a map of 1 joint, a tree of 1 dense level, a grid of 4 or more joints
    without levels (or with levels that vary along the joints the projection drops), or an
    object that is neither kind.
    """
    names = tuple(cmap.joint_names)
    lower, upper = np.asarray(cmap.lower, dtype=float), np.asarray(cmap.upper, dtype=float)
    wrap = np.asarray(getattr(cmap, "wrap", np.zeros(len(names), bool)), dtype=bool)
    free = getattr(cmap, "free", None)
    if free is not None:
        grid, level, what = np.asarray(free, dtype=bool), cmap.level, "dense map"
    elif getattr(cmap, "dense_free", None) is not None:
        grid, level, what = np.asarray(cmap.dense_free, dtype=bool), cmap.dense_labels, "level tree's dense levels"
        if grid.ndim < 2:
            raise ViewerError(
                "the C-space view of %s draws a level tree's dense levels, at least 2 of them; this tree has %d "
                "(%s): build it with dense_levels=2 or more" % (robot, grid.ndim, ", ".join(names[: grid.ndim]))
            )
    else:
        raise ViewerError(
            "the C-space view of %s draws dense maps and level trees; this map has neither a free grid nor dense "
            "levels (%d joints: %s)" % (robot, len(names), ", ".join(names))
        )
    d = grid.ndim
    if d > len(names) or (free is not None and d != len(names)) or d < 2:
        raise ViewerError(
            "the C-space view of %s draws dense maps of 2 or 3 joints (and projects larger maps onto their first "
            "three); this map has %d (%s)" % (robot, len(names), ", ".join(names))
        )
    if d > VIEW_JOINTS:
        if level is None:
            raise ViewerError(
                "the C-space view of %s projects a %s of %d joints (%s) onto its first %d only with its levels "
                "(the first body colliding in each cell); this map has none%s"
                % (
                    robot,
                    what,
                    d,
                    ", ".join(names[:d]),
                    VIEW_JOINTS,
                    ""
                    if free is not None
                    else " (a tree read from a file keeps its dense bits alone: rebuild it, or build it with "
                    "dense_levels=3)",
                )
            )
        grid, level = project_levels(grid, level, VIEW_JOINTS, robot=robot)
        d = VIEW_JOINTS
    return ViewGrid(
        grid,
        None if level is None else np.asarray(level, dtype=np.uint8),
        names[:d],
        lower[:d],
        upper[:d],
        wrap[:d],
        names[d:],
    )


def project_levels(free, level, keep: int, *, robot: str = "the robot") -> tuple[np.ndarray, np.ndarray]:
    """The grid of the first ``keep`` joints, free for bodies 1 … keep, from a grid of more joints.

    free : (N_1, ..., N_n) bool; level : same shape, uint8 — the first body colliding in each
        cell (0 free, 255 the base), as ``build_cspace`` labels them; keep < n
    A prefix cell (i_1 … i_keep) that a body 1 … keep (or the base) hits is labelled so in every
    cell below it; the others are free for bodies 1 … keep, whatever the later joints do.
    Returns ``(free, level)`` of shape (N_1, ..., N_keep).
    Raises ViewerError when the labels do not have that form (they vary along the later joints,
    or a free cell carries one).
    """
    free = np.asarray(free, dtype=bool)
    lev = np.asarray(level)
    early = ((lev >= 1) & (lev <= keep)) | (lev == BASE_LEVEL)
    later = tuple(range(keep, lev.ndim))
    every, some = early.all(axis=later), early.any(axis=later)
    first = lev[(slice(None),) * keep + (0,) * len(later)]
    if (
        not np.array_equal(every, some)
        or (free & early).any()
        or not np.all((lev == first[(...,) + (None,) * len(later)]) | ~early)
    ):
        raise ViewerError(
            "the C-space map of %s cannot be projected onto its first %d joints: its levels are not a build's "
            "(a prefix cell hit by bodies 1-%d must carry that level along every later joint, and no free cell a level)"
            % (robot, keep, keep)
        )
    return ~every, np.where(every, first, 0).astype(np.uint8)


def level_table(body_rgb=None) -> np.ndarray:
    """(256, 3) float — display colour of every level (0 = unknown, k = body k, 255 = the base).

    body_rgb : optional sequence, entry k the (r, g, b) of body k or None (entry 0, the
        base, unused). Bodies with a colour keep it, so that a C-obstacle has the colour
        of the link that hits; the others take ``PALETTE``'s; if two bodies would then look
        alike, every body takes ``PALETTE``'s.
    """
    table = np.tile(UNKNOWN_COLOR, (256, 1))
    k = np.arange(1, BASE_LEVEL)
    table[1:BASE_LEVEL] = PALETTE[(k - 1) % len(PALETTE)]
    table[BASE_LEVEL] = BASE_COLOR
    n = 0 if body_rgb is None else min(len(body_rgb) - 1, 254)
    if n > 0:
        own = table[1 : n + 1].copy()
        for i, c in enumerate(body_rgb[1 : n + 1]):
            if c is not None:
                own[i] = tuple(c)[:3]
        gaps = np.linalg.norm(own[:, None] - own[None], axis=-1) + 10.0 * np.eye(n)
        if gaps.min() > 0.2:
            table[1 : n + 1] = own
    return table


def level_colors(level, table=None) -> np.ndarray:
    """(k, 3) float — colour of each level in ``level`` ((k,) int; 0 = no level known)."""
    table = level_table() if table is None else np.asarray(table, dtype=float)
    return table[np.clip(np.asarray(level).astype(np.int64).reshape(-1), 0, 255)]


def coarsen(occupied, level=None, limit: int = MAX_CELLS_3D):
    """Reduce a grid by blocks so that no axis has more than ``limit`` cells.

    occupied : (N_1, ..., N_d) bool — colliding cells
    level : same shape, uint8, optional — first body colliding (0 free, 255 base)
    Returns ``(occupied, level)`` of shape (ceil(N_i / f_i), ...) with integer factors
    f_i = ceil(N_i / limit): a block collides when any of its cells does, and its
    level is the smallest level found in it (255, the base, counts last).
    """
    occ = np.asarray(occupied, dtype=bool)
    factors = [max(1, -(-n // limit)) for n in occ.shape]
    if all(f == 1 for f in factors):
        return occ, (None if level is None else np.asarray(level))
    pad = [(0, (-n) % f) for n, f in zip(occ.shape, factors)]
    blocks = []
    for n, f in zip(np.pad(occ, pad).shape, factors):
        blocks += [n // f, f]
    inner = tuple(range(1, 2 * occ.ndim, 2))
    occ_c = np.pad(occ, pad).reshape(blocks).any(axis=inner)
    if level is None:
        return occ_c, None
    key = np.where(occ, np.asarray(level, dtype=np.int64), 256)
    key = np.pad(key, pad, constant_values=256).reshape(blocks).min(axis=inner)
    return occ_c, np.where(key == 256, 0, key).astype(np.uint8)


def _cell_levels(occ, level):
    return np.zeros(occ.shape, np.int64) if level is None else np.asarray(level, dtype=np.int64)


def quads_2d(occupied, level=None, table=None) -> GridMesh:
    """The colliding cells of a 2-D grid as flat quads in the unit square (z = 0).

    occupied : (N_1, N_2) bool; level : (N_1, N_2) uint8 or None; table : see :func:`level_colors`
    Joint 1 runs along x, joint 2 along y. Cells of one row (fixed joint-1 cell)
    with the same level are merged into one quad.
    Returns a GridMesh of 4r vertices and 2r faces (r quads).
    """
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim != 2:
        raise ValueError("quads_2d needs a 2-D grid, got shape %s" % (occ.shape,))
    n1, n2 = occ.shape
    label = np.where(occ, _cell_levels(occ, level) + 1, 0)  # 0 free, >= 1 colliding
    edge = np.full((n1, 1), -1)
    padded = np.hstack([edge, label, edge])
    change = padded[:, 1:] != padded[:, :-1]  # (n1, n2 + 1): a run boundary before column j
    rows, cols = np.nonzero(change)
    # consecutive boundaries of the same row delimit one run
    same_row = rows[1:] == rows[:-1]
    i = rows[:-1][same_row]
    j0 = cols[:-1][same_row]
    j1 = cols[1:][same_row]
    keep = label[i, j0] > 0
    i, j0, j1 = i[keep], j0[keep], j1[keep]
    lev = label[i, j0] - 1
    x0, x1 = i / n1, (i + 1) / n1
    y0, y1 = j0 / n2, j1 / n2
    zero = np.zeros_like(x0)
    verts = np.stack(
        [
            np.stack([x0, y0, zero], -1),
            np.stack([x1, y0, zero], -1),
            np.stack([x1, y1, zero], -1),
            np.stack([x0, y1, zero], -1),
        ],
        axis=1,
    ).reshape(-1, 3)
    base = 4 * np.arange(len(i))[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=1).reshape(-1, 3)
    colors = np.repeat(level_colors(lev if level is not None else np.zeros(len(i)), table), 4, axis=0)
    return GridMesh(verts, faces.astype(np.int64), colors)


def exposed_faces_3d(occupied, level=None, table=None, *, border: bool = False) -> GridMesh:
    """The surface of the colliding cells of a 3-D grid, in the unit cube.

    occupied : (N_1, N_2, N_3) bool; level : same shape, uint8, or None; table : see
    :func:`level_colors`
    border : False — the faces between a colliding cell and a free cell of the grid;
        True — the faces where a colliding cell meets the outside of the grid
    Faces are wound counter-clockwise seen from the free (or outer) side.
    Returns a GridMesh of 4k vertices and 2k faces (k cell faces).
    """
    occ = np.asarray(occupied, dtype=bool)
    if occ.ndim != 3:
        raise ValueError("exposed_faces_3d needs a 3-D grid, got shape %s" % (occ.shape,))
    shape = np.array(occ.shape, dtype=float)
    levels = _cell_levels(occ, level)
    # the outside counts as colliding (no face) for interfaces, as the only "free" for the border
    padded = np.pad(np.ones_like(occ) if border else occ, 1, constant_values=not border)
    verts, colors = [], []
    eye = np.eye(3)
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        for side in (0, 1):
            shift = [slice(1, -1)] * 3
            shift[a] = slice(2, None) if side else slice(0, -2)
            exposed = occ & ~padded[tuple(shift)]
            idx = np.argwhere(exposed)
            if not len(idx):
                continue
            p0 = idx.astype(float)
            p0[:, a] += side
            eb, ec = eye[b], eye[c]
            quad = [p0, p0 + eb, p0 + eb + ec, p0 + ec]
            if not side:
                quad = quad[::-1]  # outward normal -e_a
            verts.append(np.stack(quad, axis=1).reshape(-1, 3) / shape)
            lev = levels[tuple(idx.T)] if level is not None else np.zeros(len(idx))
            colors.append(np.repeat(level_colors(lev, table), 4, axis=0))
    if not verts:
        return GridMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 3)))
    verts = np.concatenate(verts)
    base = 4 * np.arange(len(verts) // 4)[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=1).reshape(-1, 3)
    return GridMesh(verts, faces.astype(np.int64), np.concatenate(colors))


def unit_coordinates(q, lower, upper, wrap):
    """Joint values in the unit box of the map view.

    q : (m, d) float — URDF joint values, rad or m; lower, upper : (d,) float;
    wrap : (d,) bool — continuous joints, taken modulo 2 pi into [lower, lower + 2 pi)
    Returns ``(u, joined)``: u (m, d) float in [0, 1]; joined (m - 1,) bool, False
    where a continuous joint crosses the seam between two rows (draw no line there).
    """
    q = np.asarray(q, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    wrap = np.asarray(wrap, dtype=bool)
    q = np.where(wrap, lower + np.mod(q - lower, 2.0 * np.pi), q)
    u = np.clip((q - lower) / (upper - lower), 0.0, 1.0)
    jump = np.abs(np.diff(u, axis=0)) > 0.5
    joined = ~np.any(jump & wrap, axis=1)
    return u, joined


# Local frame of the view → world: 2 joints as a panel square to the camera
# (joint 1 to the right, joint 2 up, w towards the camera); 3 joints as an
# upright box (joint 1 along +y, joint 2 along -x, joint 3 up; the camera is at +x).
_ROT_3D = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
# label orientations in the view's frame (columns: text right, text up, normal)
_LABEL_ROTS_2D = [np.eye(3), np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])]
_LABEL_ROTS_3D = [
    np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),  # front face, along joint 1
    np.array([[0.0, 0, -1], [-1, 0, 0], [0, 1, 0]]),  # left face, along joint 2
    np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]]),
]  # right of the front, along joint 3
FRAME_RGB = (0.25, 0.25, 0.28)
FREE_RGB = (0.99, 0.99, 0.99)
# the title lines above a projection: label squares of edge TITLE_SIZE (the text shrinks to fit
# their width), TITLE_STEP apart, in units of the view's size
TITLE_SIZE = 1.3
TITLE_STEP = 0.1


def _facing_rotation(towards) -> np.ndarray:
    """(3, 3) rotation whose z column points ``towards`` (3,), its x column horizontal."""
    d = np.asarray(towards, dtype=float)
    d = d / np.linalg.norm(d)
    right = np.cross(-d, [0.0, 0.0, 1.0])
    right = right / np.linalg.norm(right) if np.linalg.norm(right) > 1e-9 else np.array([0.0, 1.0, 0.0])
    return np.column_stack([right, np.cross(d, right), d])


def draw_cspace(
    node,
    grid: ViewGrid,
    q,
    lo,
    hi,
    *,
    labels,
    table,
    path_rgb,
    start_rgb,
    marker_rgb,
    title=(),
    facing=(1.0, 0.0, 0.0),
    size: float = 1.0,
) -> CSpaceView:
    """Draw ``grid`` in joint space at ``node``, beside the robot scene's +y side.

    node : meshcat Visualizer at the view's root
    grid : ViewGrid of 2 or 3 joints (:func:`view_grid`)
    q : (f, d) float — the replay's animation frames, the grid's joints only, rad or m
    lo, hi : (3,) float — world bounds of the robot scene, m
    labels : d str — axis captions; table : (256, 3) level colours (:func:`level_table`)
    title : str lines written above the view, top first (a projection says what it leaves out);
        none for a map drawn whole
    facing : (3,) float — direction towards the camera: a 2-joint view is turned square to it
    Returns the marker's position in the view's frame at every frame (for the animation)
    and the view's world bounds.
    """
    d = grid.free.ndim
    occ = ~np.asarray(grid.free, dtype=bool)
    u, joined = unit_coordinates(q, grid.lower, grid.upper, grid.wrap)
    gap = 0.25 * size
    pose = np.eye(4)
    if d == 2:
        pose[:3, :3] = _facing_rotation(facing)
        pose[:3, 3] = [0.5 * (lo[0] + hi[0]), hi[1] + gap, lo[2]]
        occ, level = coarsen(occ, grid.level, MAX_CELLS_2D)
        verts, faces, colors = quads_2d(occ, level, table)
        verts = verts * size + [0.0, 0.0, 0.002 * size]
        square = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]) * size
        node["free"].set_object(vs.colored_mesh(square, [[0, 1, 2], [0, 2, 3]], np.tile(FREE_RGB, (4, 1)), lit=False))
        if len(faces):
            node["obstacles"].set_object(vs.colored_mesh(verts, faces, colors, lit=False))
        points = np.column_stack([u * size, np.full(len(u), 0.004 * size)])
        marker = points + [0.0, 0.0, 0.01 * size]
        node["frame"].set_object(vs.box_edges([0, 0, 0.003 * size], [size, size, 0.003 * size], FRAME_RGB))
        label_at = [[0.5, -0.1, 0.003], [-0.1, 0.5, 0.003]]
        label_rots = _LABEL_ROTS_2D
        title_rot = np.eye(3)  # in the panel's plane, square to the camera
        title_base = np.array([0.5, 1.1, 0.003])
    else:
        pose[:3, :3] = _ROT_3D
        pose[:3, 3] = [0.5 * (lo[0] + hi[0]) + 0.5 * size, hi[1] + gap, lo[2]]
        occ, level = coarsen(occ, grid.level, MAX_CELLS_3D)
        verts, faces, colors = exposed_faces_3d(occ, level, table)
        if len(faces):
            node["obstacles"].set_object(vs.colored_mesh(verts * size, faces, colors, opacity=0.6))
        # where C-obstacles meet the joint limits: faint, so that they do not hide the inside
        verts, faces, colors = exposed_faces_3d(occ, level, table, border=True)
        if len(faces):
            node["limits"].set_object(vs.colored_mesh(verts * size, faces, colors, opacity=0.15))
        points = u * size
        marker = points
        node["frame"].set_object(vs.box_edges([0, 0, 0], [size] * 3, FRAME_RGB))
        label_at = [[0.5, 0.0, -0.1], [0.0, 0.5, -0.1], [1.1, 0.0, 0.5]]
        label_rots = _LABEL_ROTS_3D
        title_rot = _ROT_3D.T @ _facing_rotation(facing)  # square to the camera, above the box
        title_base = np.array([0.5, 0.5, 1.3])
    node.set_transform(pose)
    vs.polyline(node["path"], points, path_rgb, 0.006 * size, joined)
    node["start"].set_object(mg.Sphere(0.015 * size), vs.material(tuple(start_rgb) + (1.0,)))
    node["start"].set_transform(vs.translation(points[0]))
    node["marker"].set_object(mg.Sphere(0.03 * size), vs.material(tuple(marker_rgb) + (1.0,)))
    node["marker"].set_transform(vs.translation(marker[0]))
    # the title's lines, bottom line first at title_base, stacked along the text's up direction
    title_at = [title_base + TITLE_STEP * k * title_rot[:, 1] for k in range(len(title))][::-1]
    texts = [
        ("label%d" % (k + 1), text, at, rot, 0.8) for k, (text, at, rot) in enumerate(zip(labels, label_at, label_rots))
    ]
    texts += [
        ("title%d" % (k + 1), text, at, title_rot, TITLE_SIZE) for k, (text, at) in enumerate(zip(title, title_at))
    ]
    for name, text, at, rot, edge in texts:
        t = np.eye(4)
        t[:3, :3] = rot
        t[:3, 3] = np.asarray(at) * size
        node[name].set_object(vs.text_label(text, edge * size))
        node[name].set_transform(t)
    # the box and its labels (and the title's lines, end to end), for the framing
    lo_box = np.array([-0.15, -0.15, 0.0 if d == 2 else -0.15]) * size
    hi_box = np.array([1.15, 1.15, 0.01 if d == 2 else 1.15]) * size
    box = np.array(
        [[x, y, z] for x in (lo_box[0], hi_box[0]) for y in (lo_box[1], hi_box[1]) for z in (lo_box[2], hi_box[2])]
    )
    half = 0.5 * TITLE_SIZE * title_rot[:, 0]
    ends = [np.asarray(at) + sign * half + 0.05 * title_rot[:, 1] for at in title_at for sign in (-1.0, 1.0)]
    if ends:
        box = np.concatenate([box, np.array(ends) * size])
    world = box @ pose[:3, :3].T + pose[:3, 3]
    return CSpaceView(marker, world.min(axis=0), world.max(axis=0))
