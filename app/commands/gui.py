"""`monocap gui [VIDEO | PROJECT.monocap.json]`: the operator window.

Qt is imported only when this command runs, so the rest of the command line
works on machines without a display or Qt.

Before Qt starts, :func:`display_problem` checks that it can open a window at all: without a
display, or with a system library missing that Qt's X11 plugin links, Qt aborts the process
with a message that points the wrong way ("Reinstalling the application may fix this
problem"; since Qt 6.5 it names libxcb-cursor0 whichever library is missing).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path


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
    problem = display_problem(os.environ, sys.platform, missing_xcb_libraries)
    if problem:
        print(f"monocap gui: error: {problem}", file=sys.stderr)
        return 2
    from app.gui.main_window import run_app
    return run_app(args.path)


def display_problem(environ, platform: str, missing_libraries) -> str | None:
    """Return why Qt cannot open a window here, with what to do, or None if it can.

    Only Linux is checked, and only where Qt chooses its platform itself (no
    ``QT_QPA_PLATFORM``, or ``xcb``): no ``DISPLAY`` nor ``WAYLAND_DISPLAY`` means no screen;
    X11 alone means Qt's xcb plugin, whose system libraries ``missing_libraries()`` lists
    (sonames, empty when all are there).
    """
    if not platform.startswith("linux"):
        return None
    chosen = environ.get("QT_QPA_PLATFORM", "")
    if chosen and chosen.split(":")[0] != "xcb":
        return None
    if not chosen and environ.get("WAYLAND_DISPLAY"):
        return None
    if not environ.get("DISPLAY"):
        return ("there is no display to open a window on (DISPLAY is not set). Run it in a "
                "desktop session, or on a virtual screen: xvfb-run -a monocap gui ...; the "
                "command line does the same work without one (monocap run VIDEO -o OUT.bvh).")
    missing = missing_libraries()
    if not missing:
        return None
    packages = " ".join(debian_package(name) for name in missing)
    return (f"Qt cannot open a window on X11: its xcb plugin needs {', '.join(missing)}, "
            f"not installed here. Install {'it' if len(missing) == 1 else 'them'} (Debian or "
            f"Ubuntu: sudo apt-get install {packages}); the command line does the same work "
            f"without a window (monocap run VIDEO -o OUT.bvh).")


def debian_package(soname: str) -> str:
    """Return the Debian package that ships a library soname: libxcb-icccm.so.4 ->
    libxcb-icccm4, libxkbcommon-x11.so.0 -> libxkbcommon-x11-0 (Debian's naming rule)."""
    match = re.fullmatch(r"(.+)\.so\.(\d+)(?:\..*)?", soname)
    if not match:
        return soname
    name, version = match.groups()
    name = name.lower()                       # package names are lower case: libx11-xcb1
    return f"{name}-{version}" if name[-1].isdigit() else f"{name}{version}"


def missing_xcb_libraries() -> list[str]:
    """Return the sonames that Qt's xcb platform plugin links and the system lacks ([] if
    none, or if it cannot be told: no plugin found, no ``ldd``)."""
    try:
        import PySide6
    except ImportError:
        return []
    qt = Path(PySide6.__file__).parent / "Qt"
    files = [qt / "plugins" / "platforms" / "libqxcb.so",
             *sorted((qt / "lib").glob("libQt6XcbQpa.so*"))]
    ldd = shutil.which("ldd")
    if ldd is None:
        return []
    missing: list[str] = []
    for path in (f for f in files if f.is_file()):
        try:
            out = subprocess.run([ldd, str(path)], capture_output=True, text=True,
                                 timeout=10).stdout
        except (OSError, subprocess.SubprocessError):
            return []
        for line in out.splitlines():
            name, _, where = line.strip().partition(" => ")
            if where.strip() == "not found" and name not in missing:
                missing.append(name)
    return missing
