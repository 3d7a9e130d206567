"""The operator GUI (PySide6 + pyqtgraph).

Layers inside this package: :mod:`app.gui.events`, :mod:`app.gui.project`,
:mod:`app.gui.posing`, :mod:`app.gui.video` and :mod:`app.gui.pipeline` are Qt-free
(the model runs and is tested without Qt); :mod:`app.gui.workers`, :mod:`app.gui.views`
and :mod:`app.gui.main_window` are the Qt side. Importing this package imports no Qt.
"""
