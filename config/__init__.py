"""Shipped configuration of tracecell (robot models, sample pictures, cell settings).

This folder is data, not code; it is importable only so that installed copies can find it
through :func:`config_path`.
"""

from pathlib import Path


def config_path(*parts: str) -> Path:
    """Path of a shipped configuration file, e.g. ``config_path("samples", "logo.png")``."""
    return Path(__file__).resolve().parent.joinpath(*parts)
