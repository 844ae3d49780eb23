"""Alias of :mod:`sim.render`, kept for ``sim.render.animate`` (README, CLI docs).

Pictures of the foraging arena belong to its environment and live there; this loads Pillow.
"""

from __future__ import annotations

from .envs.foraging.render import animate as animate
from .envs.foraging.render import draw_frame as draw_frame
from .envs.foraging.render import save_gif as save_gif
from .envs.foraging.render import save_png as save_png

__all__ = ["animate", "draw_frame", "save_gif", "save_png"]
