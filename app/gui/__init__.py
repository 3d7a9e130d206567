"""The operator GUI (PySide6 + pyqtgraph), started by ``monocap gui``.

Qt-free, and tested without Qt: :mod:`~app.gui.events` (the change emitter),
:mod:`~app.gui.project` (the project model and file, autosaved),
:mod:`~app.gui.posing` (first-frame pose math), :mod:`~app.gui.video` (frames on
demand), :mod:`~app.gui.results` (a saved reconstruction) and
:mod:`~app.gui.pipeline` (the one door to tracking and recon, as jobs).

The Qt side: :mod:`~app.gui.workers` (one generic worker thread for every job),
:mod:`~app.gui.workspace` (the model plus what its files hold; the error route),
:mod:`~app.gui.views` (one view per step) and :mod:`~app.gui.main_window`.
Importing this package imports no Qt.
"""
