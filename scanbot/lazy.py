"""Heavy libraries imported on first use, so that ``import scanbot.commands`` (and commands that
stop early: a bad key, ``scanbot config``) do not pay for open3d or rerun.

``o3d = lazy_module("open3d")`` gives an object whose first attribute access imports open3d
(thread-safe); every later access reads the real module's attribute.
"""

from __future__ import annotations

import importlib
import threading
from types import ModuleType


class LazyModule:
    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None
        self._lock = threading.Lock()

    def _load(self) -> ModuleType:
        with self._lock:
            if self._module is None:
                self._module = importlib.import_module(self._name)
        return self._module

    def __getattr__(self, attr: str):
        module = self.__dict__.get("_module") or self._load()
        return getattr(module, attr)

    def __repr__(self) -> str:
        state = "loaded" if self.__dict__.get("_module") is not None else "not loaded yet"
        return f"<lazy module {self._name} ({state})>"


def lazy_module(name: str) -> LazyModule:
    return LazyModule(name)
