"""Browser replay of a planned path with meshcat: a self-contained HTML file, or a live server.

This module owns what the user sees in the browser: the robot (its URDF visuals
with their colours, or its collision shapes when a body has no visual), the
obstacles (semi-transparent red), the path animated in a loop, the trace of the
tool point (the origin of ``chain.tip_link``), the camera, and, with ``cspace=True``,
the C-space view beside the robot in joint space, with the path and a marker that
moves with the robot: a map of 2 or 3 joints whole; for a level tree (or a dense
map of 4 joints) its projection onto the first three joints (bodies 1–3 only),
labelled so in the page's caption and above the view. Two ways out:

* :func:`replay_html` / :func:`save_replay_html` — one HTML file that needs no
  network and no server. A small recorder stands in for meshcat's server
  window: it keeps meshcat's own ``SceneTree`` of packed commands and inlines
  meshcat's JavaScript, so no port, process or socket is involved.
* :func:`serve` — a live ``meshcat.Visualizer()`` server with the same content;
  :func:`wait_forever` sleeps until Ctrl-C and then stops it.

The 3-D scene (robot, obstacles, trace, floor, camera) is drawn by
:mod:`cspace_planner.viewer.scene`, the C-space view by
:mod:`cspace_planner.viewer.cspace`, both from the building blocks in
:mod:`cspace_planner.viewer.shapes`; meshcat is imported by these four modules
only, and only the command line imports this one.
"""

from __future__ import annotations

import base64
import contextlib
import html
import io
import logging
import signal
import subprocess
import threading
import time
import warnings
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np
import umsgpack

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated event loop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    from meshcat.animation import Animation
    from meshcat.servers.tree import SceneTree, find_node, walk

from ..errors import ViewerError
from ..io.mapfile import BASE_LEVEL
from ..model.kinematics import JointKind
from . import cspace as vc
from . import scene as sc
from . import shapes as vs

log = logging.getLogger(__name__)

FPS = 30  # animation frames per second
SPEED = 1.0  # largest joint speed along the path, rad/s (or m/s)
MIN_DURATION = 2.0  # s — shorter paths are slowed down to this
MAX_DURATION = 12.0  # s — longer paths are sped up to this
HOLD_START, HOLD_END = 0.3, 0.8  # s — pauses at the start and the goal of every loop
# three.js plays an action `repetitions` times. Infinity (three.js's own default,
# sent by msgpack as a float) loops for good; meshcat's `repetitions=0` or 1 plays
# once and stops at the goal.
LOOP_FOREVER = float("inf")
CSPACE_SIZE = 1.0  # m — edge of the joint box of the C-space view


# -- the path ----------------------------------------------------------------


def check_path(chain, path) -> np.ndarray:
    """(m, n) float copy of ``path``; ViewerError unless it is finite with one column per joint."""
    p = np.array(path, dtype=float)
    if p.ndim == 1 and chain.n == 1:
        p = p[:, None]
    if p.ndim != 2 or p.shape[1] != chain.n or len(p) == 0:
        raise ViewerError(
            "path for %s must have shape (m, %d) (joints %s), got %s"
            % (_robot_name(chain), chain.n, ", ".join(chain.joint_names), p.shape)
        )
    if not np.all(np.isfinite(p)):
        raise ViewerError(
            "path for %s has non-finite joint values (row %d)"
            % (_robot_name(chain), int(np.argmax(~np.all(np.isfinite(p), axis=1))))
        )
    return p


def interpolate_path(
    path,
    *,
    fps: float = FPS,
    speed: float = SPEED,
    min_duration: float = MIN_DURATION,
    max_duration: float = MAX_DURATION,
) -> np.ndarray:
    """Evenly timed animation frames along a piecewise-linear joint path.

    path : (m, n) float — URDF joint values, rad or m; consecutive rows are joined
        by straight lines in joint space
    The path is traversed at ``speed`` (largest joint rate), its duration clipped
    to [min_duration, max_duration] s, sampled at ``fps``.
    Returns (f, n) float, f >= 2, with the first and last rows equal to the
    path's ends and equal largest-joint steps between frames.
    """
    p = np.asarray(path, dtype=float)
    if len(p) == 1:
        return np.repeat(p, 2, axis=0)
    seg = np.abs(np.diff(p, axis=0)).max(axis=1)  # (m - 1,) largest joint motion per segment
    total = float(seg.sum())
    if total == 0.0:
        return p[[0, -1]]
    duration = float(np.clip(total / speed, min_duration, max_duration))
    count = int(round(duration * fps)) + 1
    s = np.linspace(0.0, total, count)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    t = (s - cum[k]) / np.where(seg[k] > 0, seg[k], 1.0)
    out = p[k] + np.clip(t, 0.0, 1.0)[:, None] * (p[k + 1] - p[k])
    out[-1] = p[-1]
    return out


def with_holds(frames: np.ndarray, fps: float = FPS) -> np.ndarray:
    """``frames`` with the first repeated for HOLD_START s and the last for HOLD_END s at ``fps``."""
    head = np.repeat(frames[:1], int(round(HOLD_START * fps)), axis=0)
    tail = np.repeat(frames[-1:], int(round(HOLD_END * fps)), axis=0)
    return np.concatenate([head, frames, tail])


# -- the serverless recorder ------------------------------------------------------


class SceneRecorder:
    """Stands in for meshcat's server window: records commands in meshcat's ``SceneTree``.

    ``meshcat.Visualizer(window=SceneRecorder())`` accepts every drawing call; the
    tree keeps the latest object, transform, properties and animation of every
    path, as meshcat's own server does, and :meth:`html` packs them into a page.
    """

    def __init__(self):
        self.tree = SceneTree()

    def send(self, command) -> None:
        data = command.lower()
        kind = data["type"]
        path = [p for p in data["path"].split("/") if p]
        if kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        packed = umsgpack.packb(data)
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        else:
            raise ValueError("unknown meshcat command %r" % kind)

    def commands(self) -> list[bytes]:
        """Packed commands in replay order: objects, properties, transforms, then animations."""
        out, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations

    def html(self, title: str = "meshcat", caption: str = "") -> str:
        """One self-contained page: meshcat's JavaScript and every command, inlined."""
        cmds = ",\n".join('"%s"' % base64.b64encode(c).decode("ascii") for c in self.commands())
        return _PAGE % {"title": html.escape(title), "caption": caption, "js": _meshcat_js(), "commands": cmds}

    def get_scene(self) -> str:  # the window interface behind Visualizer.static_html()
        return self.html()

    def close(self) -> None:
        pass


@lru_cache(maxsize=1)
def _meshcat_js() -> str:
    file = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return file.read_text(encoding="utf-8")


# The commands are decoded synchronously, in order (meshcat's own page fetches
# data: URLs, which resolve in no guaranteed order).
_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>%(title)s</title>
<style>
html, body { margin: 0; height: 100%%; overflow: hidden; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#replay-caption { position: absolute; left: 8px; top: 6px; font: 13px/1.4 sans-serif; color: #222;
  background: rgba(255, 255, 255, 0.8); padding: 4px 8px; border-radius: 4px; pointer-events: none; }
#replay-caption .swatch { display: inline-block; width: 10px; height: 10px; margin: 0 4px 0 10px; }
#replay-caption .projection { display: inline-block; max-width: 30em; }
</style>
</head>
<body>
<div id="meshcat-pane"></div>
%(caption)s
<script>
%(js)s
</script>
<script>
(function () {
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  var commands = [
%(commands)s
  ];
  for (var i = 0; i < commands.length; i++) {
    var text = atob(commands[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) { bytes[j] = text.charCodeAt(j); }
    viewer.handle_command_bytearray(bytes);
  }
  window.viewer = viewer;
})();
</script>
</body>
</html>
"""


def _robot_name(chain) -> str:
    return chain.source.name if getattr(chain, "source", None) else "<robot>"


def _check(chain, path, cmap, cspace):
    """(waypoints (m, n), the C-space view's grid and its columns among the chain's joints, or
    None); ViewerError for what cannot be drawn."""
    waypoints = check_path(chain, path)
    if cspace and cmap is None:
        raise ViewerError("the C-space view of %s needs a C-space map (cmap)" % _robot_name(chain))
    return waypoints, (_cspace_grid(chain, cmap) if cspace else None)


class Drawn(NamedTuple):
    """What :func:`_draw` drew, for the caption."""

    frames: int  # animation frames of one loop (holds included)
    duration: float  # s of one loop
    waypoints: int  # rows of the path
    grid: vc.ViewGrid | None  # what the C-space view drew, or None


def _draw(vis, chain, scene, path, cmap, cspace) -> Drawn:
    """Draw everything into ``vis`` (a Visualizer at /meshcat)."""
    waypoints, view = _check(chain, path, cmap, cspace)
    q = with_holds(interpolate_path(waypoints))
    frames = chain.fk(q)
    tool = chain.link_pose(q, chain.tip_link)[:, :3, 3]

    names, swept = sc.draw_robot(vis, chain, frames)
    points = [swept, tool]
    lo, hi = np.min(np.concatenate(points), axis=0), np.max(np.concatenate(points), axis=0)
    size = float(np.max(hi - lo))
    # obstacles count for the framing only within the robot's reach (a 10 m floor would not fit)
    base, reach = chain.base[:3, 3], sc.reach(chain)
    near_lo, near_hi = np.minimum(lo, base - reach), np.maximum(hi, base + reach)
    for olo, ohi in sc.draw_obstacles(vis, scene):
        olo, ohi = np.maximum(olo, near_lo), np.minimum(ohi, near_hi)
        if np.all(olo <= ohi):
            points.append(sc.corners(olo, ohi))
    points = np.concatenate(points)
    lo, hi = points.min(axis=0), points.max(axis=0)
    sc.draw_trace(vis, tool, size)

    marker = None
    if view is not None:
        grid, columns = view
        labels = [
            "%s [%s]" % (chain.joint_names[c], "m" if chain.kinds[c] is JointKind.PRISMATIC else "rad") for c in columns
        ]
        marker, clo, chi = vc.draw_cspace(
            vis["cspace"],
            grid,
            q[:, columns],
            lo,
            hi,
            labels=labels,
            table=_level_table(chain),
            path_rgb=sc.TRACE_RGB,
            start_rgb=sc.START_RGB,
            marker_rgb=sc.MARKER_RGB,
            title=_projection_title(grid),
            facing=sc.CAMERA_DIRECTION,
            size=CSPACE_SIZE,
        )
        points = np.concatenate([points, sc.corners(clo, chi)])
    sc.frame_view(vis, points, size)

    anim = Animation(default_framerate=FPS)
    for f in range(len(q)):
        frame = anim.at_frame(vis, f)
        for body in chain.bodies[1:]:
            frame["robot"][names[body.index]].set_transform(frames[f, body.index])
        if marker is not None:
            frame["cspace"]["marker"].set_transform(vs.translation(marker[f]))
    vis.set_animation(anim, play=True, repetitions=LOOP_FOREVER)
    return Drawn(len(q), (len(q) - 1) / FPS, len(waypoints), None if view is None else view[0])


def _level_table(chain) -> np.ndarray:
    """(256, 3) colours of the C-space levels: each body's own URDF colour when they tell apart."""
    body_rgb = [next((v.rgba for v in b.visuals if v.rgba is not None), None) for b in chain.bodies]
    return vc.level_table(body_rgb)


def check_cspace_view(chain, cmap) -> None:
    """ViewerError unless ``cmap``'s C-space view can be drawn beside ``chain`` (what
    ``cspace=True`` needs): a command checks it before it plans."""
    _cspace_grid(chain, cmap)


def _cspace_grid(chain, cmap) -> tuple[vc.ViewGrid, list[int]]:
    """The grid the C-space view draws of ``cmap`` and the indices of its joints among the chain's;
    ViewerError unless the map is for this chain's joints and can be drawn (:func:`cspace.view_grid`)."""
    names = tuple(cmap.joint_names)
    missing = [nm for nm in names if nm not in chain.joint_names]
    if missing:
        raise ViewerError(
            "the C-space map's joint(s) %s are not active joints of %s (%s)"
            % (", ".join(missing), _robot_name(chain), ", ".join(chain.joint_names))
        )
    grid = vc.view_grid(cmap, robot=_robot_name(chain))
    if grid.projection and names != tuple(chain.joint_names):
        # the projection keeps bodies 1 … d: the map's levels must be the chain's bodies
        raise ViewerError(
            "the C-space projection of %s needs a map of its active joints in chain order (%s); this map has %s"
            % (_robot_name(chain), ", ".join(chain.joint_names), ", ".join(names))
        )
    return grid, [chain.joint_names.index(nm) for nm in grid.joint_names]


def _body_names(chain, first: int, last: int) -> str:
    return ", ".join(chain.bodies[k].name for k in range(first, min(last, len(chain.bodies) - 1) + 1))


def _projection_label(chain, grid) -> str:
    """The caption's sentence for a projection: which joints and bodies it shows and which not."""
    d, n = len(grid.joint_names), len(grid.joint_names) + len(grid.hidden)
    return (
        "C-space projection onto %s: bodies 1–%d only (%s); the distal joints (%s) and bodies (%s) are not in "
        "this view — a point outside the drawn obstacles can still collide"
        % (
            " × ".join(grid.joint_names),
            d,
            _body_names(chain, 1, d),
            ", ".join(grid.hidden),
            _body_names(chain, d + 1, n),
        )
    )


def _projection_title(grid) -> list[str]:
    """The lines written above a projection in the scene (none for a map drawn whole)."""
    if not grid.projection:
        return []
    d, n = len(grid.joint_names), len(grid.joint_names) + len(grid.hidden)
    distal = "joint %d" % n if n == d + 1 else "joints %d–%d" % (d + 1, n)
    return [
        "C-space projection onto joints 1–%d:" % d,
        "bodies 1–%d only, %s not shown;" % (d, distal),
        "a point outside can still collide",
    ]


# -- the two ways out -------------------------------------------------------------


def replay_html(chain, scene, path, *, cmap=None, cspace: bool = False, title: str | None = None) -> str:
    """One self-contained HTML page replaying ``path`` in a loop (no network, no server).

    chain : Chain; scene : anything with ``.obstacles`` (each with ``.name``, ``.shape``,
        ``.pose`` (4, 4) world) or None; path : (m, n) float — URDF joint values, rad or m
    cmap : CSpaceMap or LevelTree, optional — needed for ``cspace=True``, which draws the
        map's C-obstacles in joint space beside the robot: a dense map of 2 or 3 joints whole;
        a level tree's dense levels (2 or 3 of them; 4 with their labels), or a dense map of 4
        joints with its levels, as the projection onto the first three joints (bodies 1–3 only,
        labelled so: the distal bodies are not in it); see :func:`cspace.view_grid`
    title : page title (default: the robot's file name)
    Returns the page as a str (about 1 MB: meshcat's JavaScript is inlined).
    Raises ViewerError for a path or map that cannot be drawn.
    """
    recorder = SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    info = _draw(vis, chain, scene, path, cmap, cspace)
    title = title or "%s — path replay" % _robot_name(chain)
    return recorder.html(title, _caption(title, chain, info.grid, info))


def _caption(title, chain, grid, info) -> str:
    text = "<b>%s</b><br>%d waypoints, %.1f s loop" % (html.escape(title), info.waypoints, info.duration)
    if grid is not None:
        if grid.projection:
            text += '<br><span class="projection">%s</span><br>' % html.escape(_projection_label(chain, grid))
        else:
            text += "<br>C-space: %s" % html.escape(" × ".join(grid.joint_names))
        if grid.level is not None:
            present = np.unique(np.asarray(grid.level)[~np.asarray(grid.free)])
            for lev in present:
                lev = int(lev)
                name = (
                    "base"
                    if lev == BASE_LEVEL
                    else (chain.bodies[lev].name if lev < len(chain.bodies) else "body %d" % lev)
                )
                rgb = vc.level_colors([lev], _level_table(chain))[0]
                text += '<span class="swatch" style="background:#%06x"></span>%s' % (vs.rgb_hex(rgb), html.escape(name))
    return '<div id="replay-caption">%s</div>' % text


def save_replay_html(file, chain, scene, path, **kwargs) -> Path:
    """Write :func:`replay_html` to ``file`` (as :func:`cspace_planner.io.atomic.atomic_write` writes:
    atomically for a regular file, through a symlink, directly into a device); returns the Path.

    Nothing is written when drawing fails; a failed write leaves no partial file (ViewerError).
    """
    from ..io.atomic import atomic_write

    page = replay_html(chain, scene, path, **kwargs)
    file = Path(file)
    try:
        atomic_write(file, page.encode("utf-8"))
    except OSError as exc:
        raise ViewerError("cannot write replay %s: %s" % (file, exc.strerror or exc)) from exc
    log.info("wrote replay %s (%d kB)", file, len(page) // 1024)
    return file


class LiveViewer:
    """A running meshcat server showing a replay.

    url : str — the page to open (http://127.0.0.1:<port>/static/)
    vis : meshcat.Visualizer — for further drawing
    """

    def __init__(self, vis):
        self.vis = vis
        self.url = vis.url()
        self._proc = vis.window.server_proc
        # meshcat's server writes a line per browser connection to pipes nobody reads;
        # drain them so that the server never blocks on a full pipe
        for stream in (self._proc.stdout, self._proc.stderr):
            threading.Thread(target=_drain, args=(stream,), daemon=True).start()

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def close(self) -> None:
        """Stop the server process and close the socket (``vis.close()`` raises in meshcat 0.3.2)."""
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        with contextlib.suppress(Exception):
            self.vis.window.zmq_socket.close(linger=0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return "LiveViewer(%s%s)" % (self.url, "" if self.running else ", closed")


def _drain(stream) -> None:
    with contextlib.suppress(Exception):
        for line in iter(stream.readline, b""):
            log.debug("meshcat server: %s", line.decode("utf-8", "replace").rstrip())


def serve(chain, scene, path, *, cmap=None, cspace: bool = False) -> LiveViewer:
    """Start a live meshcat server showing the same replay as :func:`replay_html`.

    Returns a LiveViewer (``.url``, ``.close()``); the caller must close it.
    Raises ViewerError for a path or map that cannot be drawn (before any server
    starts) or when the server does not start.
    """
    _check(chain, path, cmap, cspace)
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
            vis = meshcat.Visualizer()
    except Exception as exc:
        raise ViewerError("the meshcat server for %s did not start: %s" % (_robot_name(chain), exc)) from exc
    viewer = LiveViewer(vis)
    try:
        _draw(vis, chain, scene, path, cmap, cspace)
    except BaseException:
        viewer.close()
        raise
    log.info("meshcat replay at %s", viewer.url)
    return viewer


class _Stop(KeyboardInterrupt):
    """SIGTERM or SIGHUP while a viewer serves: handled as Ctrl-C is."""


@contextlib.contextmanager
def stop_on_termination():
    """Within the block, SIGTERM and SIGHUP raise KeyboardInterrupt in the main thread, so the
    meshcat server is stopped (``kill``, a closed terminal) instead of orphaned: it runs in a
    session of its own, so no signal to the viewer's process group reaches it. A signal that is
    ignored (``nohup``) or handled already keeps its disposition; outside the main thread
    nothing changes. Only the first signal interrupts; the previous handlers are restored on exit."""
    previous = {}
    stopping = []
    if threading.current_thread() is threading.main_thread():

        def stop(signum, frame):
            if not stopping:  # once: a second signal must not break into the closing of the server
                stopping.append(signum)
                raise _Stop(signal.Signals(signum).name)

        for sig in (signal.SIGTERM, signal.SIGHUP):
            if signal.getsignal(sig) is signal.SIG_DFL:
                previous[sig] = signal.signal(sig, stop)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def wait_forever(viewer: LiveViewer, *, poll: float = 0.5, announce=None) -> None:
    """Sleep until Ctrl-C, SIGTERM or SIGHUP (or until the server stops by itself), then close
    ``viewer``.

    announce : optional callable run first, inside the Ctrl-C handling (printing the URL: a
        Ctrl-C right after it stops the server too, instead of orphaning it)
    """
    with stop_on_termination():
        try:
            if announce is not None:
                announce()
            while viewer.running:
                time.sleep(poll)
            log.warning("the meshcat server stopped")
        except KeyboardInterrupt:
            pass
        finally:
            viewer.close()
