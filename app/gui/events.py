"""A Qt-free event emitter: the model announces changes, views subscribe.

A view that writes back to the model blocks its own callback while it does, so it
is not told about the change it just made (the napari "block the echo" practice)::

    with model.changed.blocked(self._on_model_changed):
        model.update(pose=new_pose)
"""

from __future__ import annotations

import contextlib
from typing import Any, Callable, Iterator


class Emitter:
    """A list of callbacks called with the arguments of :meth:`emit`, in connection order."""

    def __init__(self) -> None:
        self._callbacks: list[Callable[..., Any]] = []
        self._blocked: list[Callable[..., Any] | None] = []

    def connect(self, callback: Callable[..., Any]) -> None:
        """Call ``callback`` on every :meth:`emit` until it is disconnected."""
        if callback not in self._callbacks:
            self._callbacks.append(callback)

    def disconnect(self, callback: Callable[..., Any]) -> None:
        """Stop calling ``callback``; unknown callbacks are ignored."""
        with contextlib.suppress(ValueError):
            self._callbacks.remove(callback)

    def emit(self, *args: Any) -> None:
        """Call every connected callback that is not blocked."""
        if None in self._blocked:
            return
        for callback in list(self._callbacks):
            if callback not in self._blocked:
                callback(*args)

    @contextlib.contextmanager
    def blocked(self, callback: Callable[..., Any] | None = None) -> Iterator[None]:
        """Within the block, do not call ``callback`` (or any callback if None)."""
        self._blocked.append(callback)
        try:
            yield
        finally:
            self._blocked.remove(callback)
