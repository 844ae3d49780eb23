"""Pictures: a PNG of a step and a GIF of a run, headless."""

from __future__ import annotations

from pathlib import Path

import pytest
from PIL import Image

from minions.core.errors import ConfigError
from sim import make
from sim.envs.foraging.render import animate, draw_frame, save_gif, save_png
from sim.envs.foraging.trees import MAINTAIN


def test_png_and_gif(tmp_path: Path) -> None:
    env = make("Foraging-v1", steps=120)
    m = env.run(MAINTAIN, record_every=30)
    assert len(env.frames) == 5 and m["steps"] == 120
    png = save_png(env, tmp_path / "a.png")
    gif = save_gif(env.frames, tmp_path / "a.gif")
    with Image.open(png) as img:
        assert img.format == "PNG" and img.size[0] > 500
    with Image.open(gif) as img:
        assert img.format == "GIF" and img.n_frames == 5
    assert draw_frame(env.frames[0], scale=1.0).size[0] == 420


def test_animate(tmp_path: Path) -> None:
    m = animate(MAINTAIN, tmp_path / "run.gif", steps=100, frames=10, seed=2)
    assert m == make("Foraging-v1", steps=100, seed=2).run(MAINTAIN)
    with Image.open(tmp_path / "run.gif") as img:
        assert img.n_frames == 11
    animate(MAINTAIN, tmp_path / "last.png", steps=50)
    assert (tmp_path / "last.png").stat().st_size > 1000
    with pytest.raises(ConfigError, match=r"\.gif or \.png"):
        animate(MAINTAIN, tmp_path / "x.jpg")
