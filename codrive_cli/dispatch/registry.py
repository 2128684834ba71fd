"""Dispatch policies by name. Heavy policies (the VLM agent) are imported only when selected."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Callable

_FACTORIES: dict[str, Callable] = {}
_LAZY = {"vlm": "codrive_cli.vlm.dispatcher:make_vlm_dispatcher",
         "insertion": "codrive_cli.pooling.dispatchers:make_insertion", "rtv": "codrive_cli.pooling.dispatchers:make_rtv"}


def register(name: str):
    """Decorator for `factory(scenario, run_dir) -> Dispatcher`."""

    def wrap(factory):
        _FACTORIES[name] = factory
        return factory

    return wrap


def _builtin() -> None:
    import codrive_cli.dispatch.rules  # noqa: F401  (registers the rule and optimal policies)


def known_dispatchers() -> list[str]:
    _builtin()
    return sorted(set(_FACTORIES) | set(_LAZY))


def validate_dispatcher(name: str, options: dict) -> None:
    if name not in known_dispatchers():
        raise ValueError(f"unknown dispatcher {name!r}; known: {', '.join(known_dispatchers())}")
    if options and name != "vlm":
        raise ValueError(f"dispatcher {name!r} takes no options, got {sorted(options)}")


def make_dispatcher(name: str, scenario, run_dir: Path):
    _builtin()
    if name not in _FACTORIES and name in _LAZY:
        module, attr = _LAZY[name].split(":")
        _FACTORIES[name] = getattr(importlib.import_module(module), attr)
    return _FACTORIES[name](scenario, run_dir)
