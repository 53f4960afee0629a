"""Shared output of the daemon benchmarks: a two-column table on stdout and the JSON file."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def report(figures: dict[str, Any], out: Path) -> None:
    """Print ``figures`` as ``name  value`` lines and write them to ``out`` as JSON."""
    width = max(map(len, figures))
    for key, value in figures.items():
        print(f"{key:<{width}}  {value}")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(figures, indent=2) + "\n")
    log.info("wrote %s", out)
