"""Subcommands of ``cspace-plan`` beyond ``robot``: scene, check, build, plan, view, info, bench.

Each ``cmd_*`` takes the parsed arguments and the output stream and returns the
exit code; bad input raises a CSpaceError subclass that ``cli.main`` turns into
one ``error:`` line and exit code 2.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

from .cli import EXIT_FAILED, EXIT_OK, UsageError, add_robot_options, bundled, load_chain, parse_values
from .auto import budget_text, is_auto
from .options import EngineOptions

log = logging.getLogger(__name__)


# -- shared option groups ----------------------------------------------------------

def add_scene_option(p, required=True):
    p.add_argument("--scene", required=required, help="scene file (project YAML, MoveIt .scene or PlanningScene "
                                                       "YAML), or the name of a bundled scene")


def add_build_options(p):
    g = p.add_argument_group("map build options")
    g.add_argument("--resolution", default="auto",
                   help="cells per joint: N, or N1,N2,...; 'auto' (default) balances the cells by each joint's "
                        "lever arm (a cell of any joint moves the robot about equally far) and takes the auto "
                        "bin budget (--bin-budget)")
    g.add_argument("--bin-budget", metavar="PAIRS", default=None,
                   help="obstacle-point x row pairs per map cell the engine may spend on finer link bins "
                        "(default: %s with --resolution auto, else %g): more gives a tighter map (more "
                        "certified-free cells) for a longer build; for planning through narrow passages try 48 "
                        "(see the README's planning benchmark)"
                        % (budget_text(), EngineOptions.pairs_per_cell))
    g.add_argument("--margin", type=float, default=0.0, help="extra clearance around every obstacle, m")
    g.add_argument("--no-self-collision", action="store_true", help="ignore collisions between the robot's links")
    g.add_argument("--srdf", help="MoveIt SRDF whose disable_collisions pairs are allowed")
    g.add_argument("--allow", action="append", default=[], metavar="LINK_A,LINK_B",
                   help="allow contact between two links; repeatable")
    g.add_argument("--no-cache", action="store_true", help="build afresh and do not keep the map in the cache")
    g.add_argument("--quiet", action="store_true", help="no progress bar")


def load_scene_arg(args):
    from .scene import load_scene

    return load_scene(bundled(args.scene, "scenes"))


def resolution_arg(text, chain) -> list | str:
    """Cells per joint from ``--resolution``, or "auto" (what the cache and the engine take)."""
    if is_auto(text):
        return "auto"
    try:
        values = [int(v) for v in str(text).replace(",", " ").split()]
    except ValueError:
        raise UsageError("--resolution expects N or N1,N2,... (integers) or 'auto', got %r" % text) from None
    if len(values) == 1:
        values = values * chain.n
    if len(values) != chain.n:
        raise UsageError("--resolution has %d values; the chain has %d active joints (%s)"
                         % (len(values), chain.n, ", ".join(chain.joint_names)))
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
        self.enabled = enabled and sys.stderr.isatty()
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


def obtain_map(args, chain, scene):
    """The map for these inputs: ``--map`` (checked against robot and scene), else cached or built."""
    from .cache import cached_map
    from .cmap import CSpaceMap

    if getattr(args, "map", None):
        return CSpaceMap.load(args.map, chain=chain, scene=scene), True, Path(args.map)
    res = resolution_arg(args.resolution, chain)
    return cached_map(chain, scene, resolution=res, margin=args.margin, self_collision=not args.no_self_collision,
                      allowed_pairs=allowed_pairs_arg(args.allow), srdf=args.srdf, use_cache=not args.no_cache,
                      progress=Progress(not args.quiet), options=engine_options_arg(args.bin_budget))


def engine_options_arg(text):
    """EngineOptions from ``--bin-budget`` (None: not given, the defaults apply: see
    auto_options); EngineOptions refuses a value that is not positive and finite."""
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise UsageError("--bin-budget expects a positive number of pairs per map cell (e.g. %g or 48), got %r"
                         % (EngineOptions.pairs_per_cell, text)) from None
    return EngineOptions(pairs_per_cell=value)


def check_writable(path, what):
    """UsageError unless ``path`` can be written (its folder exists and is writable)."""
    if path is None:
        return None
    p = Path(path).expanduser()
    folder = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise UsageError("%s %s is a folder" % (what, p))
    if not folder.is_dir():
        raise UsageError("%s %s: folder %s does not exist" % (what, p, folder))
    if not os.access(folder, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise UsageError("%s %s is not writable" % (what, p))
    return p


def map_summary(cmap, out, *, reused=False, where=None) -> None:
    st = cmap.stats
    cells = int(np.prod(cmap.shape))
    print("map: %s cells (%s), free %.1f%%%s" % (
        format(cells, ","), " x ".join("%d %s" % (n, j) for n, j in zip(cmap.shape, cmap.joint_names)),
        100 * cmap.free_fraction, "" if not where else ", %s %s" % ("reused" if reused else "saved to", where)),
        file=out)
    if st:
        budget = st.get("options", {}).get("pairs_per_cell")
        print("build time %.2f s, margin %g m, self-collision %s%s" % (
            st.get("time_s", 0.0), st.get("margin", 0.0), "on" if st.get("self_collision", True) else "off",
            "" if budget is None else ", bin budget %g" % budget), file=out)
        if st.get("base_in_collision"):
            print("the robot's base touches: %s (every configuration collides)"
                  % ", ".join(sorted({b for _, b in st["base_in_collision"]})), file=out)
        for warning in st.get("warnings", []):
            print("warning: %s" % warning, file=out)
        print("  %-5s %-22s %12s %12s %12s %14s %8s" % ("level", "joint", "rows", "evaluated", "pruned", "points",
                                                       "time s"), file=out)
        for lv in st.get("levels", []):
            print("  %-5d %-22s %12d %12d %12d %14d %8.2f" % (
                lv["level"], lv["joint"], lv["rows_total"], lv["rows_evaluated"], lv["rows_pruned"],
                lv["points"], lv["time_s"]), file=out)


# -- commands ---------------------------------------------------------------------

def cmd_scene(args, out) -> int:
    scene = load_scene_arg(args)
    print(scene.summary(), file=out)
    return EXIT_OK


def cmd_check(args, out) -> int:
    from .exact import ExactChecker

    chain = load_chain(args)
    scene = load_scene_arg(args)
    q = parse_values(args.q, what="--q")
    if len(q) != chain.n:
        raise UsageError("--q has %d values; the chain has %d active joints (%s)"
                         % (len(q), chain.n, ", ".join(chain.joint_names)))
    exact = ExactChecker(chain, scene, self_collision=not args.no_self_collision,
                         allowed_pairs=allowed_pairs_arg(args.allow), srdf=args.srdf, padding=args.margin)
    print("configuration: %s" % "  ".join("%s=%.6g" % (n, v) for n, v in zip(chain.joint_names, q)), file=out)
    outside = [n for n, v, lo, hi, w in zip(chain.joint_names, q, chain.lower, chain.upper, chain.wrap)
               if not w and not lo <= v <= hi]
    if outside:
        print("outside the joint limits: %s" % ", ".join(outside), file=out)
    pairs = exact.colliding_pairs(q)
    dist = exact.distance(q)
    print("exact: %s (minimum distance %.4f m)" % ("IN COLLISION" if pairs else "free", dist), file=out)
    for a, b in pairs:
        print("  %s - %s" % (a, b), file=out)
    if not args.no_map:
        cmap, reused, where = obtain_map(args, chain, scene)
        cell = cmap.cell_of(q)
        if cell is None:
            verdict = "not free (outside the map's limits)"
        elif cmap.free[cell]:
            verdict = "free (certified: the whole cell %s is collision-free)" % (cell,)
        else:
            body = int(cmap.level[cell]) if cmap.level is not None else 0
            name = "base" if body == 255 else (chain.bodies[body].name if 0 < body < len(chain.bodies) else "?")
            verdict = "not free (cell %s; first colliding body %s)" % (cell, name)
        print("map:   %s [%s map, %s]" % (verdict, "x".join(map(str, cmap.shape)), "reused" if reused else "built"),
              file=out)
    return EXIT_OK


def cmd_build(args, out) -> int:
    chain = load_chain(args)
    scene = load_scene_arg(args)
    target = check_writable(args.output, "output map")
    cmap, reused, where = obtain_map(args, chain, scene)
    if target is not None:
        cmap.save(target)
        where = target
    map_summary(cmap, out, reused=reused, where=where)
    return EXIT_OK


def cmd_info(args, out) -> int:
    from .cmap import FORMAT_VERSION, CSpaceMap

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


def _query_setup(args):
    """Chain, scene, start, goal and the query (or None) for plan."""
    scene = load_scene_arg(args)
    query = None
    if args.query:
        if args.start or args.goal:
            raise UsageError("give either --query or --start/--goal, not both")
        query = scene.query(args.query)
        if args.joints is None and query.joints:
            args.joints = ",".join(query.joints)
        if not args.fix and query.fixed:
            args.fix = ["%s=%r" % kv for kv in query.fixed.items()]
    elif not (args.start and args.goal):
        raise UsageError("give --start and --goal (joint values), or --query NAME")
    chain = load_chain(args)
    if query is not None:
        start, goal = np.asarray(query.start, float), np.asarray(query.goal, float)
    else:
        start, goal = parse_values(args.start, what="--start"), parse_values(args.goal, what="--goal")
    for what, q in (("start", start), ("goal", goal)):
        if len(q) != chain.n:
            raise UsageError("%s has %d values; the chain has %d active joints (%s)"
                             % (what, len(q), chain.n, ", ".join(chain.joint_names)))
    return chain, scene, start, goal, query


def _check_endpoints(chain, exact, start, goal, margin) -> None:
    """Start and goal within the limits and collision-free (exact check), in milliseconds."""
    from .planning import check_clear, check_limits

    for what, q in (("start", start), ("goal", goal)):
        check_clear(exact, check_limits(chain, q, what), what, margin)


def path_document(chain, scene, result, cmap, args) -> dict:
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
        "map": {"resolution": list(cmap.shape), "margin": float(cmap.meta.get("margin", 0.0)),
                "hash": cmap.meta.get("cache_key") or hash_of_map(cmap)},
    }


def hash_of_map(cmap) -> str:
    import hashlib

    return hashlib.sha256(np.packbits(cmap.free.reshape(-1)).tobytes()).hexdigest()


def write_json(path: Path, doc: dict) -> None:
    from .cmap import atomic_write

    atomic_write(path, (json.dumps(doc, indent=1) + "\n").encode())


def cmd_plan(args, out) -> int:
    from .planning import plan, planner_name

    planner_name(args.planner)  # unknown planner: error before any work
    path_out = check_writable(args.output, "path file")
    html_out = check_writable(args.html, "replay file")
    chain, scene, start, goal, query = _query_setup(args)
    from .exact import ExactChecker

    exact = ExactChecker(chain, scene, self_collision=not args.no_self_collision,
                         allowed_pairs=allowed_pairs_arg(args.allow), srdf=args.srdf)
    # before any map is built; a --map file is read first, so a map for other inputs is refused first
    cmap, reused, where = obtain_map(args, chain, scene) if args.map else (None, False, None)
    _check_endpoints(chain, exact, start, goal, float(args.margin or 0.0))
    if cmap is None:
        cmap, reused, where = obtain_map(args, chain, scene)
    print("map: %s cells, free %.1f%% (%s)" % ("x".join(map(str, cmap.shape)), 100 * cmap.free_fraction,
                                              "reused from %s" % where if reused else
                                              "built in %.2f s" % cmap.stats.get("time_s", 0.0)), file=out)
    result = plan(cmap, start, goal, planner=args.planner, time_limit=args.time_limit, seed=args.seed, exact=exact)
    attached = result.meta.get("attached") or []
    print("plan: %s with %s in %.3f s, %d waypoints, certified %s%s%s" % (
        result.status, result.planner, result.solve_time_s, len(result.path), "yes" if result.certified else "no",
        "" if not attached else " (%s joined to the certified cells by a clearance-certified motion)"
        % " and ".join(attached),
        "" if not result.reason else " (%s)" % result.reason), file=out)
    if result.status not in ("exact",):
        print("planning %s: %s" % (result.status, result.reason or "no path found"), file=sys.stderr)
        return EXIT_FAILED
    doc = path_document(chain, scene, result, cmap, args)
    if query is not None:
        doc["query"] = query.name
    if path_out is not None:
        write_json(path_out, doc)
        print("path written to %s" % path_out, file=out)
    if html_out is not None:
        from .viewer import save_replay_html

        save_replay_html(html_out, chain, scene, result.path, cmap=cmap if args.cspace else None, cspace=args.cspace)
        print("replay written to %s (open it in a browser)" % html_out, file=out)
    if args.view:
        _serve(chain, scene, result.path, cmap if args.cspace else None, args.cspace, out)
    return EXIT_OK


def _serve(chain, scene, path, cmap, cspace, out) -> None:
    from .viewer import serve, stop_on_termination, wait_forever

    with stop_on_termination():  # from the server's start: serve() stops it on any interruption
        viewer = serve(chain, scene, path, cmap=cmap, cspace=cspace)

        def announce():
            print("meshcat viewer at %s (Ctrl-C to stop)" % viewer.url, file=out)
            out.flush()

        wait_forever(viewer, announce=announce)


def load_path_file(path, chain) -> np.ndarray:
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except OSError as exc:
        raise UsageError("%s: cannot read path file: %s" % (p, exc.strerror or exc)) from None
    except ValueError as exc:
        raise UsageError("%s: not a JSON path file: %s" % (p, exc)) from None
    if not isinstance(doc, dict) or "path" not in doc or "joint_names" not in doc:
        raise UsageError("%s: not a cspace-plan path file (needs joint_names and path)" % p)
    if list(doc["joint_names"]) != list(chain.joint_names):
        raise UsageError("%s: path is for joints %s, the chain has %s"
                         % (p, ", ".join(doc["joint_names"]), ", ".join(chain.joint_names)))
    try:
        arr = np.asarray(doc["path"], dtype=float)
    except (TypeError, ValueError):
        raise UsageError("%s: path rows must be numbers" % p) from None
    if arr.ndim != 2 or arr.shape[1] != chain.n or len(arr) < 1:
        raise UsageError("%s: path must be a list of %d-value rows" % (p, chain.n))
    return arr


def cmd_view(args, out) -> int:
    """Replay a saved path: into a self-contained HTML file with --html, else in a live viewer."""
    chain = load_chain(args)
    scene = load_scene_arg(args)
    path = load_path_file(args.path, chain)
    html_out = check_writable(args.html, "replay file")
    cmap = None
    if args.cspace:
        cmap, _, _ = obtain_map(args, chain, scene)
    if html_out is not None:
        from .viewer import save_replay_html

        save_replay_html(html_out, chain, scene, path, cmap=cmap, cspace=args.cspace)
        print("replay written to %s" % html_out, file=out)
    else:
        _serve(chain, scene, path, cmap, args.cspace, out)
    return EXIT_OK


def cmd_bench(args, out) -> int:
    from . import bench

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
    p.add_argument("-o", "--output", help="also write the map to this file")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("plan", help="plan a certified path and write it (JSON, HTML replay, live view)")
    add_robot_options(p)
    add_scene_option(p)
    p.add_argument("--start", help="start joint values (rad or m; deg suffix allowed)")
    p.add_argument("--goal", help="goal joint values")
    p.add_argument("--query", help="a named query of the scene file instead of --start/--goal")
    p.add_argument("--map", help="a saved map to use (must match robot and scene)")
    add_build_options(p)
    p.add_argument("--planner", default="RRTConnect", help="OMPL planner (default RRTConnect)")
    p.add_argument("--time-limit", type=float, default=5.0, help="planning time budget, s")
    p.add_argument("--seed", type=int, help="random seed for repeatable plans")
    p.add_argument("-o", "--output", help="write the path as JSON")
    p.add_argument("--html", help="write a self-contained replay page")
    p.add_argument("--cspace", action="store_true", help="draw the C-space view too (2 or 3 joints)")
    p.add_argument("--view", action="store_true", help="serve a live meshcat view until Ctrl-C")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("view", help="replay a saved path")
    add_robot_options(p)
    add_scene_option(p)
    p.add_argument("--path", required=True, help="path JSON written by plan -o")
    p.add_argument("--html", help="write a self-contained replay page instead of serving a live view")
    p.add_argument("--cspace", action="store_true", help="draw the C-space view too (builds or reuses the map)")
    p.add_argument("--map", help="a saved map for --cspace")
    add_build_options(p)
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("info", help="describe a saved map file")
    p.add_argument("map", metavar="MAP")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("bench", help="benchmarks: exact checker, map build, planning")
    p.add_argument("what", choices=["exact", "build", "plan"])
    p.add_argument("--repeats", type=int, default=3, help="repeats per measurement (medians are printed)")
    p.add_argument("--quick", action="store_true", help="smaller problems, for a smoke test")
    p.add_argument("--arena", help="plan: also write an OMPL benchmark log and Planner Arena database here")
    p.add_argument("--interleaved", metavar="SCENE",
                   help="plan: instead, the auto map's bin budget against the engine's default on this scene's "
                        "3-joint queries, seeds interleaved")
    p.add_argument("--seeds", type=int, default=40, help="plan --interleaved: seeds per query (default 40)")
    p.set_defaults(func=cmd_bench)

