"""Pictures of a simulation, whatever its environment: :func:`animate` draws ``env`` with that
environment's own pictures module (:func:`renderer`: ``<its package>.render``, e.g.
:mod:`sim.envs.foraging.render`, :mod:`sim.envs.zones.render`). ``draw_frame``, ``save_gif`` and
``save_png`` are the foraging arena's (kept for ``sim.render.animate`` in the README and the CLI
docs). This loads Pillow.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import Any

from minions.core.errors import ConfigError

from .env import TreeLike, registry
from .envs.foraging.render import draw_frame as draw_frame
from .envs.foraging.render import save_gif as save_gif
from .envs.foraging.render import save_png as save_png


def renderer(env: str = "Foraging-v1") -> ModuleType:
    """The pictures module of ``env``: the ``render`` module beside its environment class,
    with ``animate(tree, path, *, env, seed, frames, executor, **params)``."""
    own = importlib.import_module(registry[env].env_class().__module__)
    if callable(getattr(own, "animate", None)):  # a user's file may draw its world itself
        return own
    package = own.__name__.rpartition(".")[0]
    if not package:
        raise ConfigError(f"{env} has no pictures (its module {own.__name__} has no animate)")
    try:
        module = importlib.import_module(f"{package}.render")
    except ModuleNotFoundError:
        raise ConfigError(f"{env} has no pictures (no module {package}.render)") from None
    if not callable(getattr(module, "animate", None)):
        raise ConfigError(f"{package}.render has no animate(tree, path, ...)")
    return module


def animate(tree: TreeLike, path: str | Path, *, env: str = "Foraging-v1", **kw: Any) -> Any:
    """Simulate ``tree`` in ``env`` and write a GIF (``.gif``) or the last step (``.png``);
    returns the metrics (see the environment's ``render.animate``)."""
    return renderer(env).animate(tree, path, env=env, **kw)


__all__ = ["animate", "draw_frame", "renderer", "save_gif", "save_png"]
