"""Subcommands of ``cspace-plan`` beyond ``robot`` (registered into the main parser)."""

from __future__ import annotations


def register(sub) -> None:
    """Add the subcommands to the argparse sub-parsers object ``sub``."""
