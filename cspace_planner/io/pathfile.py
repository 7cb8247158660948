"""Path files: the JSON a planned path is written as, and reading one back, bounded and checked.

A path file (``cspace-plan plan -o PATH.json``) holds ``joint_names`` and ``path`` (rows of
joint values) and the record of how it was planned; ``cspace-plan view --path`` reads it.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import numpy as np

from ..errors import PathFileError

MAX_PATH_FILE = 64 * 2**20  # bytes of a --path file
# |joint value| in a path (a path file, and the command line's --start, --goal and --q), rad or m:
# a continuous joint may stand any number of turns out, as far as the planner and the exact
# checker take (1e6 rad); a bounded joint's values are held to its limits.
MAX_PATH_VALUE = 1e6


def path_document(chain, scene, result, cmap) -> dict:
    """The JSON document of a planned path (``cspace-plan plan -o``): the joint names, the
    waypoints, the planner's status and certificate, the robot, scene, locked joints and map."""
    return {
        "joint_names": list(chain.joint_names),
        "path": np.asarray(result.path).tolist(),
        "status": result.status,
        "planner": result.planner,
        "solve_time_s": float(result.solve_time_s),
        "certified": bool(result.certified),
        "reason": result.reason,
        "attached": list(result.meta.get("attached") or []),
        "robot": str(chain.source),
        "scene": str(scene.source) if scene.source else None,
        "locked": dict(chain.locked),
        "map": {
            "resolution": list(cmap.shape),
            "margin": float(cmap.meta.get("margin", 0.0)),
            "hash": cmap.meta.get("cache_key") or hash_of_map(cmap),
        },
    }


def hash_of_map(cmap) -> str:
    import hashlib

    free = getattr(cmap, "free", None)
    if free is None:  # a level tree: its dense levels' bits (the deeper rows grow as it is used)
        free = cmap.dense_free
    return hashlib.sha256(np.packbits(free.reshape(-1)).tobytes()).hexdigest()


def read_bounded(path: Path, limit: int, what: str) -> bytes:
    """The bytes of the regular file ``path``; PathFileError naming it when it cannot be read, is
    not a regular file (opened without blocking, so a FIFO is refused, not waited on) or holds
    more than ``limit`` bytes."""
    try:
        fd = os.open(
            path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0)
        )
    except (OSError, ValueError) as exc:
        raise PathFileError("%s: cannot read %s: %s" % (path, what, getattr(exc, "strerror", None) or exc)) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise PathFileError("%s: cannot read %s: not a regular file" % (path, what))
        if st.st_size > limit:
            raise PathFileError(
                "%s: %s of %d bytes is larger than the limit of %d bytes (%d MiB)"
                % (path, what, st.st_size, limit, limit // 2**20)
            )
        chunks, size = [], 0
        while size <= limit:  # the file may grow after fstat: read at most one byte past the limit
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > limit:
            raise PathFileError(
                "%s: %s is larger than the limit of %d bytes (%d MiB)" % (path, what, limit, limit // 2**20)
            )
        return b"".join(chunks)
    except OSError as exc:
        raise PathFileError("%s: cannot read %s: %s" % (path, what, exc.strerror or exc)) from None
    finally:
        os.close(fd)


def read_path_file(path, chain) -> np.ndarray:
    """(m, n) joint values of a path file written by ``plan -o``, for ``chain``. PathFileError naming
    the file and the field (row, joint) for anything else: not JSON, joint_names not the
    chain's list of names, rows not lists of n finite numbers, values outside the limits; not
    a regular file (a FIFO, a device such as /dev/zero), or larger than MAX_PATH_FILE bytes."""
    p = Path(path)
    try:
        doc = json.loads(read_bounded(p, MAX_PATH_FILE, "path file").decode("utf-8"))
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        raise PathFileError("%s: not a JSON path file: %s" % (p, str(exc)[:200])) from None
    if not isinstance(doc, dict) or "path" not in doc or "joint_names" not in doc:
        raise PathFileError("%s: not a cspace-plan path file (needs joint_names and path)" % p)
    names = doc["joint_names"]
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise PathFileError(
            "%s: joint_names must be a list of joint names (strings), got %s" % (p, json.dumps(names)[:200])
        )
    if names != list(chain.joint_names):
        raise PathFileError(
            "%s: path is for joints %s, the chain has %s"
            % (p, ", ".join(names) or "none", ", ".join(chain.joint_names))
        )
    rows = doc["path"]
    if not isinstance(rows, list) or not rows:
        raise PathFileError("%s: path must be a non-empty list of %d-value rows" % (p, chain.n))
    for i, row in enumerate(rows):
        if (
            not isinstance(row, list)
            or len(row) != chain.n
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)
        ):
            raise PathFileError(
                "%s: path row %d must be a list of %d numbers, got %s" % (p, i, chain.n, json.dumps(row)[:200])
            )
    arr = np.array(rows, dtype=float)
    for i, row in enumerate(arr):
        for name, v, lo, hi, w in zip(chain.joint_names, row, chain.lower, chain.upper, chain.wrap):
            tol = 1e-9 * max(1.0, abs(lo), abs(hi))
            if not np.isfinite(v) or (not w and not lo - tol <= v <= hi + tol) or abs(v) > MAX_PATH_VALUE:
                raise PathFileError(
                    "%s: path row %d: joint %s = %r is %s"
                    % (
                        p,
                        i,
                        name,
                        float(v),
                        "not finite" if not np.isfinite(v) else "outside its limits [%g, %g]" % (lo, hi),
                    )
                )
    return arr
