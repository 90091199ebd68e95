"""The closed registry of networks a checkpoint, a sweep or a saved config may name.

A file is data: a checkpoint's ``hyper_parameters.network_spec.class_path`` is looked up here and nowhere else,
so a string in a file never reaches an import or a call. The networks of ``hykey_lit.models`` are registered
where they are defined; a user's own network is registered in the user's code, on purpose:

- ``@register_network("mynet")`` on the class, in a module the user imports before loading its checkpoints;
- or an entry point of the installed package, group ``hykey_lit.networks``
  (``mynet = "mypkg.nets:MyNet"``): code the user installed, loaded only when a file names ``mynet``
  or the class's own dotted path.

Spellings accepted for a registered class: its name, its defining path (``module.QualName``, what
``network_spec`` writes) and the public paths given at registration (``hykey_lit.HyKeyNet``).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from importlib.metadata import entry_points
from types import MappingProxyType
from typing import TypeVar

import torch
from torch import nn

from ..errors import Refusal

ENTRY_POINT_GROUP = "hykey_lit.networks"
N = TypeVar("N", bound=type[nn.Module])

_BY_NAME: dict[str, type[nn.Module]] = {}
_BY_PATH: dict[str, str] = {}  # every accepted spelling -> registered name
NETWORKS = MappingProxyType(_BY_NAME)  # short name -> class, read-only and live


class UnregisteredNetwork(ValueError, Refusal):
    """A file named a class that is not a registered network; nothing was imported or run."""


def class_path(cls: type) -> str:
    """The defining dotted path of a class, ``module.QualName``."""
    return f"{cls.__module__}.{cls.__qualname__}"


def register_network(name: str, *public_paths: str) -> Callable[[N], N]:
    """Class decorator: make ``cls`` a network that checkpoints, sweeps and configs may name.

    ``name`` is the short name (``hykey``); ``public_paths`` further dotted spellings that resolve to it."""

    def register(cls: N) -> N:
        if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
            raise TypeError(f"register_network({name!r}): {cls!r} is not an nn.Module class")
        held = _BY_NAME.get(name)
        if held is not None and held is not cls:
            raise ValueError(f"register_network({name!r}): the name is taken by {class_path(held)}")
        _BY_NAME[name] = cls
        for spelling in (name, class_path(cls), *public_paths):
            _BY_PATH[spelling] = name
        return cls

    return register


def registered_networks() -> dict[str, type[nn.Module]]:
    """Short name -> class, of every registered network (entry points not yet loaded are not listed)."""
    return dict(_BY_NAME)


def _from_entry_point(spelling: str) -> str | None:
    """Load the one installed entry point whose name or target is ``spelling`` (``pkg.mod.Class`` or
    ``pkg.mod:Class``); its class registers under the entry point's name."""
    wanted = spelling.replace(":", ".")
    for point in entry_points(group=ENTRY_POINT_GROUP):
        if point.name == spelling or point.value.replace(":", ".") == wanted:
            cls = point.load()
            register_network(point.name)(cls)
            return point.name
    return None


REFUSED = "refused, nothing in the file was imported or run"


def network_class(spelling: object, where: str, refused: str = REFUSED) -> type[nn.Module]:
    """The registered class that ``spelling`` (a class path or a short name read from ``where``) names.

    Raises ``UnregisteredNetwork`` naming ``where`` and the refused name for anything else, before anything
    is imported or called."""
    if not isinstance(spelling, str):
        raise UnregisteredNetwork(f"{where}: a network class path must be a string, got a "
                                  f"{type(spelling).__name__}: {refused}")
    name = _BY_PATH.get(spelling) or _from_entry_point(spelling)
    if name is None:
        known = ", ".join(sorted(_BY_NAME))
        raise UnregisteredNetwork(
            f"{where}: {spelling[:120]!r} is not a registered network ({known}): {refused} (a network of your "
            "own: hykey_lit.register_network)")
    return _BY_NAME[name]


def build_registered(spec: object, where: str, weights: dict[str, torch.Tensor] | None = None) -> nn.Module:
    """The network of a ``{"class_path": ..., "init_args": {...}}`` mapping read from ``where``: a registered
    class, built with keyword arguments it declares.

    With ``weights`` (the file's), the network is first built on the meta device and its shapes compared with
    them: arguments that would allocate more than the file holds (a width of 10^9) are refused before any
    memory is taken."""
    if not isinstance(spec, dict):
        raise UnregisteredNetwork(f"{where}: a mapping with class_path and init_args was expected, got a "
                                  f"{type(spec).__name__}")
    cls = network_class(spec.get("class_path"), f"{where}.class_path")
    args = spec.get("init_args")
    args = {} if args is None else args
    if not isinstance(args, dict) or not all(isinstance(k, str) for k in args):
        raise UnregisteredNetwork(f"{where}.init_args: a mapping of argument names was expected, got "
                                  f"{type(args).__name__}")
    accepted = inspect.signature(cls.__init__).parameters
    unknown = sorted(set(args) - set(accepted))
    if unknown and not any(p.kind is p.VAR_KEYWORD for p in accepted.values()):
        raise UnregisteredNetwork(f"{where}.init_args: {unknown} are not arguments of {class_path(cls)}")
    if weights is not None:
        shapes = {k: tuple(v.shape) for k, v in _construct(cls, args, where, "meta").state_dict().items()}
        misfit = next((k for k, s in shapes.items() if k in weights and tuple(weights[k].shape) != s), None)
        missing = sorted(set(shapes) - set(weights))
        if misfit is not None or missing:
            first = (f"{misfit} is {tuple(weights[misfit].shape)} in the file, {shapes[misfit]} by init_args"
                     if misfit is not None else f"no weight {missing[0]}")
            raise UnregisteredNetwork(f"{where}: its weights do not fit the network it names (init_args; "
                                      f"first: {first})")
    return _construct(cls, args, where, "cpu")


def _construct(cls: type[nn.Module], args: dict[str, object], where: str, device: str) -> nn.Module:
    try:
        with torch.device(device):
            return cls(**args)
    except Exception as err:  # a registered class's own check of values read from a file
        message = " ".join(str(err).split())[:200]
        raise UnregisteredNetwork(f"{where}.init_args: {class_path(cls)} refuses them "
                                  f"({type(err).__name__}: {message})") from None
