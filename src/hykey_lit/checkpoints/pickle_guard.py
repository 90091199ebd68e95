"""Read a checkpoint's pickle without running anything it names.

``torch.load(weights_only=True)`` refuses the released HyKey checkpoints: their ``hyper_parameters`` hold a
pickled ``functools.partial`` of a scheduler class from a module that exists only in the reference code. With
``weights_only=False`` the file fails on that missing module, and a file that names ``os.system`` would run it.
This unpickler (torch's own zip reader with a ``find_class`` of ours) hands out the real object only for the
inert globals a weights file needs (tensor rebuilds, storages, ``OrderedDict``), refuses outright any name
that can run code or reach the system, and stands in for everything else with an inert placeholder that
records its name and arguments: the weights load, the unknown objects are described, nothing is executed.
"""

from __future__ import annotations

import _compat_pickle
import pickle
import types
from collections import OrderedDict
from pathlib import Path
from typing import Any

import torch

# The globals whose real object a weights file may get: they only rebuild tensors and containers.
_ALLOWED: dict[tuple[str, str], Any] = {
    ("collections", "OrderedDict"): OrderedDict,
    ("torch._utils", "_rebuild_tensor_v2"): torch._utils._rebuild_tensor_v2,
    ("torch._utils", "_rebuild_parameter"): torch._utils._rebuild_parameter,
    ("torch", "Size"): torch.Size,
    ("torch", "device"): torch.device,
    ("builtins", "set"): set,
    ("builtins", "frozenset"): frozenset,
    ("builtins", "slice"): slice,
    ("builtins", "complex"): complex,
}
_PLAIN_BUILTINS = {t.__name__: t for t in (list, dict, tuple, int, float, str, bytes, bool)}
# Names a checkpoint has no business naming: a stand-in would hide an attack, so the file is refused.
_FORBIDDEN_MODULES = {"os", "posix", "nt", "subprocess", "sys", "shutil", "socket", "importlib", "runpy", "code",
                      "codeop", "ctypes", "pickle", "_pickle", "marshal", "pty", "signal", "webbrowser", "urllib",
                      "http", "multiprocessing", "threading", "asyncio", "io", "tempfile", "operator",
                      "inspect", "types"}
_FORBIDDEN_BUILTINS = {"eval", "exec", "compile", "open", "getattr", "setattr", "delattr", "__import__", "globals",
                       "locals", "vars", "input", "breakpoint", "help", "memoryview", "type", "object", "super"}


class RefusedGlobal(pickle.UnpicklingError):
    """The pickle names something that could run code; ``name`` says what."""

    def __init__(self, name: str) -> None:
        super().__init__(f"it names {name}, which could run code: refused (nothing in the file was executed)")
        self.name = name


class StandIn:
    """An object the pickle named but that is not loaded: ``qualified_name`` and what it was built with."""

    qualified_name = "?"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs, self.state = args, kwargs, None

    def __setstate__(self, state: Any) -> None:
        self.state = state

    def __call__(self, *args: Any, **kwargs: Any) -> StandIn:  # a stand-in "called" by the pickle stays inert
        return _stand_in_class(self.qualified_name + "()")(*args, **kwargs)

    def __repr__(self) -> str:
        parts = [*map(_describe, self.args), *(f"{k}={_describe(v)}" for k, v in self.kwargs.items())]
        if self.state is not None:
            parts.append(f"state={_describe(self.state)}")
        return f"<not loaded: {self.qualified_name}({', '.join(parts)})>"


def _describe(value: Any) -> str:
    if isinstance(value, type) and issubclass(value, StandIn):
        return value.qualified_name
    if isinstance(value, tuple):
        return "(" + ", ".join(map(_describe, value)) + ("," if len(value) == 1 else "") + ")"
    if isinstance(value, list):
        return "[" + ", ".join(map(_describe, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k!r}: {_describe(v)}" for k, v in value.items()) + "}"
    return repr(value)


_STAND_INS: dict[str, type[StandIn]] = {}


def _stand_in_class(qualified_name: str) -> type[StandIn]:
    if qualified_name not in _STAND_INS:
        _STAND_INS[qualified_name] = type("StandIn", (StandIn,), {"qualified_name": qualified_name})
    return _STAND_INS[qualified_name]


def _forbidden(module: str, name: str) -> bool:
    top = module.split(".")[0]
    if module in _FORBIDDEN_MODULES or top in _FORBIDDEN_MODULES:
        return True
    return module == "builtins" and name in _FORBIDDEN_BUILTINS


class GuardedUnpickler(pickle.Unpickler):
    """``find_class`` that never imports: allowed globals, refusals, stand-ins (see the module docstring)."""

    stood_in: list[str]

    def find_class(self, module: str, name: str) -> Any:
        # protocol-2 pickles (torch.save's) spell some modules the Python 2 way (__builtin__ for builtins)
        module, name = _compat_pickle.NAME_MAPPING.get((module, name), (module, name))
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        if (module, name) in _ALLOWED:
            return _ALLOWED[(module, name)]
        if _forbidden(module, name):
            raise RefusedGlobal(f"{module}.{name}")
        if module == "builtins" and name in _PLAIN_BUILTINS:
            return _PLAIN_BUILTINS[name]
        if module == "torch" and isinstance(getattr(torch, name, None), torch.dtype):
            return getattr(torch, name)
        self.stood_in = [*getattr(self, "stood_in", []), f"{module}.{name}"]
        return _stand_in_class(f"{module}.{name}")


def guarded_pickle_module() -> types.ModuleType:
    """A stand-in for the ``pickle`` module that ``torch.load(pickle_module=...)`` accepts."""
    module = types.ModuleType("hykey_lit_guarded_pickle")
    module.Unpickler = GuardedUnpickler  # type: ignore[attr-defined]
    module.load = lambda f, **kw: GuardedUnpickler(f, **kw).load()  # type: ignore[attr-defined]
    module.__name__ = "hykey_lit_guarded_pickle"
    return module


def guarded_load(path: str | Path, map_location: str | torch.device = "cpu") -> Any:
    """``torch.load`` of ``path`` through ``GuardedUnpickler`` (raises ``RefusedGlobal`` for a dangerous name)."""
    return torch.load(path, map_location=map_location, pickle_module=guarded_pickle_module(), weights_only=False)


def contains_stand_ins(value: Any) -> list[str]:
    """Qualified names of the stand-ins inside ``value`` (dicts, lists, tuples walked)."""
    if isinstance(value, StandIn):
        return [value.qualified_name]
    if isinstance(value, dict):
        return [n for v in value.values() for n in contains_stand_ins(v)]
    if isinstance(value, (list, tuple)):
        return [n for v in value for n in contains_stand_ins(v)]
    return []
