"""Pictures of the foraging arena, headless (Pillow): a PNG of one step, a GIF of a run.

Kept apart from the simulation core (as pymunk keeps ``pygame_util`` apart from ``Space``). The
one call ``minions run`` and the CLI use::

    metrics = sim.render.animate(tree, "run.gif", seed=0, steps=500)

draws the areas (storage, construction, source with its light, waste), parts by type (good
green, scrap brown; placed parts with a dark outline), and robots coloured by what they carry.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from PIL import Image, ImageDraw

from minions.core.errors import ConfigError

from ... import pictures
from ...env import Env, TreeLike
from ...pictures import write_gif
from .geometry import AREAS, INTERIOR, LIGHT, WALLS
from .parts import CARRIED, PLACED
from .world import Frame

BACKGROUND = (245, 245, 240)
WALL = (60, 60, 60)
FLOOR = (255, 255, 255)
AREA_COLOURS = {
    "storage": (198, 219, 239),
    "construction": (222, 203, 228),
    "source": (255, 237, 160),
    "waste": (217, 217, 217),
}
PART_COLOURS = ((46, 160, 67), (140, 86, 45))
LABEL = (90, 90, 90)
ROBOT = (30, 90, 200)
ROBOT_CARRY = ((20, 140, 60), (150, 80, 30))
CROP = (40, 130, 460, 370)
"""The part of the 500×500 window worth drawing (the arena and its walls)."""


def draw_frame(
    frame: Frame, *, scale: float = 2.0, caption: str | None = None, labels: bool = True
) -> Image.Image:
    """One picture of a :class:`~.world.Frame`, with the areas named when ``labels``."""
    x0, y0, x1, y1 = CROP
    w, h = int((x1 - x0) * scale), int((y1 - y0) * scale)
    img = Image.new("RGB", (w, h + (18 if caption else 0)), BACKGROUND)
    d = ImageDraw.Draw(img)

    def box(r: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        return ((r[0] - x0) * scale, (r[1] - y0) * scale, (r[2] - x0) * scale, (r[3] - y0) * scale)

    def dot(x: float, y: float, r: float) -> tuple[float, float, float, float]:
        return box((x - r, y - r, x + r, y + r))

    d.rectangle(box((WALLS.x0, WALLS.y0, WALLS.x1, WALLS.y1)), fill=WALL)
    d.rectangle(box((INTERIOR.x0, INTERIOR.y0, INTERIOR.x1, INTERIOR.y1)), fill=FLOOR)
    for name, colour in AREA_COLOURS.items():
        a = AREAS[name]
        d.rectangle(
            box(
                (
                    max(a.x0, INTERIOR.x0),
                    max(a.y0, INTERIOR.y0),
                    min(a.x1, INTERIOR.x1),
                    min(a.y1, INTERIOR.y1),
                )
            ),
            fill=colour,
        )
        if labels:
            lx, ly = box((max(a.x0, INTERIOR.x0), max(a.y0, INTERIOR.y0), 0, 0))[:2]
            d.text((lx + 3, ly + 2), name, fill=LABEL)
    d.ellipse(dot(LIGHT[0], LIGHT[1], 5), fill=(255, 200, 0), outline=(200, 140, 0))
    for (x, y), kind, state in zip(frame.parts, frame.part_types, frame.part_states, strict=True):
        if state == CARRIED:
            continue
        outline = (0, 0, 0) if state == PLACED else None
        d.rectangle(dot(float(x), float(y), 2.5), fill=PART_COLOURS[int(kind)], outline=outline)
    r = frame.robot_radius
    for (x, y), held in zip(frame.robots, frame.holding, strict=True):
        fill = ROBOT if held < 0 else ROBOT_CARRY[int(held)]
        d.ellipse(dot(float(x), float(y), r + 0.5), fill=fill, outline=(0, 0, 0))
        if held >= 0:
            d.rectangle(dot(float(x), float(y), 1.2), fill=PART_COLOURS[int(held)])
    if caption:
        d.text((4, h + 3), caption, fill=(0, 0, 0))
    return img


def _frames(source: Env | Frame | Sequence[Frame]) -> list[Frame]:
    if isinstance(source, Frame):
        return [source]
    if isinstance(source, Env):
        if source.frames:
            return list(source.frames)
        frame = source.frame()
        if frame is None:
            raise ConfigError(f"{type(source).__name__} has no frames to draw")
        return [frame]
    return list(source)


def _caption(frame: Frame) -> str:
    placed = int((frame.part_states == PLACED).sum())
    carried = int((frame.holding >= 0).sum())
    return (
        f"step {frame.step}   carrying {carried}   placed {placed}   "
        "(green: good part, brown: scrap, blue: robot; outlined parts are placed)"
    )


def save_png(
    source: Env | Frame | Sequence[Frame], path: str | Path, *, scale: float = 2.0
) -> Path:
    """Write a PNG of the last frame of ``source`` (an env, a frame or frames)."""
    frames = _frames(source)
    if not frames:
        raise ConfigError("nothing to draw")
    out = Path(path)
    draw_frame(frames[-1], scale=scale, caption=_caption(frames[-1])).save(out, format="PNG")
    return out


def save_gif(
    source: Env | Sequence[Frame], path: str | Path, *, scale: float = 1.5, fps: int = 20
) -> Path:
    """Write an animated GIF of the recorded frames of ``source`` (an env or frames)."""
    frames = _frames(source)
    if not frames:
        raise ConfigError("nothing to draw: run with record_every=k first")
    images = [draw_frame(f, scale=scale, caption=_caption(f)) for f in frames]
    return write_gif(images, path, fps=fps)


def animate(
    tree: TreeLike,
    path: str | Path,
    *,
    env: str = "Foraging-v1",
    seed: int = 0,
    frames: int = 100,
    executor: str = "auto",
    **params: Any,
) -> dict[str, Any]:
    """Simulate ``tree`` and write a picture; returns the metrics.

    ``path`` ending in ``.gif`` gives an animation of about ``frames`` frames; ``.png`` the
    last step. ``params`` are the environment's (``steps``, ``agents``, ...).
    """
    return pictures.animate(
        tree,
        path,
        env=env,
        save_gif=save_gif,
        save_png=save_png,
        seed=seed,
        frames=frames,
        executor=executor,
        **params,
    )
