"""The ``cspace-plan`` command line: argument parsing and subcommand dispatch.

``main(argv) -> int`` is the whole interface (testable without a subprocess).
Exit codes: 0 success; 1 planning failed or infeasible; 2 bad input, reported
as one ``error: ...`` line on stderr with no traceback (warnings logged by a
command that then fails are dropped: the error line is the whole report); a
standard output whose reader has gone (``cspace-plan info MAP | head -1``) ends
the command quietly with the status of a process killed by SIGPIPE, as Unix tools
do; a standard output closed from the start (``>&-``) drops the messages and the
command runs as with ``>/dev/null``, except that an output ``-`` is a usage error.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import warnings

from ..errors import CSpaceError
from .common import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    HeldWarnings,
    Parser,
    UsageError,
    add_robot_options,
    hold_warnings,
    join_negative_values,
    load_chain,
    parse_values,
    stream_or_null,
)

__all__ = ["build_parser", "main", "parse_values"]  # parse_values: the command line's reading of joint values

log = logging.getLogger(__name__)


# -- subcommands ------------------------------------------------------------------


def cmd_robot(args, out) -> int:
    chain = load_chain(args)
    print(chain.describe(), file=out)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="cspace-plan", description="Certified C-space planning from a URDF and a scene.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details to stderr")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    p = sub.add_parser("robot", help="print the chain: joints, DH table, locked joints, base")
    add_robot_options(p)
    p.set_defaults(func=cmd_robot)

    from . import commands as cli_commands

    cli_commands.register(sub)
    return parser


def _quiet_stdout() -> None:
    """Standard output was closed by its reader: point it at /dev/null, so that nothing more
    fails, not even the interpreter's flush at exit."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # not a real file (a test's capture)
        pass


def _occupy_closed_descriptors() -> None:
    """Open /dev/null on file descriptors 1 and 2 when they are closed, so that no file the
    command opens gets one of them (and the messages of a library that writes to descriptor 1
    land in it)."""
    for fd in (1, 2):
        try:
            os.fstat(fd)
        except OSError:
            try:
                null = os.open(os.devnull, os.O_WRONLY)
                if null != fd:
                    os.dup2(null, fd)
                    os.close(null)
            except OSError:
                pass


def main(argv=None) -> int:
    """Run ``cspace-plan`` with ``argv`` (default: sys.argv[1:]); returns the exit code. A closed
    standard output (or error) drops the messages written to it; an output ``-`` with standard
    output closed is a usage error."""
    _occupy_closed_descriptors()
    out, err = stream_or_null(sys.stdout), stream_or_null(sys.stderr)
    try:
        parser = build_parser()
        args = parser.parse_args(join_negative_values(sys.argv[1:] if argv is None else argv))
    except UsageError as exc:
        print("error: %s" % exc, file=err)
        return EXIT_BAD_INPUT
    root = logging.getLogger()
    handler, old_level = HeldWarnings(err, live=args.verbose), root.level
    root.addHandler(handler)
    root.setLevel(logging.INFO if args.verbose else logging.WARNING)
    hold_warnings(handler)
    failed = True
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            logging.captureWarnings(True)  # numpy's RuntimeWarnings too: held and dropped alike
            try:
                code = int(args.func(args, out))
                out.flush()
                failed = False
                return code
            finally:
                logging.captureWarnings(False)
    except CSpaceError as exc:
        print("error: %s" % str(exc).replace("\n", " "), file=err)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except KeyboardInterrupt:
        print("interrupted", file=err)
        return EXIT_INTERRUPTED
    except OSError as exc:  # a file operation no check foresaw: still one line
        print("error: %s%s" % ("%s: " % exc.filename if exc.filename else "", exc.strerror or exc), file=err)
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 - no traceback for any input; -v shows it
        if args.verbose:
            log.exception("unexpected error")
        print(
            "error: unexpected %s: %s (please report it; -v shows where)"
            % (type(exc).__name__, str(exc).replace("\n", " ")),
            file=err,
        )
        return EXIT_BAD_INPUT
    finally:
        hold_warnings(None)
        root.removeHandler(handler)
        root.setLevel(old_level)
        if not failed:
            handler.print_held()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
