"""The ``cspace-plan`` command line: argument parsing and subcommand dispatch.

``main(argv) -> int`` is the whole interface (testable without a subprocess).
Exit codes: 0 success; 1 planning failed or infeasible; 2 bad input, reported
as one ``error: ...`` line on stderr with no traceback.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
import numpy as np

from .data import resolve as bundled
from .errors import CSpaceError

log = logging.getLogger(__name__)

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class UsageError(CSpaceError):
    """Bad command-line input that argparse itself does not catch."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every other bad input
        raise UsageError("%s: %s" % (self.prog, message))


_NUMBER = re.compile(r"^([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)(deg)?$")


def parse_values(text: str, *, what: str = "joint values") -> np.ndarray:
    """(n,) float from ``"0 45deg 0.1"`` or ``"0,0.5,1"``: radians or metres, ``deg`` suffix allowed."""
    tokens = [t for t in re.split(r"[\s,]+", text.strip()) if t]
    if not tokens:
        raise UsageError("%s: no values in %r" % (what, text))
    out = []
    for tok in tokens:
        m = _NUMBER.match(tok)
        if not m:
            raise UsageError("%s: %r is not a number (use radians or metres, or a 'deg' suffix)" % (what, tok))
        v = float(m.group(1))
        out.append(np.deg2rad(v) if m.group(2) else v)
    return np.array(out)


def parse_fixed(items) -> dict:
    """{name: value} from ``["wrist=0.5", "j6=90deg"]``."""
    fixed = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError("--fix expects name=value, got %r" % item)
        (v,) = parse_values(value, what="--fix %s" % name) if value.strip() else (None,)
        if v is None:
            raise UsageError("--fix %s: no value" % name)
        fixed[name.strip()] = float(v)
    return fixed


def parse_limits(items) -> dict:
    """{name: (lower, upper)} from ``["shoulder=-90deg:90deg", "slide=0:0.2"]``."""
    limits = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        lo_text, colon, hi_text = value.partition(":")
        if not sep or not name.strip() or not colon or not lo_text.strip() or not hi_text.strip():
            raise UsageError("--limit expects name=lower:upper, got %r" % item)
        (lo,) = parse_values(lo_text, what="--limit %s lower" % name)
        (hi,) = parse_values(hi_text, what="--limit %s upper" % name)
        limits[name.strip()] = (float(lo), float(hi))
    return limits


def parse_joints(text):
    if text is None:
        return None
    names = [t for t in re.split(r"[\s,]+", text.strip()) if t]
    if not names:
        raise UsageError("--joints: no joint names in %r" % text)
    return names


def add_robot_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("urdf", help="URDF file of the robot (or the name of a bundled robot, e.g. paper_arm)")
    p.add_argument("--joints", help="active joints, comma-separated, in chain order (default: all on the path to the tip)")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="lock a joint at a value (rad or m; 'deg' suffix allowed); repeatable")
    p.add_argument("--limit", action="append", default=[], metavar="NAME=LO:HI",
                   help="narrower limits for an active joint, inside the URDF's (rad or m; 'deg' suffix "
                        "allowed); repeatable")
    p.add_argument("--tip-link", help="end link of the chain (default: end of the longest serial path)")
    p.add_argument("--package-path", action="append", default=[], metavar="DIR",
                   help="folder holding ROS package folders, for package:// URIs; repeatable")


def load_chain(args):
    from .robot import load_robot

    return load_robot(bundled(args.urdf, "robots"), joints=parse_joints(args.joints), fixed=parse_fixed(args.fix),
                      tip_link=args.tip_link, package_paths=args.package_path, limits=parse_limits(args.limit))


# -- subcommands ------------------------------------------------------------------

def cmd_robot(args, out) -> int:
    chain = load_chain(args)
    print(chain.describe(), file=out)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="cspace-plan", description="Certified C-space planning from a URDF and a scene.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details to stderr")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("robot", help="print the chain: joints, DH table, locked joints, base")
    add_robot_options(p)
    p.set_defaults(func=cmd_robot)

    from . import cli_commands

    cli_commands.register(sub)
    return parser


def main(argv=None) -> int:
    """Run ``cspace-plan`` with ``argv`` (default: sys.argv[1:]); returns the exit code."""
    out, err = sys.stdout, sys.stderr
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except UsageError as exc:
        print("error: %s" % exc, file=err)
        return EXIT_BAD_INPUT
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s", stream=err)
    try:
        return int(args.func(args, out))
    except CSpaceError as exc:
        print("error: %s" % str(exc).replace("\n", " "), file=err)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=err)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
