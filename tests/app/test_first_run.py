"""The note shown while numba compiles the kernels on the first run (app.first_run)."""

from pathlib import Path

import pytest

from app import cli, first_run


def _package_tree(root: Path, cached: set[str]) -> Path:
    for module in first_run.KERNEL_MODULES:
        path = root / module
        (path.parent / "__pycache__").mkdir(parents=True, exist_ok=True)
        path.write_text("")
        if module in cached:
            (path.parent / "__pycache__" / f"{path.stem}.kernel-12.py311.nbi").write_text("")
    return root


def test_note_until_every_package_has_its_kernels_cached(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    modules = set(first_run.KERNEL_MODULES)
    assert first_run.first_run_note(_package_tree(tmp_path / "a", set())) == first_run.NOTE
    one = {first_run.KERNEL_MODULES[0]}
    assert first_run.first_run_note(_package_tree(tmp_path / "b", one)) == first_run.NOTE
    assert first_run.first_run_note(_package_tree(tmp_path / "c", modules)) is None
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))      # cached where we cannot look
    assert first_run.first_run_note(_package_tree(tmp_path / "d", set())) is None


def test_the_installed_packages_are_found():
    root = Path(first_run.__file__).resolve().parents[1]
    assert all((root / module).is_file() for module in first_run.KERNEL_MODULES)


@pytest.mark.parametrize("command, extra, shown", [
    ("track", [], True), ("synth", ["--truth-out", "/nonexistent/truth.json"], False)])
def test_commands_that_compile_say_so_first(command, extra, shown, monkeypatch, capsys):
    monkeypatch.setattr(cli, "first_run_note", lambda: "NOTE")
    code = cli.main([command, "/nonexistent/input", "-o", "/nonexistent/out", *extra])
    assert code == 2                       # the missing input is still reported
    err = capsys.readouterr().err
    assert (f"monocap {command}: NOTE" in err) == shown
