"""Pictures of the zones arena, headless (Pillow): a PNG of one step, a GIF of a run.

Kept apart from the simulation core::

    from sim.envs.zones.render import animate
    metrics = animate(tree, "run.gif", seed=0)

draws the four zones, home, the hazard (red) and the beacon (a yellow star-like dot with its
visibility range), and every robot as a dot with a tick along its heading. North is up.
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
from .env import ENV_ID
from .geometry import AREAS, SIDE, Disc, Rect
from .motion import BEACON_RANGE
from .world import Frame

BACKGROUND = (250, 250, 246)
WALL = (60, 60, 60)
AREA_COLOURS = {
    "north": (198, 219, 239),
    "south": (222, 203, 228),
    "east": (199, 233, 192),
    "west": (253, 208, 162),
    "home": (217, 217, 217),
    "hazard": (252, 146, 114),
}
LABEL = (90, 90, 90)
ROBOT = (30, 90, 200)
BEACON = (230, 180, 0)
MARGIN = 6


def draw_frame(frame: Frame, *, scale: float = 2.0, caption: str | None = None) -> Image.Image:
    """One picture of a :class:`~.world.Frame` (north up)."""
    size = int(SIDE * scale) + 2 * MARGIN
    img = Image.new("RGB", (size, size + (16 if caption else 0)), BACKGROUND)
    d = ImageDraw.Draw(img)

    def px(x: float, y: float) -> tuple[float, float]:
        return (MARGIN + x * scale, MARGIN + (SIDE - y) * scale)

    def circle(x: float, y: float, r: float) -> tuple[float, float, float, float]:
        (cx, cy), rr = px(x, y), r * scale
        return (cx - rr, cy - rr, cx + rr, cy + rr)

    d.rectangle((*px(0.0, SIDE), *px(SIDE, 0.0)), outline=WALL, width=2)
    for name, area in AREAS.items():
        colour = AREA_COLOURS[name]
        if isinstance(area, Rect):
            d.rectangle((*px(area.x0, area.y1), *px(area.x1, area.y0)), fill=colour)
        else:
            assert isinstance(area, Disc)
            d.ellipse(circle(area.cx, area.cy, area.r), fill=colour)
        lx, ly = px(*area.centre)
        d.text((lx - 3 * len(name), ly - 5), name, fill=LABEL)
    bx, by = frame.beacon
    d.ellipse(circle(bx, by, BEACON_RANGE), outline=BEACON)
    d.ellipse(circle(bx, by, 3.0), fill=BEACON, outline=(0, 0, 0))
    r = frame.robot_radius
    for (x, y), (hx, hy) in zip(frame.robots, frame.headings, strict=True):
        d.ellipse(circle(float(x), float(y), r + 0.5), fill=ROBOT, outline=(0, 0, 0))
        tip = px(float(x + 2.5 * r * hx), float(y + 2.5 * r * hy))
        d.line((*px(float(x), float(y)), *tip), fill=(0, 0, 0), width=1)
    if caption:
        d.text((4, size + 2), caption, fill=(0, 0, 0))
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


def save_png(
    source: Env | Frame | Sequence[Frame], path: str | Path, *, scale: float = 2.0
) -> Path:
    """Write a PNG of the last frame of ``source`` (an env, a frame or frames)."""
    frames = _frames(source)
    if not frames:
        raise ConfigError("nothing to draw")
    out = Path(path)
    draw_frame(frames[-1], scale=scale, caption=f"step {frames[-1].step}").save(out, format="PNG")
    return out


def save_gif(
    source: Env | Sequence[Frame], path: str | Path, *, scale: float = 1.5, fps: int = 20
) -> Path:
    """Write an animated GIF of the recorded frames of ``source`` (an env or frames)."""
    frames = _frames(source)
    if not frames:
        raise ConfigError("nothing to draw: run with record_every=k first")
    images = [draw_frame(f, scale=scale, caption=f"step {f.step}") for f in frames]
    return write_gif(images, path, fps=fps)


def animate(
    tree: TreeLike,
    path: str | Path,
    *,
    env: str = ENV_ID,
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
