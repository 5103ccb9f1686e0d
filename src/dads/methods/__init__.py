"""The methods of the paper's comparisons, one module each, behind one interface
(``dads.method.Method``): ``dads`` (the paper's method), ``diayn`` (DIAYN's skill discriminator),
``hierarchical`` (a meta-controller over a run's frozen skills), ``gcrl`` (goal-conditioned SAC)
and ``mbrl`` (PETS-style model-based RL). ``METHODS`` below is the only list of them;
``register_builtins`` imports and registers them (``dads.method.register``), which the registry
does on first use. Importing this package imports none of them: ``dads.methods.configs`` (their
config fields, no JAX) is read by the command line before anything heavy is imported.
Adding a method is one module and one line here (docs/architecture.md, "Adding a method")."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from dads.method import register

if TYPE_CHECKING:
    from dads.method import Method

BUILTIN_MODULES = ("dads", "diayn", "hierarchical", "gcrl", "mbrl")
"""The built-in methods' modules, in registration order (each defines ``METHOD``)."""


_LOADED: list[tuple[Method, ...]] = []


def register_builtins() -> tuple[Method, ...]:
    """Import the built-in method modules and register their ``METHOD``s (once); returns them."""
    if not _LOADED:
        _LOADED.append(tuple(importlib.import_module(f"dads.methods.{m}").METHOD for m in BUILTIN_MODULES))
        for method in _LOADED[0]:
            register(method)
    return _LOADED[0]


def __getattr__(name: str):
    if name == "METHODS":  # the built-in methods (imported, with JAX, on first use)
        return register_builtins()
    raise AttributeError(f"module 'dads.methods' has no attribute {name!r}")
