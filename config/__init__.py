"""Shipped configuration of tracecell (robot models, sample pictures, cell settings).

This folder is data, not code; it is importable only so that installed copies can find it
through :func:`config_path`.
"""

from pathlib import Path


def config_path(*parts: str) -> Path:
    """Path of a shipped configuration file, e.g. ``config_path("samples", "logo.png")``."""
    return Path(__file__).resolve().parent.joinpath(*parts)


def is_robot_path(name_or_path: str | Path) -> bool:
    """Whether a robot setting names a file (ends in ``.toml`` or holds a ``/``), not a preset."""
    text = str(name_or_path)
    return isinstance(name_or_path, Path) or text.endswith(".toml") or "/" in text


def robot_file(name_or_path: str | Path) -> Path:
    """The robot TOML a robot setting names: the file itself (see :func:`is_robot_path`), else the
    preset ``config/robots/<name>.toml``."""
    if is_robot_path(name_or_path):
        return Path(str(name_or_path)).expanduser()
    return config_path("robots", f"{name_or_path}.toml")
