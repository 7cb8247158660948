"""Subcommands of ``cspace-plan`` beyond ``robot``: scene, check, build, plan, view, info, bench.

Each ``cmd_*`` takes the parsed arguments and the output stream and returns the
exit code; bad input raises a CSpaceError subclass that ``cli.main`` turns into
one ``error:`` line and exit code 2.

A ``--map`` answers only the question it was built for: the settings it records
(joints, limits, locked joint values, margin, self-collision, allowed link pairs,
resolution, bin budget) apply when the command line does not give them, and one it
gives that differs is a MapError naming the setting and both values (see
``map_settings``). Output paths (``-o``, ``--html``, ``--arena``) are checked before
any work (``check_output``: symlinks followed to their target, whose folder must
exist; an existing file must open for writing); ``-`` is standard output (a usage
error when it is closed); a file the command reads is never overwritten (the files
named on the command line, and once the robot and scene are loaded, before any map
is built, their mesh files and the files a scene includes: ``protect_loaded_inputs``);
a device or FIFO (``/dev/stdout``) is written through.
"""

from __future__ import annotations

import json
import logging
import math
import os
import stat
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..engine.auto import budget_text, is_auto
from ..engine.options import MAX_MARGIN, MAX_TIME_LIMIT, EngineOptions
from ..errors import MapError
from ..io.mapfile import BASE_LEVEL
from ..io.pathfile import path_document, read_path_file
from .common import (
    EXIT_FAILED,
    EXIT_OK,
    OutputError,
    UsageError,
    add_robot_options,
    bundled,
    load_chain,
    number_type,
    parse_values,
    release_warnings,
    stream_or_null,
)

if TYPE_CHECKING:
    from ..engine.cache import CachedMap
    from ..model.chain import Chain
    from ..model.scene import Query, Scene

STDOUT = "-"  # an output path meaning standard output


log = logging.getLogger(__name__)


# -- shared option groups ----------------------------------------------------------


def add_scene_option(p, required=True):
    p.add_argument(
        "--scene",
        required=required,
        help="scene file (project YAML, MoveIt .scene or PlanningScene YAML), or the name of a bundled scene",
    )


def add_build_options(p):
    g = p.add_argument_group("map build options")
    g.add_argument(
        "--resolution",
        default=None,
        help="cells per joint: N, or N1,N2,...; 'auto' (default) balances the cells by each joint's "
        "lever arm (a cell of any joint moves the robot about equally far) and takes the auto "
        "bin budget (--bin-budget)",
    )
    g.add_argument(
        "--bin-budget",
        metavar="PAIRS",
        default=None,
        help="obstacle-point x row pairs per map cell the engine may spend on finer link bins "
        "(default: %s with --resolution auto, else %g): more gives a tighter map (more "
        "certified-free cells) for a longer build; for planning through narrow passages try 48 "
        "(see the README's planning benchmark)" % (budget_text(), EngineOptions.pairs_per_cell),
    )
    g.add_argument(
        "--margin",
        type=number_type("--margin", minimum=0.0, maximum=MAX_MARGIN),
        default=None,
        help="extra clearance around every obstacle, m (default 0, or a --map's own)",
    )
    g.add_argument(
        "--self-collision",
        dest="self_collision",
        action="store_true",
        default=None,
        help="check collisions between the robot's links (the default, unless a --map was built without)",
    )
    g.add_argument(
        "--no-self-collision",
        dest="self_collision",
        action="store_false",
        help="ignore collisions between the robot's links",
    )
    g.add_argument("--srdf", help="MoveIt SRDF whose disable_collisions pairs are allowed")
    g.add_argument(
        "--allow",
        action="append",
        default=[],
        metavar="LINK_A,LINK_B",
        help="allow contact between two links; repeatable",
    )
    g.add_argument("--no-cache", action="store_true", help="build afresh and do not keep the map in the cache")
    g.add_argument("--quiet", action="store_true", help="no progress bar")


def load_scene_arg(args):
    from ..io.scene_files import load_scene

    return load_scene(bundled(args.scene, "scenes"))


def resolution_arg(text, chain) -> list | str:
    """Cells per joint from ``--resolution``, or "auto" (what the cache and the engine take)."""
    if is_auto(text):
        return "auto"
    try:
        if not str(text).isascii() or "_" in str(text):  # int() takes other scripts' digits and 1_000
            raise ValueError(text)
        values = [int(v) for v in str(text).replace(",", " ").split()]
    except ValueError:
        raise UsageError("--resolution expects N or N1,N2,... (integers) or 'auto', got %r" % text) from None
    if not values or min(values) < 2:
        raise UsageError("--resolution expects cell counts of at least 2 per joint, got %r" % text)
    if len(values) == 1:
        values = values * chain.n
    if len(values) != chain.n:
        raise UsageError(
            "--resolution has %d values; the chain has %d active joints (%s)"
            % (len(values), chain.n, ", ".join(chain.joint_names))
        )
    return values


def allowed_pairs_arg(items) -> list:
    pairs = []
    for item in items or ():
        parts = [p.strip() for p in item.split(",") if p.strip()]
        if len(parts) != 2:
            raise UsageError("--allow expects LINK_A,LINK_B, got %r" % item)
        pairs.append(tuple(parts))
    return pairs


class Progress:
    """A progress bar on stderr (only when stderr is a terminal and not --quiet)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr is not None and sys.stderr.isatty()
        self.last = 0.0

    def __call__(self, level, done, total):
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.last < 0.1 and done < total:
            return
        self.last = now
        frac = done / total if total else 1.0
        bar = "#" * int(30 * frac)
        sys.stderr.write("\rlevel %d [%-30s] %5.1f%%" % (level, bar, 100 * frac))
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


class SettingItem(NamedTuple):
    """One setting of the summary line: its text and where it came from ("given", "given, as
    the map's", "from the map" or "default")."""

    text: str
    source: str


@dataclass
class Settings:
    """The build settings a command works with: margin, self-collision and allowed link pairs
    (``allowed_pairs`` and ``srdf`` as SelfCollisionRules takes them), with where each came
    from for the summary line (``items``)."""

    margin: float = 0.0
    self_collision: bool = True
    allowed_pairs: list = field(default_factory=list)  # (link, link) pairs
    srdf: str | None = None
    n_allowed: int = 0  # the pairs the self-collision rules list (SRDF and allowed_pairs)
    items: list[SettingItem] = field(default_factory=list)

    def exact_checker(self, chain, scene, *, padding=0.0):
        from ..collision.exact import ExactChecker

        return ExactChecker(
            chain,
            scene,
            self_collision=self.self_collision,
            allowed_pairs=self.allowed_pairs,
            srdf=self.srdf,
            padding=padding,
        )

    def summary(self) -> str:
        """ "margin 0 m, self-collision off (from the map)": consecutive items of one source share its tag."""
        groups = []
        for text, source in self.items:
            if groups and groups[-1][1] == source:
                groups[-1][0].append(text)
            else:
                groups.append(([text], source))
        return ", ".join(
            "%s%s" % (", ".join(texts), "" if source == "default" else " (%s)" % source) for texts, source in groups
        )


def _same(a, b) -> bool:
    return abs(float(a) - float(b)) <= 1e-12 * max(1.0, abs(float(a)), abs(float(b)))


def _both(a, b) -> tuple:
    """Texts of two numbers for a message: %g, or repr when they differ and %g prints them alike."""
    a, b = float(a), float(b)
    return ("%g" % a, "%g" % b) if "%g" % a != "%g" % b or a == b else (repr(a), repr(b))


def _map_pairs(cmap) -> list | None:
    """The allowed link pairs a map records (a list of link-name pairs: CSpaceMap checks the
    field when it loads), None when it records none."""
    pairs = cmap.meta.get("allowed_pairs")
    return None if pairs is None else [tuple(p) for p in pairs]


def _pairs_text(pairs) -> str:
    pairs = sorted(tuple(sorted(p)) for p in pairs)
    return "none" if not pairs else "%d: %s" % (len(pairs), ", ".join("%s-%s" % p for p in pairs))


def map_settings(args, chain, cmap=None, where="map") -> Settings:
    """The settings of this command: each one the command line gives, else the map's (with a
    --map), else the default. With a map, MapError for a given setting the map was not built
    with, naming the setting and both values."""
    st = Settings()
    meta = cmap.meta if cmap is not None else {}

    def pick(given, recorded, default):
        if given is not None:
            return given, "given" if cmap is None else "given, as the map's"
        if cmap is not None:
            return recorded, "from the map"
        return default, "default"

    map_margin = float(meta.get("margin", 0.0)) if cmap is not None else 0.0
    if args.margin is not None and cmap is not None and not _same(args.margin, map_margin):
        raise MapError(
            "%s: built with margin %s m, asked for --margin %s m (rebuild the map, or leave --margin "
            "out to use the map's)" % ((where,) + _both(map_margin, args.margin))
        )
    st.margin, source = pick(args.margin, map_margin, 0.0)
    st.items.append(SettingItem("margin %g m" % st.margin, source))

    map_self = bool(meta.get("self_collision", True))
    if args.self_collision is not None and cmap is not None and args.self_collision != map_self:
        raise MapError(
            "%s: built with self-collision %s, asked for self-collision %s (rebuild the map, or leave "
            "--%sself-collision out to use the map's)"
            % (
                where,
                "on" if map_self else "off",
                "on" if args.self_collision else "off",
                "" if args.self_collision else "no-",
            )
        )
    st.self_collision, source = pick(args.self_collision, map_self, True)
    st.items.append(SettingItem("self-collision %s" % ("on" if st.self_collision else "off"), source))

    if args.srdf is not None or args.allow:
        st.allowed_pairs, st.srdf = allowed_pairs_arg(args.allow), args.srdf
    if st.self_collision:
        _pick_allowed_pairs(st, args, chain, cmap, where)
    if cmap is not None:
        _check_grid_settings(args, chain, cmap, where)
    return st


def _pick_allowed_pairs(st, args, chain, cmap, where) -> None:
    """Set ``st.allowed_pairs`` (with a map that records them and none given: the map's) and
    ``st.n_allowed``, and add their item; MapError when the pairs given, or those the map
    records, do not give the map's self-collision rules."""
    from ..collision.selfcollision import SelfCollisionRules

    meta = cmap.meta if cmap is not None else {}
    if args.srdf is not None or args.allow:
        rules = SelfCollisionRules(chain, allowed_pairs=st.allowed_pairs, srdf=st.srdf)
        if cmap is not None and rules.digest() != meta.get("rules_digest"):
            recorded = _map_pairs(cmap)
            raise MapError(
                "%s: built with other allowed link pairs (%s), asked for %s (--srdf/--allow)"
                % (
                    where,
                    _pairs_text(recorded)
                    if recorded is not None
                    else "rules hash %s..." % str(meta.get("rules_digest"))[:12],
                    _pairs_text(rules.listed),
                )
            )
        source = "given" if cmap is None else "given, as the map's"
    elif cmap is not None:
        recorded = _map_pairs(cmap)
        rules = SelfCollisionRules(chain, allowed_pairs=recorded or ())
        if rules.digest() != meta.get("rules_digest"):
            raise MapError(
                "%s: built with allowed link pairs %s; give the --srdf or --allow it was built with"
                % (
                    where,
                    "that it records only as a hash"
                    if recorded is None
                    else "(%s) that do not give its self-collision rules" % _pairs_text(recorded),
                )
            )
        st.allowed_pairs = sorted(tuple(sorted(p)) for p in rules.listed)
        source = "from the map"
    else:
        rules, source = None, "default"
    st.n_allowed = len(rules.listed) if rules is not None else 0
    st.items.append(
        SettingItem(
            "%d allowed link pair%s" % (st.n_allowed, "s" * (st.n_allowed > 1))
            if st.n_allowed
            else "no allowed link pairs",
            source,
        )
    )


def _check_grid_settings(args, chain, cmap, where) -> None:
    """MapError when ``--resolution`` or ``--bin-budget`` asks for another grid or bin budget
    than the map was built with."""
    if args.resolution is not None:
        from ..engine.auto import auto_resolution
        from ..engine.build import resolution_of

        res = resolution_arg(args.resolution, chain)
        asked = list(auto_resolution(chain) if res == "auto" else resolution_of(chain, res))
        if [int(r) for r in asked] != list(cmap.shape):
            raise MapError(
                "%s: built at resolution %s, asked for --resolution %s (%s)"
                % (where, "x".join(map(str, cmap.shape)), args.resolution, "x".join(str(int(r)) for r in asked))
            )
    if args.bin_budget is not None:
        asked = engine_options_arg(args.bin_budget).pairs_per_cell
        recorded = ((cmap.meta.get("stats") or {}).get("options") or {}).get("pairs_per_cell")
        if recorded is not None and not _same(asked, recorded):
            raise MapError(
                "%s: built with bin budget %s, asked for --bin-budget %s" % ((where,) + _both(recorded, asked))
            )


def read_map_arg(args):
    """The ``--map`` file, read and integrity-checked (not yet matched to a chain), or None. A
    level-tree file is read as its header (``engine.treefile.TreeHeader``): its rows are
    loaded by :func:`obtain_map`, once the chain and scene are known."""
    from ..engine.cmap import CSpaceMap
    from ..engine.treefile import read_tree_header
    from ..io.mapfile import TREE_FORMAT_VERSION, file_version

    if not getattr(args, "map", None):
        return None
    if file_version(args.map) == TREE_FORMAT_VERSION:
        return read_tree_header(args.map)
    return CSpaceMap.load(args.map)


class MapChain(NamedTuple):
    """What :func:`chain_for_map` returns."""

    chain: Chain
    taken: list[str]  # the settings taken from the map ("locked ...", "limits ..."), for the summary line


def chain_for_map(args, cmap, where="map") -> MapChain:
    """The chain of the robot options; with a map, the map's joints, locked values and limits
    where the command line gives none. MapError (naming the joint and both values) when the
    chain and the map still differ in any of them."""
    if cmap is None:
        return MapChain(load_chain(args), [])
    from ..errors import RobotModelError

    taken = []
    joints_from_map = args.joints is None
    if joints_from_map:
        args.joints = ",".join(cmap.joint_names)
        _refuse_locking_active_joints(args, cmap, where)
    locked = cmap.meta.get("locked") or {}  # joint -> finite value (CSpaceMap checks the field when it loads)
    try:
        chain = load_chain(args)
    except RobotModelError as exc:
        if not joints_from_map:
            raise
        raise MapError(
            "%s: built for another robot model, with joints %s: %s" % (where, ", ".join(cmap.joint_names), exc)
        ) from None
    fixed = None
    if not args.fix and locked:
        chain, fixed = _lock_as_the_map(args, chain, locked)
        if fixed:
            taken.append("locked %s" % ", ".join("%s=%g" % kv for kv in fixed.items()))
    if not args.limit and tuple(chain.joint_names) == tuple(cmap.joint_names):
        chain, limits = _limit_as_the_map(args, chain, cmap, fixed, where)
        if limits:
            taken.append("limits %s" % ", ".join("%s=%g:%g" % (n, lo, hi) for n, (lo, hi) in limits.items()))
    _check_chain_fits_map(chain, cmap, locked, where)
    return MapChain(chain, taken)


def _refuse_locking_active_joints(args, cmap, where) -> None:
    """MapError when ``--fix`` locks one of the map's active joints (which the chain takes)."""
    from .common import parse_fixed

    both = [name for name in parse_fixed(args.fix) if name in cmap.joint_names]
    if both:
        raise MapError(
            "%s: built with joint %s active, asked to lock it (--fix %s); a map answers only for "
            "its active joints: leave %s out of --fix, or build a map with it locked (keep it in "
            "--fix and name the active joints with --joints)" % (where, both[0], both[0], both[0])
        )


def _lock_as_the_map(args, chain, locked) -> tuple[Chain, dict]:
    """The chain with each joint whose default value differs from the map's ``locked`` value
    locked at it, and those values ({joint: value}). One joint at a time: a joint that mimics
    another cannot be locked, and follows once its master is."""
    from ..errors import RobotModelError

    fixed, tried = {}, set()
    while True:
        differ = [
            k for k, v in locked.items() if k in chain.locked and k not in tried and not _same(chain.locked[k], v)
        ]
        if not differ:
            break
        tried.add(differ[0])
        fixed[differ[0]] = float(locked[differ[0]])
        try:
            chain = load_chain(args, fixed=fixed)
        except RobotModelError:
            del fixed[differ[0]]
    return chain, fixed


def _limit_as_the_map(args, chain, cmap, fixed, where) -> tuple[Chain, dict]:
    """The chain with the map's limits for each bounded joint whose limits differ from the
    map's, and those limits ({joint: (lower, upper)}); ``fixed``: the locked values taken
    from the map (None: the command line's). MapError when the robot refuses them."""
    from ..errors import RobotModelError

    differ = {
        name: (float(lo), float(hi))
        for name, lo, hi, w, clo, chi in zip(
            cmap.joint_names, cmap.lower, cmap.upper, cmap.wrap, chain.lower, chain.upper
        )
        if not w and not (_same(lo, clo) and _same(hi, chi))
    }
    if differ:
        try:
            chain = load_chain(args, fixed=fixed, limits=differ)
        except RobotModelError as exc:
            raise MapError("%s: the map's joint limits do not fit this robot: %s" % (where, exc)) from None
    return chain, differ


def _check_chain_fits_map(chain, cmap, locked, where) -> None:
    """MapError naming the joint and both values unless ``chain`` has the map's active joints,
    their kinds (continuous or bounded) and limits, and its ``locked`` joints and values."""
    if tuple(chain.joint_names) != tuple(cmap.joint_names):
        raise MapError(
            "%s: built for joints %s, asked for %s" % (where, ", ".join(cmap.joint_names), ", ".join(chain.joint_names))
        )
    for name, lo, hi, w, clo, chi, cw in zip(
        cmap.joint_names, cmap.lower, cmap.upper, cmap.wrap, chain.lower, chain.upper, chain.wrap
    ):
        if bool(w) != bool(cw):
            raise MapError(
                "%s: built with joint %s %s, asked for it %s"
                % (where, name, "continuous" if w else "bounded", "continuous" if cw else "bounded (--limit)")
            )
        if not w and not (_same(lo, clo) and _same(hi, chi)):
            (lo_text, clo_text), (hi_text, chi_text) = _both(lo, clo), _both(hi, chi)
            raise MapError(
                "%s: built for limits [%s, %s] of joint %s, asked for [%s, %s] (--limit)"
                % (where, lo_text, hi_text, name, clo_text, chi_text)
            )
    asked = dict(chain.locked)
    if set(asked) != set(locked):
        raise MapError(
            "%s: built with locked joints %s, asked for %s"
            % (where, ", ".join(sorted(locked)) or "none", ", ".join(sorted(asked)) or "none")
        )
    for name, value in asked.items():
        if not _same(value, locked[name]):
            raise MapError(
                "%s: built with joint %s locked at %s, asked for %s (--fix)"
                % ((where, name) + _both(locked[name], value))
            )


def obtain_map(args, chain, scene, settings, cmap=None) -> CachedMap:
    """The map for these inputs: ``cmap`` (the --map, which the caller has matched to robot and
    scene with check_matches; ``path`` is then the --map's, ``reused`` True), else cached or built."""
    from ..engine.cache import CachedMap, cached_map

    if cmap is not None:
        from ..engine.treefile import TreeHeader, load_tree

        if isinstance(cmap, TreeHeader):
            cmap = load_tree(args.map, chain=chain, scene=scene)
        return CachedMap(cmap, True, Path(args.map))
    res = resolution_arg(args.resolution, chain)
    return cached_map(
        chain,
        scene,
        resolution=res,
        margin=settings.margin,
        self_collision=settings.self_collision,
        allowed_pairs=settings.allowed_pairs,
        srdf=settings.srdf,
        use_cache=not args.no_cache,
        progress=Progress(not args.quiet),
        options=engine_options_arg(args.bin_budget),
    )


def settings_line(settings, taken) -> str:
    text = settings.summary()
    if taken:
        text += "; %s (from the map)" % "; ".join(taken)
    return "settings: %s" % text


def engine_options_arg(text):
    """EngineOptions from ``--bin-budget`` (None: not given, the defaults apply: see
    auto_options); EngineOptions refuses a value that is not positive and finite."""
    if text is None:
        return None
    try:
        if not text.isascii() or "_" in text:  # float() takes other scripts' digits and 1_000
            raise ValueError(text)
        value = float(text)
    except ValueError:
        raise UsageError(
            "--bin-budget expects a positive number of pairs per map cell (e.g. %g or 48), got %r"
            % (EngineOptions.pairs_per_cell, text)
        ) from None
    return EngineOptions(pairs_per_cell=value)


def input_files(args) -> list:
    """(option, path) of every input file a command reads (robot, scene, SRDF, map, path)."""
    out = []
    for option, attr, kind in (
        ("the robot", "urdf", "robots"),
        ("--scene", "scene", "scenes"),
        ("--srdf", "srdf", None),
        ("--map", "map", None),
        ("--path", "path", None),
    ):
        value = getattr(args, attr, None)
        if isinstance(value, str) and value:
            out.append((option, bundled(value, kind) if kind else Path(value).expanduser()))
    return out


def _is_same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_output(path, what, inputs=(), *, stdout_ok=True):
    """The output ``path`` checked before any work: STDOUT for ``-``, else the Path. UsageError
    when ``-`` is given and standard output is closed; when the path is a folder, or cannot be
    looked up (a symlink loop, a component that is not a folder); when the file it names
    (symlinks followed to their final target) does not exist and that target's folder does
    not exist or is not writable; when it is an existing regular file that cannot be opened
    for writing, or whose folder (the temporary file's) is not writable; or when it is one of
    ``inputs`` ((option, path), symlinks and other names of the same file included). A FIFO
    or device is not opened here (that may block): it is written through, and a full device
    fails at the write (OutputError)."""
    from ..io.atomic import names_an_open_file

    if path is None:
        return None
    if path == STDOUT:
        if not stdout_ok:
            raise UsageError("%s cannot be '-' (standard output)" % what)
        if sys.stdout is None:
            raise UsageError("%s '-': standard output is closed" % what)
        return STDOUT
    p = Path(path).expanduser()
    try:
        st = os.stat(p)  # follows symlinks
    except FileNotFoundError:
        st = None
    except (OSError, ValueError) as exc:  # ELOOP, ENOTDIR, ENAMETOOLONG, EACCES, a NUL byte
        raise UsageError("%s %s: %s" % (what, p, getattr(exc, "strerror", None) or exc)) from None
    target = Path(os.path.realpath(p))  # the end of any symlinks: where a new file is created
    via = "" if target == p.absolute() else " (which resolves to %s)" % target
    folder = target.parent
    if st is None:
        if not folder.is_dir():
            raise UsageError("%s %s%s: folder %s does not exist" % (what, p, via, folder))
        if not os.access(folder, os.W_OK | os.X_OK):
            raise UsageError("%s %s%s: folder %s is not writable" % (what, p, via, folder))
    elif stat.S_ISDIR(st.st_mode):
        raise UsageError("%s %s is a folder" % (what, p))
    elif stat.S_ISREG(st.st_mode):
        try:  # opening for appending and writing no byte changes nothing, yet finds a file that refuses writes
            fd = os.open(p, os.O_WRONLY | os.O_APPEND | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0))
            try:
                os.write(fd, b"")
            finally:
                os.close(fd)
        except OSError as exc:
            raise UsageError("%s %s is not writable: %s" % (what, p, exc.strerror or exc)) from None
        if not names_an_open_file(str(p)) and not os.access(folder, os.W_OK | os.X_OK):
            raise UsageError(
                "%s %s%s: folder %s is not writable (the file is replaced through a temporary "
                "file there)" % (what, p, via, folder)
            )
    for option, inp in inputs:
        if _is_same_file(p, inp):
            raise UsageError(
                "%s %s is the file given as %s (%s); refusing to overwrite an input" % (what, p, option, inp)
            )
    return p


def loaded_inputs(chain=None, scene=None) -> list:
    """(what, path) of the files read with ``chain`` and ``scene`` beyond the files named on
    the command line: the robot's collision and visual meshes, the scene files a scene
    includes and its mesh files."""
    out = []
    if chain is not None:
        for body in chain.bodies:
            for g in body.collisions:
                if g.shape.source:
                    out.append(("a collision mesh of link %s" % g.link, Path(g.shape.source)))
            for v in body.visuals:
                for file in (v.mesh_file, getattr(v.shape, "source", None)):
                    if file:
                        out.append(("a visual mesh of link %s" % v.link, Path(file)))
    if scene is not None:
        for file in tuple(scene.files)[1:]:
            out.append(("a file the scene includes", Path(file)))
        for ob in scene.obstacles:
            if ob.shape.source:
                out.append(("the mesh of obstacle %s" % ob.name, Path(ob.shape.source)))
    return out


def protect_loaded_inputs(targets, chain=None, scene=None) -> None:
    """UsageError when an output of check_outputs ((target, what); None and STDOUT pass) is a file
    read with ``chain`` or ``scene`` (loaded_inputs): checked once they are loaded, before any
    map is built or any output written."""
    inputs = loaded_inputs(chain, scene)
    for target, what in targets:
        if target is None or target is STDOUT:
            continue
        for option, inp in inputs:
            if _is_same_file(target, inp):
                raise UsageError("%s %s is %s (%s); refusing to overwrite an input" % (what, target, option, inp))


def check_outputs(args, *targets):
    """check_output of each (path, what) of one command: distinct files, at most one on stdout."""
    inputs = input_files(args)
    out = [check_output(path, what, inputs) for path, what in targets]
    given = [(t, what) for t, (_, what) in zip(out, targets) if t is not None]
    for i, (a, wa) in enumerate(given):
        for b, wb in given[i + 1 :]:
            if (a is STDOUT and b is STDOUT) or (
                a is not STDOUT and b is not STDOUT and (a.resolve() == b.resolve() or _is_same_file(a, b))
            ):
                raise UsageError(
                    "%s and %s %s"
                    % (wa, wb, "both write to standard output" if a is STDOUT else "are the same file (%s)" % a)
                )
    return out


def write_output(target, data: bytes, what: str) -> None:
    """Write ``data`` to an output of check_output (standard output, or a path written by
    :func:`cspace_planner.io.atomic.atomic_write`); OutputError naming it when that fails."""
    from ..io.atomic import atomic_write

    try:
        if target is STDOUT:
            stream = getattr(sys.stdout, "buffer", None)
            sys.stdout.flush()
            if stream is None:
                sys.stdout.write(data.decode("utf-8", "replace"))
            else:
                stream.write(data)
                stream.flush()
        else:
            atomic_write(target, data)
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise OutputError(
            "cannot write %s %s: %s" % (what, "to standard output" if target is STDOUT else target, exc.strerror or exc)
        ) from None


def save_map(cmap, target) -> None:
    """Write the map file to an output of check_output (OutputError when that fails)."""
    write_output(target, cmap.to_bytes(), "output map")


def save_html(target, chain, scene, path, *, cmap=None, cspace=False) -> None:
    """Write the replay page to an output of check_output."""
    from ..viewer.replay import replay_html

    write_output(target, replay_html(chain, scene, path, cmap=cmap, cspace=cspace).encode("utf-8"), "replay file")


def message_stream(out, *targets):
    """Where a command's messages go: stderr when one of its outputs is standard output."""
    return stream_or_null(sys.stderr) if any(t is STDOUT for t in targets) else out


def map_summary(cmap, out, *, reused=False, where=None) -> None:
    st = cmap.stats
    tree = is_tree(cmap)
    print(
        "map: %s%s cells (%s), free %s%.1f%%%s"
        % (
            "level tree, " if tree else "",
            format(math.prod(cmap.shape), ","),
            " x ".join("%d %s" % (n, j) for n, j in zip(cmap.shape, cmap.joint_names)),
            "~" if tree else "",
            100 * cmap.free_fraction,
            "" if not where else ", %s %s" % ("reused" if reused else "saved to", where),
        ),
        file=out,
    )
    if tree:
        _tree_summary(cmap, out)
    if st:
        budget = st.get("options", {}).get("pairs_per_cell")
        print(
            "build time %.2f s, margin %g m, self-collision %s%s"
            % (
                st.get("time_s", 0.0),
                st.get("margin", 0.0),
                "on" if st.get("self_collision", True) else "off",
                "" if budget is None else ", bin budget %g" % budget,
            ),
            file=out,
        )
        if st.get("base_in_collision"):
            print(
                "the robot's base touches: %s (every configuration collides)"
                % ", ".join(sorted({b for _, b in st["base_in_collision"]})),
                file=out,
            )
        for warning in st.get("warnings", []):
            print("warning: %s" % warning, file=out)
        print(
            "  %-5s %-22s %12s %12s %12s %14s %8s"
            % ("level", "joint", "rows", "evaluated", "pruned", "points", "time s"),
            file=out,
        )
        for lv in st.get("levels", []):
            print(
                "  %-5d %-22s %12d %12d %12d %14d %8.2f"
                % (
                    lv["level"],
                    lv["joint"],
                    lv["rows_total"],
                    lv["rows_evaluated"],
                    lv["rows_pruned"],
                    lv["points"],
                    lv["time_s"],
                ),
                file=out,
            )


def _tree_summary(tree, out) -> None:
    """The level tree's part of :func:`map_summary`: how its free fraction is estimated, and per
    deeper level the rows computed so far."""
    print(
        "levels 1-%d dense; deeper rows are computed when a query first reaches them and kept (%s of %s MiB); "
        "free fraction estimated from the rows computed so far"
        % (tree.dense, format(tree.memory / 2**20, ".1f"), format(tree.memory_limit / 2**20, ".0f")),
        file=out,
    )
    print("  %-5s %-22s %10s %12s %8s %10s" % ("level", "joint", "kept", "computed", "free %", "time s"), file=out)
    for lv in tree.stats["tree"]:
        cells = lv["rows"] * tree.shape[lv["level"] - 1]
        print(
            "  %-5d %-22s %10d %12d %8s %10.2f"
            % (
                lv["level"],
                lv["joint"],
                lv["kept"],
                lv["rows"],
                "%.1f" % (100.0 * lv["free"] / cells) if cells else "-",
                lv["time_s"],
            ),
            file=out,
        )


# -- commands ---------------------------------------------------------------------


def cmd_scene(args, out) -> int:
    scene = load_scene_arg(args)
    print(scene.summary(), file=out)
    return EXIT_OK


def cmd_check(args, out) -> int:
    scene = load_scene_arg(args)
    cmap = read_map_arg(args) if not args.no_map else None
    chain, taken = chain_for_map(args, cmap, str(args.map))
    settings = map_settings(args, chain, cmap, str(args.map))
    q = parse_values(args.q, what="--q")
    if len(q) != chain.n:
        raise UsageError(
            "--q has %d values; the chain has %d active joints (%s)" % (len(q), chain.n, ", ".join(chain.joint_names))
        )
    if cmap is not None:
        cmap.check_matches(chain=chain, scene=scene, where=str(args.map))
    exact = settings.exact_checker(chain, scene, padding=settings.margin)
    print(settings_line(settings, taken), file=out)
    print("configuration: %s" % "  ".join("%s=%.6g" % (n, v) for n, v in zip(chain.joint_names, q)), file=out)
    outside = [
        n
        for n, v, lo, hi, w in zip(chain.joint_names, q, chain.lower, chain.upper, chain.wrap)
        if not w and not lo <= v <= hi
    ]
    if outside:
        print("outside the joint limits: %s" % ", ".join(outside), file=out)
    pairs = exact.colliding_pairs(q)
    dist = exact.distance(q)
    print("exact: %s (minimum distance %.4f m)" % ("IN COLLISION" if pairs else "free", dist), file=out)
    for a, b in pairs:
        print("  %s - %s" % (a, b), file=out)
    if not args.no_map:
        cached = obtain_map(args, chain, scene, settings, cmap)
        cmap, reused = cached.cmap, cached.reused
        tree = is_tree(cmap)
        cell = cmap.cell_of(q)
        if cell is None:
            verdict = "not free (outside the map's limits)"
        elif tree:
            refused = cmap.refusing_level(cell)
            verdict = (
                "free (certified: the whole cell %s is collision-free)" % (cell,)
                if refused is None
                else "not free (cell %s; level %d, body %s, collides)" % (cell, refused, chain.bodies[refused].name)
            )
            store_grown(cached)
        elif cmap.free[cell]:
            verdict = "free (certified: the whole cell %s is collision-free)" % (cell,)
        else:
            body = int(cmap.level[cell]) if cmap.level is not None else 0
            name = "base" if body == BASE_LEVEL else (chain.bodies[body].name if 0 < body < len(chain.bodies) else "?")
            verdict = "not free (cell %s; first colliding body %s)" % (cell, name)
        print(
            "map:   %s [%s %s, %s]"
            % (
                verdict,
                "x".join(map(str, cmap.shape)),
                "level tree" if is_tree(cmap) else "map",
                "reused" if reused else "built",
            ),
            file=out,
        )
    return EXIT_OK


def is_tree(cmap) -> bool:
    """True for a level-tree map (``engine.tree.LevelTree``)."""
    from ..engine.tree import LevelTree

    return isinstance(cmap, LevelTree)


def store_grown(cached) -> None:
    """Write a cached level tree back when it has grown (``engine.cache.store_grown``)."""
    from ..engine.cache import store_grown as store

    store(cached)


def cmd_build(args, out) -> int:
    (target,) = check_outputs(args, (args.output, "output map"))
    out = message_stream(out, target)
    chain = load_chain(args)
    scene = load_scene_arg(args)
    protect_loaded_inputs([(target, "output map")], chain, scene)
    settings = map_settings(args, chain)
    cmap, reused, where = obtain_map(args, chain, scene, settings)
    if target is not None:
        save_map(cmap, target)
        where = "standard output" if target is STDOUT else target
    map_summary(cmap, out, reused=reused, where=where)
    return EXIT_OK


def cmd_info(args, out) -> int:
    from ..engine.cmap import CSpaceMap
    from ..io.mapfile import FORMAT_VERSION, TREE_FORMAT_VERSION, file_version

    if file_version(args.map) == TREE_FORMAT_VERSION:
        return _tree_info(args, out)
    cmap = CSpaceMap.load(args.map)
    m = cmap.meta
    print("map file %s: format %d, engine %s" % (args.map, FORMAT_VERSION, m.get("engine_version")), file=out)
    print("robot %s (hash %s...)" % (m.get("robot"), str(m.get("robot_digest"))[:16]), file=out)
    print("scene %s (hash %s...)" % (m.get("scene"), str(m.get("scene_digest"))[:16]), file=out)
    for name, lo, hi, n, w in zip(cmap.joint_names, cmap.lower, cmap.upper, cmap.shape, cmap.wrap):
        print("  %-22s [%10.5g, %10.5g]  %5d cells%s" % (name, lo, hi, n, "  (continuous)" if w else ""), file=out)
    if m.get("locked"):
        print("locked: %s" % ", ".join("%s=%g" % kv for kv in m["locked"].items()), file=out)
    map_summary(cmap, out)
    return EXIT_OK


def _tree_info(args, out) -> int:
    """``info`` of a level-tree file: its grid and build record, and the rows it holds per level
    (read from the header; the rows are loaded only with the robot and scene)."""
    from ..engine.treefile import read_tree_header
    from ..io.mapfile import TREE_FORMAT_VERSION

    head = read_tree_header(args.map)
    m = head.meta
    st = m.get("stats", {})
    print(
        "map file %s: format %d (level tree), engine %s" % (args.map, TREE_FORMAT_VERSION, st.get("engine_version")),
        file=out,
    )
    print("robot %s (hash %s...)" % (m.get("robot"), str(m.get("robot_digest"))[:16]), file=out)
    print("scene %s (hash %s...)" % (m.get("scene"), str(m.get("scene_digest"))[:16]), file=out)
    for name, lo, hi, n, w in zip(head.joint_names, head.lower, head.upper, head.shape, head.wrap):
        print("  %-22s [%10.5g, %10.5g]  %5d cells%s" % (name, lo, hi, n, "  (continuous)" if w else ""), file=out)
    if m.get("locked"):
        print("locked: %s" % ", ".join("%s=%g" % kv for kv in m["locked"].items()), file=out)
    print(
        "levels 1-%d dense (%s cells, built in %.2f s, margin %g m, self-collision %s)"
        % (
            head.dense,
            format(math.prod(head.shape[: head.dense]), ","),
            st.get("time_s", 0.0),
            m.get("margin", 0.0),
            "on" if m.get("self_collision", True) else "off",
        ),
        file=out,
    )
    for lv in head.header["payload"]["levels"]:
        k = lv["level"]
        print("  level %d (%s): %d rows stored" % (k, head.joint_names[k - 1], lv["rows"]), file=out)
    return EXIT_OK


class PlanSetup(NamedTuple):
    """What :func:`_query_setup` reads for ``plan``."""

    chain: Chain
    scene: Scene
    start: np.ndarray  # (n,) joint values
    goal: np.ndarray  # (n,) joint values
    query: Query | None  # the scene's query of --query, None with --start/--goal
    taken: list[str]  # what chain_for_map took from the --map


def _moveit_setup(args):
    """``--request`` / ``--group`` as a MoveIt user means them: the request's (or ``--group``'s)
    SRDF group is active, the other joints are locked at the start state's values (or the
    PlanningScene's ``robot_state``) unless ``--fix``/``--joints`` say otherwise, and the
    scene's allowed-collision entries between two links of the robot are allowed pairs.
    Returns ``(start, goal)`` from the request, or None with ``--group`` alone."""
    from ..io.moveit import bind_request, load_request, read_scene_robot
    from ..io.srdf import group_joints
    from ..io.urdf import read_urdf

    urdf = bundled(args.urdf, "robots")
    scene_path = bundled(args.scene, "scenes")
    robot = read_scene_robot(scene_path) if scene_path.suffix.lower() in (".yaml", ".yml") else None
    model = read_urdf(urdf)
    if args.request:
        setup = bind_request(
            load_request(args.request),
            urdf,
            srdf=args.srdf,
            group=args.group,
            robot_state=robot.state if robot else None,
        )
        joints, fixed, ends = setup.joints, dict(setup.fixed), (setup.start, setup.goal)
    else:
        if args.srdf is None:
            raise UsageError("--group %s needs the robot's SRDF (--srdf)" % args.group)
        joints = group_joints(args.srdf, args.group, model)
        state = dict(robot.state) if robot else {}
        fixed = {n: v for n, v in state.items() if n in model.movable_order and n not in joints}
        ends = None
    if args.joints is None:
        args.joints = ",".join(joints)
    if not args.fix and fixed:
        args.fix = ["%s=%r" % kv for kv in fixed.items() if kv[0] not in joints and kv[0] in model.movable_order]
    if robot and robot.allowed:
        args.allow = list(args.allow) + [",".join(pair) for pair in robot.link_pairs(model.links)]
    return ends


def _query_setup(args, cmap=None) -> PlanSetup:
    """The chain, scene, start and goal of ``plan`` (``--query``, ``--request``, or
    ``--start``/``--goal`` with ``--group`` optional)."""
    scene = load_scene_arg(args)
    query = None
    ends = None
    if args.request and (args.query or args.start or args.goal):
        raise UsageError("give one of --request, --query or --start/--goal")
    if args.request or args.group:
        ends = _moveit_setup(args)
    if ends is not None:
        pass
    elif args.query:
        if args.start or args.goal:
            raise UsageError("give either --query or --start/--goal, not both")
        query = scene.query(args.query)
        if args.joints is None and query.joints:
            args.joints = ",".join(query.joints)
        if not args.fix and query.fixed:
            args.fix = ["%s=%r" % kv for kv in query.fixed.items()]
    elif not (args.start and args.goal):
        raise UsageError("give --start and --goal (joint values), --query NAME or --request FILE")
    chain, taken = chain_for_map(args, cmap, str(getattr(args, "map", None)))
    if ends is not None:
        start, goal = (np.asarray(v, float) for v in ends)
    elif query is not None:
        start, goal = np.asarray(query.start, float), np.asarray(query.goal, float)
    else:
        start, goal = parse_values(args.start, what="--start"), parse_values(args.goal, what="--goal")
    for what, q in (("start", start), ("goal", goal)):
        if len(q) != chain.n:
            raise UsageError(
                "%s has %d values; the chain has %d active joints (%s)"
                % (what, len(q), chain.n, ", ".join(chain.joint_names))
            )
    return PlanSetup(chain, scene, start, goal, query, taken)


def _check_endpoints(chain, exact, start, goal, margin) -> None:
    """Start and goal within the limits and collision-free (exact check), in milliseconds."""
    from ..planning.planner import check_clear, check_limits

    for what, q in (("start", start), ("goal", goal)):
        check_clear(exact, check_limits(chain, q, what), what, margin)


def cmd_plan(args, out) -> int:
    from ..planning.planner import plan, planner_name

    planner_name(args.planner)  # unknown planner: error before any work
    path_out, html_out = check_outputs(args, (args.output, "path file"), (args.html, "replay file"))
    out = message_stream(out, path_out, html_out)
    cmap = read_map_arg(args)  # a --map for other inputs is refused before any other work
    setup = _query_setup(args, cmap)
    chain, scene, start, goal, query = setup.chain, setup.scene, setup.start, setup.goal, setup.query
    protect_loaded_inputs([(path_out, "path file"), (html_out, "replay file")], chain, scene)
    settings = map_settings(args, chain, cmap, str(args.map))
    if cmap is not None:
        cmap.check_matches(chain=chain, scene=scene, where=str(args.map))
    exact = settings.exact_checker(chain, scene, padding=settings.margin)  # as plan(exact=) requires
    _check_endpoints(chain, exact, start, goal, settings.margin)  # before any map is built
    cached = obtain_map(args, chain, scene, settings, cmap)
    cmap, reused, where = cached
    if args.cspace:  # a map the view cannot draw: refused before planning, nothing written
        from ..viewer.replay import check_cspace_view

        check_cspace_view(chain, cmap)
    print(settings_line(settings, setup.taken), file=out)
    print(
        "map: %s cells, free %.1f%% (%s)"
        % (
            "x".join(map(str, cmap.shape)),
            100 * cmap.free_fraction,
            "reused from %s" % where if reused else "built in %.2f s" % cmap.stats.get("time_s", 0.0),
        ),
        file=out,
    )
    result = plan(cmap, start, goal, planner=args.planner, time_limit=args.time_limit, seed=args.seed, exact=exact)
    store_grown(cached)  # a level tree keeps the rows this plan computed
    attached = result.meta.get("attached") or []
    print(
        "plan: %s with %s in %.3f s, %d waypoints, certified %s%s%s"
        % (
            result.status,
            result.planner,
            result.solve_time_s,
            len(result.path),
            "yes" if result.certified else "no",
            ""
            if not attached
            else " (%s joined to the certified cells by a clearance-certified motion)" % " and ".join(attached),
            "" if not result.reason else " (%s)" % result.reason,
        ),
        file=out,
    )
    if result.status not in ("exact",):
        print("planning %s: %s" % (result.status, result.reason or "no path found"), file=stream_or_null(sys.stderr))
        return EXIT_FAILED
    doc = path_document(chain, scene, result, cmap)
    if query is not None:
        doc["query"] = query.name
    if path_out is not None:
        write_output(path_out, (json.dumps(doc, indent=1) + "\n").encode(), "path file")
        print("path written to %s" % ("standard output" if path_out is STDOUT else path_out), file=out)
    if html_out is not None:
        save_html(html_out, chain, scene, result.path, cmap=cmap if args.cspace else None, cspace=args.cspace)
        print(
            "replay written to %s%s"
            % (
                "standard output" if html_out is STDOUT else html_out,
                "" if html_out is STDOUT else " (open it in a browser)",
            ),
            file=out,
        )
    if args.view:
        serve_viewer(chain, scene, result.path, cmap if args.cspace else None, args.cspace, out)
    return EXIT_OK


def serve_viewer(chain, scene, path, cmap, cspace, out) -> None:
    from ..viewer.replay import serve, stop_on_termination, wait_forever

    with stop_on_termination():  # from the server's start: serve() stops it on any interruption
        viewer = serve(chain, scene, path, cmap=cmap, cspace=cspace)

        def announce():
            release_warnings()
            print("meshcat viewer at %s (Ctrl-C to stop)" % viewer.url, file=out)
            out.flush()

        wait_forever(viewer, announce=announce)


def cmd_view(args, out) -> int:
    """Replay a saved path: into a self-contained HTML file with --html, else in a live viewer."""
    (html_out,) = check_outputs(args, (args.html, "replay file"))
    out = message_stream(out, html_out)
    scene = load_scene_arg(args)
    cmap = read_map_arg(args)
    chain, taken = chain_for_map(args, cmap, str(args.map))
    settings = map_settings(args, chain, cmap, str(args.map))
    if cmap is not None:
        cmap.check_matches(chain=chain, scene=scene, where=str(args.map))
    protect_loaded_inputs([(html_out, "replay file")], chain, scene)
    path = read_path_file(args.path, chain)
    if args.cspace:
        from ..viewer.replay import check_cspace_view

        cmap, _, _ = obtain_map(args, chain, scene, settings, cmap)
        check_cspace_view(chain, cmap)
    if cmap is not None:
        print(settings_line(settings, taken), file=out)
    if html_out is not None:
        save_html(html_out, chain, scene, path, cmap=cmap if args.cspace else None, cspace=args.cspace)
        print("replay written to %s" % ("standard output" if html_out is STDOUT else html_out), file=out)
    else:
        serve_viewer(chain, scene, path, cmap if args.cspace else None, args.cspace, out)
    return EXIT_OK


def cmd_bench(args, out) -> int:
    from ..bench import suite as bench

    mbm_only = {
        "DIR": args.dir,
        "--problems": args.problems,
        "--queries-per-scene": args.queries_per_scene,
        "--time-limit": args.time_limit,
        "--robot": args.robot,
        "--srdf": args.srdf,
        "--json": args.json,
    }
    if args.what == "mbm":  # the folder, robot files and output checked before any work; defaults filled in
        if args.dir is None:
            raise UsageError("bench mbm needs the folder of the problems (DIR)")
        if not Path(args.dir).is_dir():
            raise UsageError("bench mbm: %s is not a folder" % args.dir)
        if args.arena is not None or args.interleaved:
            raise UsageError("--arena and --interleaved go with bench plan")
        for option, value in (("--robot", args.robot), ("--srdf", args.srdf)):
            if value is not None and not Path(value).is_file():
                raise UsageError("%s %s: no such file" % (option, value))
        args.problems = 3 if args.problems is None else args.problems
        args.queries_per_scene = 3 if args.queries_per_scene is None else args.queries_per_scene
        args.time_limit = 10.0 if args.time_limit is None else args.time_limit
        if args.json is not None:
            args.json = str(check_output(args.json, "--json file", stdout_ok=False))
    elif any(v is not None for v in mbm_only.values()):
        raise UsageError("%s: only with bench mbm" % ", ".join(k for k, v in mbm_only.items() if v is not None))
    if args.arena is not None:
        if args.what != "plan" or args.interleaved:
            raise UsageError("--arena goes with bench plan (without --interleaved)")
        db = check_output(args.arena, "--arena database", stdout_ok=False)
        check_output(str(db.with_suffix(".log")), "--arena log (beside the database)", [("--arena", db)])
        args.arena = str(db)
    return bench.run(args, out)


def register(sub) -> None:
    """Add the subcommands to the argparse sub-parsers object ``sub``."""
    p = sub.add_parser("scene", help="summarise a scene file")
    p.add_argument("scene", metavar="FILE")
    p.set_defaults(func=cmd_scene)

    p = sub.add_parser("check", help="exact and map verdicts for one configuration")
    add_robot_options(p)
    add_scene_option(p)
    p.add_argument("--q", required=True, help='joint values, e.g. "0 45deg 0.1" (rad or m; deg suffix allowed)')
    p.add_argument("--map", help="a saved map to use instead of the cached one")
    p.add_argument("--no-map", action="store_true", help="exact verdict only")
    add_build_options(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("build", help="build (or reuse) the C-space map and print its summary")
    add_robot_options(p)
    add_scene_option(p)
    add_build_options(p)
    p.add_argument("-o", "--output", help="also write the map to this file ('-': standard output)")
    p.set_defaults(func=cmd_build)

    _register_plan(sub)
    _register_view_info_bench(sub)


def _register_plan(sub) -> None:
    p = sub.add_parser("plan", help="plan a certified path and write it (JSON, HTML replay, live view)")
    add_robot_options(p)
    add_scene_option(p)
    p.add_argument("--start", help="start joint values (rad or m; deg suffix allowed)")
    p.add_argument("--goal", help="goal joint values")
    p.add_argument("--query", help="a named query of the scene file instead of --start/--goal")
    p.add_argument(
        "--request",
        help="a MoveIt MotionPlanRequest YAML instead of --start/--goal: its group (from the --srdf) is "
        "planned, its start state locks the other joints, its joint constraints are the goal",
    )
    p.add_argument("--group", help="the SRDF group to plan (default: the request's); with --start/--goal, its joints")
    p.add_argument("--map", help="a saved map to use (must match robot and scene)")
    add_build_options(p)
    p.add_argument("--planner", default="RRTConnect", help="OMPL planner (default RRTConnect)")
    p.add_argument(
        "--time-limit",
        type=number_type("--time-limit", positive=True, maximum=MAX_TIME_LIMIT),
        default=5.0,
        help="planning time budget, s",
    )
    p.add_argument(
        "--seed",
        type=number_type("--seed", integer=True, minimum=0, maximum=2**32 - 1),
        help="random seed for repeatable plans (0 to 2^32-1)",
    )
    p.add_argument("-o", "--output", help="write the path as JSON ('-': standard output)")
    p.add_argument("--html", help="write a self-contained replay page ('-': standard output)")
    p.add_argument(
        "--cspace",
        action="store_true",
        help="draw the C-space view too (of more than 3 joints: its projection on the first 3)",
    )
    p.add_argument("--view", action="store_true", help="serve a live meshcat view until Ctrl-C")
    p.set_defaults(func=cmd_plan)


def _register_view_info_bench(sub) -> None:
    p = sub.add_parser("view", help="replay a saved path")
    add_robot_options(p)
    add_scene_option(p)
    p.add_argument("--path", required=True, help="path JSON written by plan -o")
    p.add_argument(
        "--html", help="write a self-contained replay page instead of serving a live view ('-': standard output)"
    )
    p.add_argument("--cspace", action="store_true", help="draw the C-space view too (builds or reuses the map)")
    p.add_argument("--map", help="a saved map for --cspace")
    add_build_options(p)
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("info", help="describe a saved map file")
    p.add_argument("map", metavar="MAP")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("bench", help="benchmarks: exact checker, map build, planning, MotionBenchMaker")
    p.add_argument("what", choices=["exact", "build", "plan", "mbm"])
    p.add_argument(
        "dir",
        nargs="?",
        metavar="DIR",
        help="mbm: a MotionBenchMaker family folder (sceneNNNN.yaml + requestNNNN.yaml) or a folder of them. "
        "The robot is the family name's last part (box_ur5: ur5): the first ur5/ur5.urdf or ur5.urdf in the "
        "family folder or a folder above it (MotionBenchMaker's layout: problems/box_ur5/ beside ur5/ur5.urdf), "
        "with ur5.srdf beside it; or --robot/--srdf",
    )
    p.add_argument(
        "--problems",
        type=number_type("--problems", integer=True, minimum=1),
        help="mbm: the first N problems of each family (default 3)",
    )
    p.add_argument(
        "--queries-per-scene",
        type=number_type("--queries-per-scene", integer=True, minimum=1),
        help="mbm: warm queries per scene on the grown tree (default 3)",
    )
    p.add_argument(
        "--time-limit",
        type=number_type("--time-limit", positive=True, maximum=MAX_TIME_LIMIT),
        help="mbm: planning time limit per query, s (default 10)",
    )
    p.add_argument("--robot", metavar="URDF", help="mbm: the robot's URDF instead of the one the family names")
    p.add_argument("--srdf", metavar="SRDF", help="mbm: the robot's SRDF (default: the URDF's name with .srdf)")
    p.add_argument("--json", metavar="FILE", help="mbm: also write every run as JSON to this file")
    p.add_argument(
        "--repeats",
        type=number_type("--repeats", integer=True, minimum=1),
        default=3,
        help="repeats per measurement (medians are printed)",
    )
    p.add_argument("--quick", action="store_true", help="smaller problems, for a smoke test")
    p.add_argument("--arena", help="plan: also write an OMPL benchmark log and Planner Arena database here")
    p.add_argument(
        "--interleaved",
        metavar="SCENE",
        help="plan: instead, the auto map's bin budget against the engine's default on this scene's "
        "3-joint queries, seeds interleaved",
    )
    p.add_argument(
        "--seeds",
        type=number_type("--seeds", integer=True, minimum=1),
        default=40,
        help="plan --interleaved: seeds per query (default 40)",
    )
    p.set_defaults(func=cmd_bench)
