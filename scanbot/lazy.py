"""Heavy libraries imported on first use, so that ``import scanbot.commands`` (and commands that
stop early: a bad key, ``scanbot config``) do not pay for open3d or rerun.

``o3d = lazy_module("open3d")`` gives an object whose first attribute access imports open3d
(thread-safe); every later access reads the real module's attribute.

Open3D is imported without its plotly helpers (``import_open3d``): its visualization package
imports plotly and dash for ``draw_plotly`` (0.3-0.5 s of the 0.7-1.0 s import, in the main
process and again in the estimation's worker process), which scanbot never calls. A stand-in
module takes their place and imports the real one on first use.
"""

from __future__ import annotations

import importlib
import sys
import threading
from types import ModuleType

PLOTLY_HELPERS = "open3d.visualization.draw_plotly"


class _DeferredModule(ModuleType):
    """Stands in for a module not imported yet: every public name is a function that imports the
    real module on its first call and calls the real function."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self._lock = threading.Lock()

    def __getattr__(self, attr: str):
        if attr.startswith("_"):
            raise AttributeError(attr)

        def deferred(*args, **kwargs):
            return getattr(self._real(), attr)(*args, **kwargs)

        deferred.__name__ = deferred.__qualname__ = attr
        deferred.deferred_by = self
        return deferred

    def _real(self) -> ModuleType:
        """The real module, imported once. Importing it sets its name on its package (over a
        function the package imported from it under the same name, open3d's ``draw_plotly``),
        so each name the package took from this stand-in is bound to the real one again."""
        with self._lock:
            if sys.modules.get(self.__name__) is not self:
                return importlib.import_module(self.__name__)
            package = sys.modules.get(self.__name__.rpartition(".")[0])
            taken = {
                k: v.__name__
                for k, v in (vars(package) if package else {}).items()
                if getattr(v, "deferred_by", None) is self
            }
            del sys.modules[self.__name__]
            real = importlib.import_module(self.__name__)
            for name, attr in taken.items():
                setattr(package, name, getattr(real, attr))
            return real


def import_open3d() -> ModuleType:
    """open3d, with ``open3d.visualization.draw_plotly`` deferred when open3d is not imported yet."""
    if "open3d" not in sys.modules and PLOTLY_HELPERS not in sys.modules:
        sys.modules[PLOTLY_HELPERS] = _DeferredModule(PLOTLY_HELPERS)
    return importlib.import_module("open3d")


class LazyModule:
    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None
        self._lock = threading.Lock()

    def _load(self) -> ModuleType:
        with self._lock:
            if self._module is None:
                self._module = (
                    import_open3d() if self._name == "open3d" else importlib.import_module(self._name)
                )
        return self._module

    def __getattr__(self, attr: str):
        module = self.__dict__.get("_module") or self._load()
        return getattr(module, attr)

    def __repr__(self) -> str:
        state = "loaded" if self.__dict__.get("_module") is not None else "not loaded yet"
        return f"<lazy module {self._name} ({state})>"


def lazy_module(name: str) -> LazyModule:
    return LazyModule(name)
