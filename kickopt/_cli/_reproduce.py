"""``kickopt reproduce``: a seed paper's claims against its own equations and against aero."""

from __future__ import annotations

import argparse

from ._args import json_text


def register(sub) -> None:
    """Add ``reproduce`` to the ``kickopt`` sub-command parsers."""
    r = sub.add_parser("reproduce", help="audit a seed paper's claims",
                       description="Side-by-side tables of a seed paper's claims.")
    r.add_argument("paper", choices=("corner-2019", "futsal-penalty"),
                   help="corner-2019: seed 000's banana-kick corner; futsal-penalty: seed 001")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """``kickopt reproduce``."""
    from .._reproduce import corner_2019, futsal_penalty, render

    table = corner_2019() if args.paper == "corner-2019" else futsal_penalty()
    print(json_text(table) if args.json else render(table))
    return 0
