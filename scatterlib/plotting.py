"""Shared matplotlib plumbing: a headless pyplot and one way to save a figure."""

from __future__ import annotations


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, stem: str, close: bool = True) -> list[str]:
    """Write ``fig`` as ``stem.png`` and ``stem.pdf`` (130 dpi, tight bounding box)."""
    paths = []
    for ext in ("png", "pdf"):
        path = f"{stem}.{ext}"
        fig.savefig(path, dpi=130, bbox_inches="tight")
        paths.append(path)
    if close:
        pyplot().close(fig)
    return paths
