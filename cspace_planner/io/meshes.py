"""The one mesh loader: STL, OBJ, DAE, PLY... files read through trimesh.

``read_mesh_file`` gives a mesh ``Shape`` (collision geometry: the URDF reader and every scene
format load meshes here; the callers check the scale and the vertices it returns and name the
file in their errors); ``read_mesh_colour_parts`` gives a visual mesh's triangles grouped by
colour, for the viewer.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from ..model.geometry import Shape


class MeshProblem(StrEnum):
    """Why a mesh file gives no usable triangles."""

    UNREADABLE = "unreadable"  # the reader failed (MeshFileError.detail: its message)
    NON_FINITE = "non-finite"  # a vertex coordinate is NaN or infinite
    NO_TRIANGLES = "no triangles"


class Merge(StrEnum):
    """How the vertices of a mesh file are merged."""

    PARTS = "parts"  # trimesh's own reading: each part's vertices merged as it is loaded
    WHOLE = "whole"  # read unmerged, then merged as one mesh


class MeshFileError(ValueError):
    """A mesh file that gives no usable triangles, for a ``reason`` (a MeshProblem); the caller
    names the file and where it was referred to."""

    def __init__(self, reason: MeshProblem, detail: str = ""):
        super().__init__(detail or reason.value)
        self.reason, self.detail = reason, detail


def read_mesh_file(file, scale=(1.0, 1.0, 1.0), *, merge: Merge = Merge.PARTS) -> Shape:
    """A mesh Shape from a file (STL, OBJ, DAE, PLY, ... through trimesh; a file of several
    meshes is read as one), duplicate vertices merged, vertices multiplied by ``scale``.

    file : path; scale : 3 floats (applied as given: the caller checks them and the result)
    merge : Merge (or its value) — PARTS: trimesh's own reading, each part's vertices merged as
        it is loaded (vertices on texture or normal seams stay apart); WHOLE: read unmerged,
        then merged as one mesh. Either way a vertex that is not finite is MeshFileError
        (NON_FINITE), checked on the file's unmerged vertices (trimesh's merging would
        silently drop it with its triangles).

    MeshFileError for a file trimesh cannot read, or that holds no triangles.
    """
    import warnings

    try:
        merge = Merge(merge)
    except ValueError:
        raise ValueError("merge must be one of %s, got %r" % ([m.value for m in Merge], merge)) from None
    try:
        import trimesh
    except ImportError:  # pragma: no cover - trimesh comes with yourdfpy
        raise MeshFileError(MeshProblem.UNREADABLE, "reading mesh files needs the 'trimesh' package") from None
    whole = merge is Merge.WHOLE
    try:
        # trimesh warns (RuntimeWarning) on overflowing vertex values: the callers' checks report them
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            raw = trimesh.load(str(file), force="mesh", process=False)
            # checked unmerged: merging would silently drop the triangles of non-finite vertices
            vertices = np.asarray(getattr(raw, "vertices", np.zeros((0, 3))), dtype=float)
            if vertices.size and not np.all(np.isfinite(vertices)):
                raise MeshFileError(MeshProblem.NON_FINITE)
            if whole:
                mesh = raw
                if hasattr(mesh, "process"):
                    mesh.process()  # what trimesh.load does by default: merge duplicate vertices
            else:
                mesh = trimesh.load(str(file), force="mesh")  # each part merged as it is read
            if not isinstance(mesh, trimesh.Trimesh):
                raise MeshFileError(MeshProblem.NO_TRIANGLES)
            vertices = np.asarray(mesh.vertices, dtype=float).reshape(-1, 3)
            faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    except MeshFileError:
        raise
    except Exception as exc:  # trimesh raises many kinds for bad files
        raise MeshFileError(MeshProblem.UNREADABLE, str(exc)) from None
    if faces.size == 0:
        raise MeshFileError(MeshProblem.NO_TRIANGLES)
    s = np.asarray(scale, dtype=float)
    with np.errstate(all="ignore"):
        scaled = vertices * s
    return Shape.mesh(scaled, faces, source=str(file), scale=s)


def read_mesh_colour_parts(file, scale=(1.0, 1.0, 1.0)) -> list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
    """The triangles of a mesh file grouped by colour, for drawing (a visual mesh).

    Parameters
    ----------
    file : path
    scale : 3 floats, applied to the vertices as given

    Returns
    -------
    list of (vertices (V, 3) float m, faces (F, 3) int, rgb (3,) float in [0, 1] or None)
        Colours come from the file's materials (COLLADA, OBJ with MTL, glTF); a part without
        one (any STL) has None.

    Raises
    ------
    MeshFileError
        The file cannot be read (UNREADABLE), a vertex is not finite (NON_FINITE), or it holds
        no triangles (NO_TRIANGLES).
    """
    import warnings

    try:
        import trimesh

        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            loaded = trimesh.load(str(file), process=False)
    except Exception as exc:  # trimesh raises many kinds for bad files
        raise MeshFileError(MeshProblem.UNREADABLE, str(exc)) from None
    parts = loaded.dump() if isinstance(loaded, trimesh.Scene) else [loaded]
    groups: dict = {}
    for m in parts:
        if not hasattr(m, "faces") or not len(m.faces):
            continue
        if not np.all(np.isfinite(np.asarray(m.vertices, dtype=float))):
            raise MeshFileError(MeshProblem.NON_FINITE)
        material = getattr(getattr(m, "visual", None), "material", None)
        color = getattr(material, "main_color", None)
        key = None if color is None else tuple(int(c) for c in np.asarray(color)[:3])
        groups.setdefault(key, []).append(m)
    if not groups:
        raise MeshFileError(MeshProblem.NO_TRIANGLES)
    out = []
    for key, meshes in groups.items():
        offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
        v = np.concatenate([np.asarray(m.vertices, dtype=float) for m in meshes]) * np.asarray(scale, dtype=float)
        f = np.concatenate([np.asarray(m.faces, dtype=np.int64) + o for m, o in zip(meshes, offsets)])
        out.append((v, f, None if key is None else np.asarray(key, dtype=float) / 255.0))
    return out
