"""What the ``cspace-plan`` parser (:mod:`cspace_planner.cli.main`) and its subcommands
(:mod:`cspace_planner.cli.commands`) share: exit codes, the command line's errors, the
parsing of joint values and numbers, the robot options, and the warnings held back
until a command ends."""

from __future__ import annotations

import argparse
import logging
import math
import re
import signal

import numpy as np

from ..errors import CSpaceError
from ..io.bundled import resolve as bundled
from ..io.pathfile import MAX_PATH_VALUE

log = logging.getLogger(__name__)

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_BROKEN_PIPE = 128 + getattr(signal, "SIGPIPE", 13)  # what a shell reports for a tool SIGPIPE ended
EXIT_INTERRUPTED = 128 + signal.SIGINT  # Ctrl-C: what a shell reports for a tool SIGINT ended

# |value| of a joint value on the command line (parse_values), rad or m. --start, --goal and --q
# are a path's configurations: a continuous joint may stand many turns out, so they take a path's
# bound (io.pathfile.MAX_PATH_VALUE, 1e6 rad, as far as the planner and the exact checker go).
# The model's MAX_JOINT_VALUE (model.geometry, 1e3) bounds locked values and limits: load_robot
# refuses a --fix or --limit value beyond it, naming the joint. A bounded joint's values are held
# to its limits.
MAX_COMMAND_LINE_VALUE = MAX_PATH_VALUE


class UsageError(CSpaceError):
    """Bad command-line input that argparse itself does not catch."""


class OutputError(CSpaceError):
    """An output file that cannot be written (a full disk, a vanished folder)."""


class Parser(argparse.ArgumentParser):
    """argparse with its errors as UsageError (one line, exit 2, like every other bad input)."""

    def error(self, message):
        raise UsageError("%s: %s" % (self.prog, message))


# ASCII digits only: float() also takes other scripts' digits ("\u0661" is 1) and "1_000"
_NUMBER = re.compile(r"^([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)(deg)?$", re.ASCII)
_INTEGER = re.compile(r"^[-+]?\d+$", re.ASCII)


def parse_values(text: str, *, what: str = "joint values") -> np.ndarray:
    """(n,) float from ``"0 45deg 0.1"`` or ``"0,0.5,1"``: radians or metres, ``deg`` suffix allowed.
    UsageError (naming ``what``) for a token that is not a number, or not finite (``1e400``),
    or beyond ±MAX_COMMAND_LINE_VALUE."""
    tokens = [t for t in re.split(r"[\s,]+", text.strip()) if t]
    if not tokens:
        raise UsageError("%s: no values in %r" % (what, text))
    out = []
    for tok in tokens:
        m = _NUMBER.match(tok)
        if not m:
            raise UsageError("%s: %r is not a number (use radians or metres, or a 'deg' suffix)" % (what, tok))
        v = float(m.group(1))
        v = math.radians(v) if m.group(2) else v
        if not math.isfinite(v) or abs(v) > MAX_COMMAND_LINE_VALUE:
            raise UsageError(
                "%s: %r is not a joint value (finite, at most %g in magnitude)" % (what, tok, MAX_COMMAND_LINE_VALUE)
            )
        out.append(v)
    return np.array(out)


def number_type(what: str, *, minimum=None, positive=False, maximum=None, integer=False):
    """An argparse ``type=`` for a finite number (``integer``: a whole one) with bounds;
    argparse turns its refusal into a usage error naming the option."""

    def convert(text):
        kind = "an integer" if integer else "a finite number"
        fmt = "%d" if integer else "%g"
        bounds = ["> 0"] if positive else []
        bounds += [">= " + fmt % minimum] if minimum is not None else []
        bounds += ["<= " + fmt % maximum] if maximum is not None else []
        value = None
        if isinstance(text, str):
            m = (_INTEGER if integer else _NUMBER).match(text.strip())
            if m and (integer or not m.group(2)) and len(text) <= 400:  # int() refuses 4300+ digits
                value = int(m.group(0)) if integer else float(m.group(1))
        if (
            value is None
            or not math.isfinite(value)
            or (positive and not value > 0)
            or (minimum is not None and value < minimum)
            or (maximum is not None and value > maximum)
        ):
            raise argparse.ArgumentTypeError("expected %s %s, got %r" % (kind, " and ".join(bounds), text))
        return value

    convert.__name__ = what  # argparse names the type in its messages
    return convert


# options whose value may start with "-" (a negative joint value or number): "--start -0.5,0.8" is
# joined into "--start=-0.5,0.8" before argparse, which would take "-0.5,0.8" for an option
VALUE_OPTIONS = frozenset(
    (
        "--start",
        "--goal",
        "--q",
        "--fix",
        "--limit",
        "--margin",
        "--time-limit",
        "--seed",
        "--repeats",
        "--seeds",
        "--bin-budget",
        "--resolution",
    )
)
_NEGATIVE = re.compile(r"^-(?:\d|\.\d)")


def join_negative_values(argv) -> list:
    """``argv`` with every ``OPTION VALUE`` pair whose value looks like a negative number
    written as ``OPTION=VALUE`` (OPTION one of VALUE_OPTIONS, or an unambiguous prefix of one)."""
    out, args = [], list(argv)
    i = 0
    while i < len(args):
        a = args[i]
        if a == "--":
            out.extend(args[i:])
            break
        full = [o for o in VALUE_OPTIONS if o == a] or [
            o for o in VALUE_OPTIONS if a.startswith("--") and len(a) > 2 and o.startswith(a)
        ]
        if len(full) == 1 and i + 1 < len(args) and _NEGATIVE.match(args[i + 1]):
            out.append("%s=%s" % (a, args[i + 1]))
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def parse_value(text: str, *, what: str) -> float:
    """One joint value from ``text`` (as parse_values reads it); UsageError for none or several."""
    values = parse_values(text, what=what)
    if len(values) != 1:
        raise UsageError("%s: expected one value, got %d in %r" % (what, len(values), text))
    return float(values[0])


def parse_fixed(items) -> dict:
    """{name: value} from ``["wrist=0.5", "j6=90deg"]``."""
    fixed = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise UsageError("--fix expects name=value, got %r" % item)
        if not value.strip():
            raise UsageError("--fix %s: no value" % name)
        fixed[name.strip()] = parse_value(value, what="--fix %s" % name)
    return fixed


def parse_limits(items) -> dict:
    """{name: (lower, upper)} from ``["shoulder=-90deg:90deg", "slide=0:0.2"]``."""
    limits = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        lo_text, colon, hi_text = value.partition(":")
        if not sep or not name.strip() or not colon or not lo_text.strip() or not hi_text.strip():
            raise UsageError("--limit expects name=lower:upper, got %r" % item)
        limits[name.strip()] = (
            parse_value(lo_text, what="--limit %s lower" % name),
            parse_value(hi_text, what="--limit %s upper" % name),
        )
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
    p.add_argument(
        "--joints", help="active joints, comma-separated, in chain order (default: all on the path to the tip)"
    )
    p.add_argument(
        "--fix",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="lock a joint at a value (rad or m; 'deg' suffix allowed); repeatable",
    )
    p.add_argument(
        "--limit",
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        help="narrower limits for an active joint, inside the URDF's (rad or m; 'deg' suffix allowed); repeatable",
    )
    p.add_argument("--tip-link", help="end link of the chain (default: end of the longest serial path)")
    p.add_argument(
        "--package-path",
        action="append",
        default=[],
        metavar="DIR",
        help="folder holding ROS package folders, for package:// URIs; repeatable",
    )


def load_chain(args, *, fixed=None, limits=None):
    """The chain of the robot options; ``fixed`` ({joint: value}) replaces ``--fix`` and
    ``limits`` ({joint: (lo, hi)}) replaces ``--limit``."""
    from ..io.robot import load_robot

    return load_robot(
        bundled(args.urdf, "robots"),
        joints=parse_joints(args.joints),
        fixed=parse_fixed(args.fix) if fixed is None else fixed,
        tip_link=args.tip_link,
        package_paths=args.package_path,
        limits=parse_limits(args.limit) if limits is None else limits,
    )


class HeldWarnings(logging.Handler):
    """Log records on stderr: held back until the command ends (then printed, or dropped when
    it fails with an error line), or, with ``live``, at once (``-v``)."""

    def __init__(self, stream, live: bool):
        super().__init__()
        self.stream, self.live, self.held = stream, live, []
        self.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))

    def emit(self, record):
        if self.live:
            self._write(record)
        else:
            self.held.append(record)

    def print_held(self) -> None:
        """Print the held records now (and any later ones at once). (Not ``release``: that is
        logging.Handler's lock.)"""
        held, self.held, self.live = self.held, [], True
        for record in held:
            self._write(record)

    def _write(self, record):
        try:
            self.stream.write(self.format(record) + "\n")
            self.stream.flush()
        except (OSError, ValueError):
            pass


_handler = None  # the running command's HeldWarnings (hold_warnings, release_warnings)


def release_warnings() -> None:
    """Print the warnings held so far (before a command starts to wait, e.g. a live view)."""
    if _handler is not None:
        _handler.print_held()


def hold_warnings(handler: HeldWarnings | None) -> None:
    """Make ``handler`` the running command's (None: no command runs)."""
    global _handler
    _handler = handler


class NullStream:
    """A text stream that drops what is written: standard output or error when it is closed."""

    closed = False

    def write(self, text):
        return len(text)

    def flush(self):
        pass

    def isatty(self):
        return False


def stream_or_null(stream):
    """``stream``, or a NullStream when it is None (``sys.stdout`` of a process started with
    standard output closed, ``cspace-plan ... >&-``)."""
    return NullStream() if stream is None else stream
