"""``minions dataset stats``: what a dataset holds, in numbers and histograms.

Rows per task, style and method; distinct trees and prompts; tree sizes; primitive usage (over
distinct trees); the distribution of each row's score for its task. :func:`plot` draws the tree
size and score histograms as a PNG (matplotlib when installed, else Pillow).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from minions import parse_xml

from .io import read_rows


def _describe(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    ordered = sorted(values)
    n = len(ordered)
    return {
        "min": ordered[0],
        "mean": round(sum(ordered) / n, 4),
        "median": ordered[n // 2] if n % 2 else (ordered[n // 2 - 1] + ordered[n // 2]) / 2,
        "max": ordered[-1],
    }


def _values(rows: list[dict[str, Any]]) -> tuple[list[int], list[float], dict[str, int]]:
    trees: dict[str, int] = {}
    for row in rows:
        xml = row.get("tree")
        if isinstance(xml, str) and xml not in trees:
            try:
                trees[xml] = parse_xml(xml).size
            except Exception:
                trees[xml] = 0
    sizes = [trees[r["tree"]] for r in rows if isinstance(r.get("tree"), str)]
    scores = [float(r["score"]) for r in rows if isinstance(r.get("score"), (int, float))]
    return sizes, scores, trees


def stats(path: str | Path) -> dict[str, Any]:
    """The statistics of one JSONL file (JSON-able)."""
    rows = read_rows(path)
    sizes, scores, trees = _values(rows)
    usage: Counter[str] = Counter()
    for xml in trees:
        try:
            usage.update(leaf.text or "" for leaf in parse_xml(xml).leaves())
        except Exception:
            continue
    success = [float(r["success_rate"]) for r in rows if "success_rate" in r]
    return {
        "file": str(path),
        "rows": len(rows),
        "distinct_trees": len(trees),
        "distinct_prompts": len({r.get("prompt") for r in rows}),
        "per_task": dict(Counter(str(r.get("task")) for r in rows).most_common()),
        "per_style": dict(Counter(str(r.get("style")) for r in rows).most_common()),
        "per_method": dict(Counter(str(r.get("method")) for r in rows).most_common()),
        "tree_nodes": _describe([float(s) for s in sizes]),
        "score": _describe(scores),
        "success_rate": _describe(success),
        "primitive_usage": dict(usage.most_common()),
        "envs": sorted({str(r.get("env")) for r in rows}),
    }


def summary(data: dict[str, Any]) -> str:
    """``stats`` as text."""
    lines = [
        f"{data['file']}: {data['rows']} rows, {data['distinct_trees']} distinct trees, "
        f"{data['distinct_prompts']} distinct prompts, env {', '.join(data['envs'])}"
    ]
    for title in ("per_task", "per_style", "per_method"):
        lines.append(f"{title.replace('_', ' ')}:")
        lines += [f"  {k:36s} {v}" for k, v in data[title].items()]
    for title in ("tree_nodes", "score", "success_rate"):
        d = data[title]
        if d:
            lines.append(
                f"{title.replace('_', ' ')}: min {d['min']:.3g}  mean {d['mean']:.3g}  "
                f"median {d['median']:.3g}  max {d['max']:.3g}"
            )
    lines.append("primitive usage (distinct trees):")
    lines += [f"  {k:36s} {v}" for k, v in data["primitive_usage"].items()]
    return "\n".join(lines)


def plot(path: str | Path, out: str | Path) -> Path:
    """Histograms of tree sizes and scores as a PNG at ``out``."""
    rows = read_rows(path)
    sizes, scores, _ = _values(rows)
    target = Path(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return _plot_pillow(sizes, scores, target)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    axes[0].hist(sizes, bins=range(0, max(sizes, default=1) + 2), color="#4878a8")
    axes[0].set(title="tree size", xlabel="nodes", ylabel="rows")
    axes[1].hist(scores, bins=20, range=(0, 1), color="#58a868")
    axes[1].set(title="score for the row's task", xlabel="score", ylabel="rows")
    fig.suptitle(f"{Path(path).name}: {len(rows)} rows")
    fig.tight_layout()
    fig.savefig(target, dpi=100)
    plt.close(fig)
    return target


def _plot_pillow(sizes: list[int], scores: list[float], target: Path) -> Path:
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (800, 300), "white")
    draw = ImageDraw.Draw(img)
    for x0, title, values, bins, hi in (
        (20, "tree size (nodes)", [float(s) for s in sizes], 20, float(max(sizes, default=1))),
        (420, "score", scores, 20, 1.0),
    ):
        counts = [0] * bins
        for v in values:
            counts[min(bins - 1, int(v / hi * bins)) if hi else 0] += 1
        top = max(counts, default=1) or 1
        draw.text((x0, 5), title, fill="black")
        for i, c in enumerate(counts):
            h = int(240 * c / top)
            draw.rectangle((x0 + i * 18, 280 - h, x0 + i * 18 + 15, 280), fill=(72, 120, 168))
    img.save(target)
    return target
