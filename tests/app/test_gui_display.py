"""`monocap gui` says why Qt cannot open a window, and what to do, before Qt aborts."""

import subprocess
import types

import pytest

from app import cli
from app.commands import gui


def _no_libs():
    return []


def test_no_display_is_reported_with_a_virtual_screen_to_use():
    problem = gui.display_problem({}, "linux", _no_libs)
    assert "DISPLAY is not set" in problem and "xvfb-run -a monocap gui" in problem


def test_missing_x11_libraries_are_named_with_their_packages():
    problem = gui.display_problem({"DISPLAY": ":0"}, "linux",
                                  lambda: ["libxcb-icccm.so.4", "libxkbcommon-x11.so.0"])
    assert "libxcb-icccm.so.4, libxkbcommon-x11.so.0" in problem
    assert "sudo apt-get install libxcb-icccm4 libxkbcommon-x11-0" in problem
    assert "Wayland" not in problem       # reached only where Qt found no Wayland session


@pytest.mark.parametrize("environ, platform", [
    ({"DISPLAY": ":0"}, "linux"),                         # X11 with every library
    ({"WAYLAND_DISPLAY": "wayland-0"}, "linux"),          # Qt takes Wayland
    ({"QT_QPA_PLATFORM": "offscreen"}, "linux"),          # the user chose a platform
    ({}, "darwin"), ({}, "win32"),                        # other systems: Qt's own
])
def test_a_window_qt_can_open_is_not_stopped(environ, platform):
    assert gui.display_problem(environ, platform, _no_libs) is None


def test_xcb_chosen_by_hand_is_checked_too():
    problem = gui.display_problem({"QT_QPA_PLATFORM": "xcb", "DISPLAY": ":1"}, "linux",
                                  lambda: ["libxcb-keysyms.so.1"])
    assert "sudo apt-get install libxcb-keysyms1" in problem and "Install it " in problem


@pytest.mark.parametrize("soname, package", [
    ("libxcb-icccm.so.4", "libxcb-icccm4"), ("libxcb-cursor.so.0", "libxcb-cursor0"),
    ("libxkbcommon-x11.so.0", "libxkbcommon-x11-0"), ("libX11-xcb.so.1", "libx11-xcb1"),
    ("libfoo.so.2.1", "libfoo2"), ("weird", "weird"),
])
def test_debian_package_names(soname, package):
    assert gui.debian_package(soname) == package


def test_missing_libraries_are_read_from_ldd(monkeypatch):
    out = ("\tlinux-vdso.so.1 (0x00007ffd)\n"
           "\tlibxcb-icccm.so.4 => not found\n"
           "\tlibxcb.so.1 => /lib/x86_64-linux-gnu/libxcb.so.1 (0x00007f)\n"
           "\tlibxcb-keysyms.so.1 => not found\n")
    calls = []

    def fake_run(cmd, **kwargs):
        calls.append(cmd)
        return types.SimpleNamespace(stdout=out)

    monkeypatch.setattr(gui.subprocess, "run", fake_run)
    monkeypatch.setattr(gui.shutil, "which", lambda name: "/usr/bin/ldd")
    assert gui.missing_xcb_libraries() == ["libxcb-icccm.so.4", "libxcb-keysyms.so.1"]
    assert calls and calls[0][1].endswith("libqxcb.so")
    monkeypatch.setattr(gui.shutil, "which", lambda name: None)        # no ldd: cannot tell
    assert gui.missing_xcb_libraries() == []

    def broken(cmd, **kwargs):
        raise subprocess.TimeoutExpired(cmd, 10)

    monkeypatch.setattr(gui.shutil, "which", lambda name: "/usr/bin/ldd")
    monkeypatch.setattr(gui.subprocess, "run", broken)
    assert gui.missing_xcb_libraries() == []


def test_the_command_exits_2_with_the_message_and_never_starts_qt(monkeypatch, capsys):
    import app.gui.main_window as main_window

    def must_not_run(path):
        raise AssertionError("Qt was started")

    monkeypatch.setattr(main_window, "run_app", must_not_run)
    monkeypatch.setattr(gui.sys, "platform", "linux")
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM"):
        monkeypatch.delenv(name, raising=False)
    assert cli.main(["gui"]) == 2
    assert "monocap gui: error: there is no display" in capsys.readouterr().err
