"""`monocap gui [VIDEO | PROJECT.monocap.json]`: the operator window.

Qt is imported only when this command runs, so the rest of the command line
works on machines without a display or Qt.
"""

from __future__ import annotations

import argparse


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``gui`` subcommand."""
    p = subparsers.add_parser(
        "gui", help="open the operator window (calibrate, track, pose, reconstruct, review, export)",
        description="Open the Monocap operator window on a video or a project file. With no "
                    "argument it reopens the last project. A video's project is kept beside it "
                    "as NAME.monocap.json, with its outputs in NAME.monocap/; every change is "
                    "saved at once.")
    p.add_argument("path", nargs="?", metavar="VIDEO | PROJECT.monocap.json",
                   help="a video to work on, or a project file to reopen")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the GUI until its window closes; return the exit code."""
    from app.gui.main_window import run_app
    return run_app(args.path)
