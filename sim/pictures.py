"""What every environment's pictures module shares (Pillow): an animated GIF from frames, and
``animate`` (simulate a tree with frames recorded, then write a GIF or the last step as a PNG).
An environment's ``render`` module draws its own frames and calls these."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from PIL import Image

from minions.core.errors import ConfigError

from .env import Env, TreeLike, make


def write_gif(images: Sequence[Image.Image], path: str | Path, *, fps: int = 20) -> Path:
    """Write ``images`` as a looping GIF (64-colour adaptive palette) at ``fps`` frames/s."""
    frames = [im.convert("P", palette=Image.Palette.ADAPTIVE, colors=64) for im in images]
    out = Path(path)
    frames[0].save(
        out,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=max(1, int(1000 / fps)),
        loop=0,
        optimize=False,
    )
    return out


def animate(
    tree: TreeLike,
    path: str | Path,
    *,
    env: str,
    save_gif: Callable[[Env, Path], Any],
    save_png: Callable[[Env, Path], Any],
    seed: int = 0,
    frames: int = 100,
    executor: str = "auto",
    **params: Any,
) -> dict[str, Any]:
    """Simulate ``tree`` in ``env`` and write a picture; returns the metrics.

    ``path`` ending in ``.gif`` gives an animation of about ``frames`` frames (``save_gif``);
    ``.png`` the last step (``save_png``). ``params`` are the environment's (``steps``, ...).
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in (".gif", ".png"):
        raise ConfigError(f"render path must end in .gif or .png, got {target.name!r}")
    instance = make(env, seed=seed, **params)
    instance.reset(seed=seed)
    every = max(1, instance.steps // max(1, frames)) if suffix == ".gif" else 0
    metrics = instance.run(tree, record_every=every, executor=executor)  # type: ignore[arg-type]
    (save_gif if suffix == ".gif" else save_png)(instance, target)
    return metrics
