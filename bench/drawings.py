"""Drawings benchmark: outline against centre line, and fill coverage, planned end to end.

    python bench/drawings.py [--robot paper-arm] [--out bench/results/drawings.json]

Three inputs made here (nothing downloaded):

- ``text-svg``: the word "tracecell" as font outlines (matplotlib's TextPath, DejaVu Sans), an SVG
  of filled paths as a designer exports text converted to paths, placed 150 mm wide;
- ``line-art``: a 800 x 500 px picture of pen lines 3 px wide (script text, an open ellipse, a
  wave), placed 160 mm wide;
- ``fill``: a ring and a square with a letter cut out, 150 mm wide, hatched at 1 mm and 30 deg.

Each is planned (`planning.pipeline.plan`) in ``outline`` and ``centerline`` mode (the fill in
``fill`` mode); the table gives contours, drawing length, cycle time, planning time and the
validation verdict, and for the fill the coverage: the share of ink pixels within spacing / 2
of a drawn line. Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planning.pipeline import PlanRequest, plan  # noqa: E402
from planning.placement import Placement  # noqa: E402
from planning.readers.options import DrawingOptions  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def text_svg(text: str = "tracecell") -> bytes:
    """``text`` as filled font outlines in an SVG (1 user unit = 1 mm)."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.path import Path as MPath
    from matplotlib.textpath import TextPath

    path = TextPath((0, 0), text, size=10, prop=FontProperties(family="DejaVu Sans"))
    d, i = [], 0
    verts, codes = path.vertices, path.codes
    step = {MPath.MOVETO: ("M", 1), MPath.LINETO: ("L", 1), MPath.CURVE3: ("Q", 2), MPath.CURVE4: ("C", 3)}
    while i < len(codes):
        if codes[i] == MPath.CLOSEPOLY:
            d.append("Z")
            i += 1
            continue
        letter, n = step[codes[i]]
        d.append(letter + " " + " ".join(f"{x:.4f} {-y:.4f}" for x, y in verts[i: i + n]))
        i += n
    e = path.get_extents()
    w, h = e.width + 2, e.height + 2
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{w:.3f}mm" height="{h:.3f}mm" '
            f'viewBox="{e.x0 - 1:.3f} {-e.y1 - 1:.3f} {w:.3f} {h:.3f}"><path d="{" ".join(d)}" fill="black"/></svg>').encode()


def line_art() -> bytes:
    """Pen lines 3 px wide on white, PNG."""
    img = np.full((500, 800), 255, np.uint8)
    cv2.putText(img, "line art", (30, 200), cv2.FONT_HERSHEY_SCRIPT_SIMPLEX, 4, 0, 3, cv2.LINE_AA)
    cv2.ellipse(img, (600, 350), (150, 90), 20, 0, 300, 0, 3, cv2.LINE_AA)
    wave = np.array([[50 + 10 * i, 400 + int(40 * np.sin(i / 4))] for i in range(40)], np.int32)
    cv2.polylines(img, [wave], False, 0, 3, cv2.LINE_AA)
    return cv2.imencode(".png", img)[1].tobytes()


def fill_art() -> np.ndarray:
    """Ink mask (255) of a ring and a square with an S cut out, 600 x 400 px."""
    img = np.zeros((400, 600), np.uint8)
    cv2.circle(img, (150, 200), 120, 255, -1)
    cv2.circle(img, (150, 200), 50, 0, -1)
    cv2.rectangle(img, (320, 80), (560, 320), 255, -1)
    cv2.putText(img, "S", (380, 300), cv2.FONT_HERSHEY_SIMPLEX, 7, 0, 30)
    return img


def run(name: str, picture: bytes, width_mm: float, drawing: DrawingOptions, robot: str) -> dict[str, Any]:
    result = plan(PlanRequest(picture=picture, placement=Placement(width_mm=width_mm), drawing=drawing, robot=robot))
    m = result.to_dict()["metrics"]
    return {"input": name, "mode": drawing.mode, "contours": len(result.contours),
            "open": sum(not c.closed for c in result.contours), "draw_length_mm": m["draw_length_mm"],
            "cycle_time_s": m["cycle_time_s"], "planning_time_s": m["planning_time_s"],
            "passed": result.validation.passed, "max_deviation_mm": result.validation.max_deviation_mm,
            "result": result}


def coverage(result, mask: np.ndarray, placement: Placement, spacing_mm: float) -> float:
    """Share of ink pixel centres within spacing / 2 of a drawn contour."""
    import shapely
    from shapely.geometry import MultiLineString

    rows, cols = np.nonzero(mask)
    centres = placement.to_plane(np.column_stack([cols, rows]), mask.shape)
    lines = MultiLineString([c.points for c in result.contours])
    return float(np.mean(shapely.distance(shapely.points(centres), lines) <= spacing_mm / 2 + 1e-9))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="paper-arm")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "drawings.json"))
    args = ap.parse_args(argv)
    rows = []
    for name, data, width in (("text-svg", text_svg(), 150.0), ("line-art", line_art(), 160.0)):
        for mode in ("outline", "centerline"):
            rows.append(run(name, data, width, DrawingOptions(mode=mode), args.robot))
    mask = fill_art()
    spacing = 1.0
    png = cv2.imencode(".png", 255 - mask)[1].tobytes()
    row = run("fill", png, 150.0, DrawingOptions(mode="fill", fill_spacing_mm=spacing, fill_angle_deg=30.0), args.robot)
    row["coverage"] = coverage(row["result"], mask, Placement(width_mm=150.0), spacing)
    rows.append(row)
    print(f"{'input':<10}{'mode':<12}{'contours':>9}{'open':>6}{'draw mm':>10}{'cycle s':>9}{'plan s':>8}"
          f"{'dev mm':>8}  valid  coverage")
    for r in rows:
        cov = f"{100 * r['coverage']:.2f} %" if "coverage" in r else ""
        print(f"{r['input']:<10}{r['mode']:<12}{r['contours']:>9}{r['open']:>6}{r['draw_length_mm']:>10.1f}"
              f"{r['cycle_time_s']:>9.1f}{r['planning_time_s']:>8.2f}{r['max_deviation_mm']:>8.3f}  "
              f"{'yes' if r['passed'] else 'NO':5}  {cov}")
    for name in ("text-svg", "line-art"):
        o, c = (next(r for r in rows if r["input"] == name and r["mode"] == m) for m in ("outline", "centerline"))
        print(f"{name}: centerline / outline = {c['draw_length_mm'] / o['draw_length_mm']:.2f} of the length, "
              f"{c['cycle_time_s'] / o['cycle_time_s']:.2f} of the cycle time")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps([{k: v for k, v in r.items() if k != "result"} for r in rows], indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
