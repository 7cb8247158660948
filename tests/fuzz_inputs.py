"""Hypothesis strategies and runners for the fuzz suite (tests/cli/test_fuzz.py).

Every input is a valid bundled file changed by a drawn mutation: map bytes flipped,
truncated or with a header field rewritten, scene YAML leaves replaced by odd values,
.scene tokens replaced, URDF attributes given odd values (nan, inf, 1e308, empty,
lists), and joint strings drawn from the characters joint options are written with.

``run_main`` runs ``cspace_planner.cli.main(argv)`` in a forked copy of the test
process, so that a signal (a segfault in python-fcl, say) fails one example instead
of killing the test run; ``run_subprocess`` runs ``python -m cspace_planner.cli``.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import math
import os
import signal
import struct
import subprocess
import sys
import tempfile
import time
import traceback
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ROOT / "robots"
SCENES = ROOT / "scenes"
MAGIC = b"CSPACEMAP\n"

# -- odd values ------------------------------------------------------------------

ODD_FLOATS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e200, -1e200, 1e-300, 0.0, -0.0, -1.0, 1e6, 2.0**64]
ODD_TOKENS = [
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "Infinity",
    "1e308",
    "-1e308",
    "1e400",
    "-1e400",
    "1e200",
    "1e-320",
    "0",
    "-0",
    "-1",
    "0x10",
    "1_0",
    "abc",
    "",
    "1,2",
    "[1, 2, 3]",
    "None",
    "true",
    "99999999999",
]
ODD_YAML = ODD_FLOATS + [
    "",
    "abc",
    "nan",
    "1e400",
    [],
    [1],
    [1, 2],
    [1, 2, 3, 4],
    [[1, 2, 3]],
    {},
    {"a": 1},
    None,
    True,
    False,
    2**64,
    -(2**63),
    [math.nan, 0, 0],
    [0, 0, math.inf],
    [1e308, 1e308, 1e308],
    [0, 0, 0],
    [0, 0, 0, 0],
    "../",
    "/dev/zero",
    "planar_maze.yaml",
    "fuzz.yaml",
    "../scenes/fuzz.yaml",
    ["fuzz.yaml"],
    "tabletop.scene",
]


def odd_number_text() -> st.SearchStrategy[str]:
    """One attribute value: 0-4 space-separated tokens, odd ones and ordinary floats."""
    token = st.one_of(
        st.sampled_from(ODD_TOKENS),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.floats(-3, 3).map(lambda v: "%.3g" % v),
    )
    return st.one_of(st.sampled_from(ODD_TOKENS), st.lists(token, min_size=0, max_size=4).map(" ".join))


# -- map files -------------------------------------------------------------------


def split_map(data: bytes) -> tuple[int, int]:
    """(start, end) of the JSON header in the bytes of a map file."""
    fixed = len(MAGIC) + 12
    (_, head_len) = struct.unpack("<IQ", data[len(MAGIC) : fixed])
    return fixed, fixed + head_len


def _set_in(doc, path, value):
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _leaf_paths(node, prefix=()):
    """Every path to a leaf (and to every list / mapping) of a JSON or YAML document."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _leaf_paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _leaf_paths(v, prefix + (i,))
    return out


_DIGEST = 32  # format 2 and later end with a SHA-256 of everything before it


def _version(data: bytes) -> int:
    return struct.unpack("<I", data[len(MAGIC) : len(MAGIC) + 4])[0]


def _rewrite_header(data: bytes, edit, *, reseal: bool) -> bytes:
    """The map with ``edit`` applied to its JSON header and the length field kept consistent;
    with ``reseal``, the trailing SHA-256 recomputed (a well-formed file with other values)."""
    a, b = split_map(data)
    sealed = _version(data) >= 2
    body, trailer = (data[:-_DIGEST], data[-_DIGEST:]) if sealed else (data, b"")
    header = json.loads(body[a:b].decode())
    edit(header)
    head = json.dumps(header, sort_keys=True).encode()
    body = body[: len(MAGIC) + 4] + struct.pack("<Q", len(head)) + head + body[b:]
    if sealed and reseal:
        trailer = hashlib.sha256(body).digest()
    return body + trailer


@st.composite
def map_mutation(draw, data: bytes) -> tuple[str, bytes]:
    """(description, mutated bytes) of a map file's bytes. Descriptions of well-formed files with
    other header values (the checksum recomputed) start with 'resealed'."""
    a, b = split_map(data)
    kind = draw(
        st.sampled_from(
            ["flip", "header_flip", "header_digit", "header_field", "resealed", "resealed", "truncate", "append"]
        )
    )
    if kind == "truncate":
        n = draw(st.integers(0, len(data) - 1))
        return "truncate at %d" % n, data[:n]
    if kind == "append":
        extra = draw(st.binary(min_size=1, max_size=16))
        return "append %r" % extra, data + extra
    if kind in ("flip", "header_flip"):
        lo, hi = (0, len(data) - 1) if kind == "flip" else (a, b - 1)
        flips = draw(st.lists(st.tuples(st.integers(lo, hi), st.integers(1, 255)), min_size=1, max_size=3))
        out = bytearray(data)
        for pos, x in flips:
            out[pos] ^= x
        return "%s %s" % (kind, flips), bytes(out)
    if kind == "header_digit":
        digits = [i for i in range(a, b) if chr(data[i]).isdigit()]
        pos = draw(st.sampled_from(digits))
        new = draw(st.sampled_from([d for d in b"0123456789" if d != data[pos]]))
        out = bytearray(data)
        out[pos] = new
        return "header digit at %d %r -> %r" % (pos, chr(data[pos]), chr(new)), bytes(out)
    # a field of the JSON header set to another value, the length field kept consistent
    header = json.loads(data[a:b].decode())
    paths = [p for p in _leaf_paths(header) if p[:2] != ("meta", "stats")]
    path = draw(st.sampled_from(paths))
    value = draw(st.one_of(st.sampled_from(ODD_YAML), st.floats(-10, 10), st.integers(-300, 300)))
    out = _rewrite_header(data, lambda h: _set_in(h, path, value), reseal=kind == "resealed")
    return "%s header field %s = %r" % (kind, "/".join(map(str, path)), value), out


# -- scenes ----------------------------------------------------------------------


def planning_scene_doc(scene_yaml: Path) -> dict:
    """A MoveIt PlanningScene document with the obstacles of a project scene YAML (boxes and
    cylinders), plus one inline tetrahedron mesh."""
    from scipy.spatial.transform import Rotation

    doc = yaml.safe_load(scene_yaml.read_text())
    objects = []
    for ob in doc["obstacles"]:
        pose = ob.get("pose", {})
        x, y, z, w = Rotation.from_euler("xyz", pose.get("rpy", [0, 0, 0])).as_quat().tolist()
        if "box" in ob:
            prim = {"type": 1, "dimensions": list(ob["box"]["size"])}
        else:
            prim = {"type": 3, "dimensions": [ob["cylinder"]["length"], ob["cylinder"]["radius"]]}
        px, py, pz = pose.get("xyz", [0, 0, 0])
        objects.append(
            {
                "id": ob["name"],
                "header": {"frame_id": "world"},
                "operation": 0,
                "pose": {"position": {"x": px, "y": py, "z": pz}, "orientation": {"x": x, "y": y, "z": z, "w": w}},
                "primitives": [prim],
                "primitive_poses": [
                    {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}
                ],
            }
        )
    objects.append(
        {
            "id": "tetra",
            "operation": 0,
            "meshes": [
                {
                    "vertices": [
                        {"x": 1.5, "y": 1.5, "z": 0},
                        {"x": 1.6, "y": 1.5, "z": 0},
                        {"x": 1.5, "y": 1.6, "z": 0},
                        {"x": 1.5, "y": 1.5, "z": 0.1},
                    ],
                    "triangles": [
                        {"vertex_indices": [0, 1, 2]},
                        {"vertex_indices": [0, 1, 3]},
                        {"vertex_indices": [0, 2, 3]},
                        {"vertex_indices": [1, 2, 3]},
                    ],
                }
            ],
            "mesh_poses": [{"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}],
        }
    )
    return {"name": "fuzz", "world": {"collision_objects": objects}}


@st.composite
def yaml_doc_mutation(draw, doc) -> tuple[str, object]:
    """(description, document) with 1-3 leaves or subtrees replaced, deleted or duplicated."""
    import copy

    doc = copy.deepcopy(doc)
    steps = []
    for _ in range(draw(st.integers(1, 3))):
        paths = _leaf_paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["set", "set", "set", "delete", "duplicate"]))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if op == "delete":
            del parent[path[-1]]
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(path[-1], copy.deepcopy(parent[path[-1]]))
        else:
            value = copy.deepcopy(draw(st.one_of(st.sampled_from(ODD_YAML), st.floats(), st.text(max_size=5))))
            parent[path[-1]] = value  # a copy: later steps may change it in place
            op = "set %r" % (value,)
        steps.append("%s %s" % ("/".join(map(str, path)), op))
    return "; ".join(steps), doc


def dump_yaml(doc) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


@st.composite
def text_mutation(draw, text: str) -> tuple[str, str]:
    """(description, text) with a line deleted / duplicated / replaced, or a character changed."""
    lines = text.splitlines()
    op = draw(st.sampled_from(["delete", "duplicate", "replace", "char", "truncate"]))
    i = draw(st.integers(0, max(0, len(lines) - 1)))
    if op == "delete":
        lines = lines[:i] + lines[i + 1 :]
    elif op == "duplicate":
        lines = lines[: i + 1] + lines[i:]
    elif op == "replace":
        lines[i] = draw(st.one_of(odd_number_text(), st.text(max_size=12)))
    elif op == "char" and text:
        j = draw(st.integers(0, len(text) - 1))
        c = draw(st.characters(codec="utf-8"))
        return "char %d -> %r" % (j, c), text[:j] + c + text[j + 1 :]
    elif op == "truncate":
        j = draw(st.integers(0, len(text)))
        return "truncate at %d" % j, text[:j]
    return "line %d %s" % (i + 1, op), "\n".join(lines) + "\n"


@st.composite
def scene_text_mutation(draw, text: str) -> tuple[str, str]:
    """(description, text) of a MoveIt .scene text with 1-3 tokens replaced by odd ones."""
    lines = text.splitlines()
    steps = []
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        tokens = lines[i].split()
        if tokens and draw(st.booleans()):
            j = draw(st.integers(0, len(tokens) - 1))
            tokens[j] = draw(st.one_of(st.sampled_from(ODD_TOKENS), st.text(alphabet="0123456789.-e*", max_size=6)))
            lines[i] = " ".join(tokens)
            steps.append("line %d token %d = %r" % (i + 1, j, tokens[j]))
        else:
            lines[i] = draw(odd_number_text())
            steps.append("line %d = %r" % (i + 1, lines[i]))
    return "; ".join(steps), "\n".join(lines) + "\n"


# -- URDF ------------------------------------------------------------------------

_URDF_ATTRS = {
    "origin": ("xyz", "rpy"),
    "axis": ("xyz",),
    "limit": ("lower", "upper", "effort", "velocity"),
    "box": ("size",),
    "cylinder": ("radius", "length"),
    "sphere": ("radius",),
    "mimic": ("multiplier", "offset"),
    "joint": ("type", "name"),
    "mesh": ("scale", "filename"),
    "parent": ("link",),
    "child": ("link",),
    "link": ("name",),
}


@st.composite
def urdf_mutation(draw, text: str) -> tuple[str, str]:
    """(description, URDF text) with 1-3 attributes given odd values, removed, or an element dropped,
    or a collision box turned into a mesh of an odd scale."""
    root = ET.fromstring(text)
    parents = {c: p for p in root.iter() for c in p}
    steps = []
    for _ in range(draw(st.integers(1, 3))):
        slots = [(el, a) for el in root.iter() for a in _URDF_ATTRS.get(el.tag, ())]
        op = draw(st.sampled_from(["value", "value", "value", "value", "remove_attr", "remove_elem", "mesh"]))
        if op == "mesh":
            boxes = [el for el in root.iter("box")]
            if boxes:
                box = draw(st.sampled_from(boxes))
                box.tag = "mesh"
                box.attrib.clear()
                box.set("filename", str(SCENES / "meshes" / "bracket.stl"))
                box.set("scale", draw(odd_number_text()))
                steps.append("box -> mesh scale=%r" % box.get("scale"))
                continue
            op = "value"
        el, attr = draw(st.sampled_from(slots))
        label = "%s[%s]@%s" % (el.tag, el.get("name") or "", attr)
        if op == "value":
            el.set(
                attr,
                draw(odd_number_text())
                if attr not in ("type",)
                else draw(st.sampled_from(["fixed", "revolute", "continuous", "prismatic", "floating", "planar", ""])),
            )
            steps.append("%s=%r" % (label, el.get(attr)))
        elif op == "remove_attr":
            el.attrib.pop(attr, None)
            steps.append("%s removed" % label)
        elif el in parents:
            parents[el].remove(el)
            steps.append("<%s %s> removed" % (el.tag, el.get("name") or ""))
    return "; ".join(steps), ET.tostring(root, encoding="unicode")


# -- joint strings ---------------------------------------------------------------


def joint_text() -> st.SearchStrategy[str]:
    """A string for --q / --start / --goal / --fix / --limit: numbers, odd tokens, separators."""
    piece = st.one_of(
        st.sampled_from(ODD_TOKENS + ["deg", "45deg", "-0.5", "0.5", "1e400deg", "nandeg", "--", ":"]),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.floats(-4, 4).map(lambda v: "%.3g" % v),
    )
    sep = st.sampled_from([" ", ",", "  ", ", ", "\t", ";", ""])
    joined = st.lists(st.tuples(piece, sep), min_size=0, max_size=4).map(lambda xs: "".join(p + s for p, s in xs))
    return st.one_of(joined, st.text(alphabet="0123456789.eE+-, dg:=ninfa", max_size=14))


# -- running the command line ------------------------------------------------------


@dataclass
class Outcome:
    argv: list
    code: int | None  # exit code; None when killed by a signal or timed out
    signal: int | None  # the signal that ended the process, if any
    stdout: str
    stderr: str
    escaped: str = ""  # the traceback of an exception that escaped main()
    timed_out: bool = False

    def problems(self) -> list[str]:
        """What breaks the CLI's contract: a signal, an escaped exception, a traceback, an exit code
        other than 0/1/2, an exit 2 without exactly one 'error:' line on stderr."""
        out = []
        if self.timed_out:
            out.append("timed out")
        if self.signal is not None:
            out.append("killed by signal %d (%s)" % (self.signal, signal.Signals(self.signal).name))
        if self.escaped:
            out.append("exception escaped main():\n" + self.escaped)
        if "Traceback (most recent call last)" in self.stderr + self.stdout:
            out.append("traceback printed")
        if "error: unexpected " in self.stderr:
            out.append("an internal error reported as 'unexpected'")
        if self.code is not None and self.code not in (0, 1, 2):
            out.append("exit code %d" % self.code)
        if self.code == 2:
            lines = [ln for ln in self.stderr.splitlines() if ln.strip()]
            if len(lines) != 1 or not lines[0].startswith("error:"):
                out.append("exit 2 with stderr %r (want one 'error:' line)" % self.stderr)
        return out

    def report(self) -> str:
        return "argv: %r\nexit %s signal %s\nstdout: %s\nstderr: %s\n%s" % (
            self.argv,
            self.code,
            self.signal,
            self.stdout[-2000:],
            self.stderr[-3000:],
            "\n".join(self.problems()),
        )


def run_main(argv, *, timeout: float = 120.0) -> Outcome:
    """``main(argv)`` in a forked child (stdout/stderr to files, logging as in a fresh process)."""
    argv = [str(a) for a in argv]
    with tempfile.TemporaryDirectory() as d:
        names = [os.path.join(d, n) for n in ("out", "err", "exc")]
        pid = os.fork()
        if pid == 0:  # child: never returns into pytest
            code = 99
            try:
                limit_memory()
                for fd, name in ((1, names[0]), (2, names[1])):
                    f = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
                    os.dup2(f, fd)
                    os.close(f)
                sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), write_through=True)
                sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), write_through=True)
                root = logging.getLogger()
                for h in list(root.handlers):
                    root.removeHandler(h)
                from cspace_planner.cli.main import main

                try:
                    code = main(argv)
                except BaseException:  # noqa: BLE001 — anything escaping main() is the finding
                    with open(names[2], "w") as f:
                        traceback.print_exc(file=f)
                    code = 98
                sys.stdout.flush()
                sys.stderr.flush()
            finally:
                os._exit(code if isinstance(code, int) and 0 <= code < 256 else 97)
        deadline = time.monotonic() + timeout
        timed_out = False
        while True:
            wpid, status = os.waitpid(pid, os.WNOHANG)
            if wpid:
                break
            if time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                _, status = os.waitpid(pid, 0)
                timed_out = True
                break
            time.sleep(0.003)
        texts = [Path(n).read_text(errors="replace") if os.path.exists(n) else "" for n in names]
    sig = os.WTERMSIG(status) if os.WIFSIGNALED(status) and not timed_out else None
    code = os.WEXITSTATUS(status) if os.WIFEXITED(status) else None
    escaped = texts[2]
    if code == 98 and escaped:
        code = None
    return Outcome(argv, code, sig, texts[0], texts[1], escaped, timed_out)


def limit_memory(extra: int = 3 << 30) -> None:
    """Cap this process's address space at its current size + ``extra`` bytes: an input that
    makes the planner allocate without bound fails with MemoryError instead of exhausting
    the machine."""
    import resource

    try:
        with open("/proc/self/statm") as f:
            size = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError):
        return
    resource.setrlimit(resource.RLIMIT_AS, (size + extra, resource.RLIM_INFINITY))


def run_subprocess(argv, *, timeout: float = 120.0, env=None) -> Outcome:
    """``python -m cspace_planner.cli argv`` in a real process (address space capped at 4 GiB)."""
    import resource

    argv = [str(a) for a in argv]

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, resource.RLIM_INFINITY))

    try:
        p = subprocess.run(
            [sys.executable, "-m", "cspace_planner.cli", *argv],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
            errors="replace",
            preexec_fn=cap,
        )
    except subprocess.TimeoutExpired as exc:
        return Outcome(argv, None, None, str(exc.stdout or ""), str(exc.stderr or ""), timed_out=True)
    sig = -p.returncode if p.returncode < 0 else None
    return Outcome(argv, None if sig else p.returncode, sig, p.stdout, p.stderr)


# -- the certificate -----------------------------------------------------------------


def dense_collisions(exact, chain, path, *, step_fraction: float = 0.005) -> list:
    """Configurations of ``path`` (rows of joint values, linear segments) where ``exact``
    finds a collision, each segment sampled at <= step_fraction of every joint's range."""
    path = np.asarray(path, dtype=float)
    span = np.where(chain.wrap, 2 * np.pi, np.asarray(chain.upper) - np.asarray(chain.lower))
    step = step_fraction * np.maximum(span, 1e-9)
    bad = []
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.max(np.abs(b - a) / step))))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        Q = a + t * (b - a)
        hit = np.asarray(exact.in_collision_batch(Q), dtype=bool)
        bad += [Q[i] for i in np.flatnonzero(hit)]
    if len(path) == 1 and exact.in_collision(path[0]):
        bad.append(path[0])
    return bad
