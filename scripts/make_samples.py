"""Generate the bundled sample pictures in config/samples/ (deterministic, OpenCV drawing only).

    python scripts/make_samples.py [--out DIR]

Writes ``logo.png`` (text plus shapes, black on white, ~100 closed contours) and ``badge.png``
(a round badge with text around the rim and inside). Only OpenCV's built-in Hershey fonts are
used, so the output depends on nothing outside this script and OpenCV.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np

INK = 0
PAPER = 255
LINE = cv2.LINE_AA


def _star(centre: tuple[float, float], r_out: float, r_in: float, tips: int, turn: float = 0.0
          ) -> np.ndarray:
    """Vertices (px) of a star polygon with ``tips`` points, first tip straight up."""
    angles = -math.pi / 2 + turn + np.arange(2 * tips) * math.pi / tips
    radii = np.where(np.arange(2 * tips) % 2 == 0, r_out, r_in)
    pts = np.column_stack([centre[0] + radii * np.cos(angles), centre[1] + radii * np.sin(angles)])
    return np.round(pts).astype(np.int32)


def _centred_text(img: np.ndarray, text: str, centre_x: int, baseline: int, font: int,
                  scale: float, thickness: int) -> None:
    (w, _), _ = cv2.getTextSize(text, font, scale, thickness)
    cv2.putText(img, text, (centre_x - w // 2, baseline), font, scale, INK, thickness, LINE)


def draw_logo() -> np.ndarray:
    """1200 x 520 px logo: a title with holes, a tagline, a ring, stars and a row of shapes."""
    img = np.full((520, 1200), PAPER, np.uint8)
    _centred_text(img, "TRACECELL", 660, 190, cv2.FONT_HERSHEY_DUPLEX, 4.2, 16)
    _centred_text(img, "ROBOT DRAWING CELL 2024", 660, 270, cv2.FONT_HERSHEY_SIMPLEX, 1.6, 6)
    _centred_text(img, "PICTURE - CONTOURS - ORDER - SPLINES - IK - RUCKIG", 600, 330,
                  cv2.FONT_HERSHEY_SIMPLEX, 1.0, 3)
    # Emblem on the left: a ring around a five-pointed star.
    cv2.circle(img, (120, 150), 95, INK, 18, LINE)
    cv2.fillPoly(img, [_star((120, 152), 62, 26, 5)], INK, LINE)
    # A row of shapes along the bottom, some with holes.
    y = 420
    cv2.rectangle(img, (60, y - 50), (160, y + 50), INK, -1, LINE)
    cv2.rectangle(img, (200, y - 50), (300, y + 50), INK, 14, LINE)
    cv2.ellipse(img, (390, y), (55, 38), 20, 0, 360, INK, -1, LINE)
    cv2.fillPoly(img, [np.array([[470, y + 50], [530, y - 52], [590, y + 50]], np.int32)], INK,
                 LINE)
    cv2.fillPoly(img, [_star((670, y), 55, 22, 6, math.pi / 6)], INK, LINE)
    for i in range(5):
        cv2.circle(img, (760 + 70 * i, y), 26, INK, 9 if i % 2 else -1, LINE)
    cv2.ellipse(img, (1140, y), (40, 52), 0, 0, 360, INK, 12, LINE)
    return img


def _rim_text(img: np.ndarray, text: str, centre: tuple[int, int], radius: float,
              start_deg: float, step_deg: float, scale: float, thickness: int) -> None:
    """Letters upright along a circle (clockwise from ``start_deg``, 0 = up), each rotated."""
    font = cv2.FONT_HERSHEY_DUPLEX
    for k, ch in enumerate(text):
        if ch == " ":
            continue
        (w, h), base = cv2.getTextSize(ch, font, scale, thickness)
        size = 2 * max(w, h + base) + 8
        tile = np.full((size, size), PAPER, np.uint8)
        cv2.putText(tile, ch, ((size - w) // 2, (size + h) // 2), font, scale, INK, thickness,
                    LINE)
        deg = start_deg + k * step_deg
        rot = cv2.getRotationMatrix2D((size / 2, size / 2), -deg, 1.0)
        tile = cv2.warpAffine(tile, rot, (size, size), flags=cv2.INTER_LINEAR,
                              borderValue=PAPER)
        a = math.radians(deg)
        cx = int(round(centre[0] + radius * math.sin(a))) - size // 2
        cy = int(round(centre[1] - radius * math.cos(a))) - size // 2
        region = img[cy:cy + size, cx:cx + size]
        np.minimum(region, tile, out=region)


def draw_badge() -> np.ndarray:
    """1000 x 1000 px round badge: double rim, text round the rim, stars and a centre title."""
    img = np.full((1000, 1000), PAPER, np.uint8)
    c = (500, 500)
    cv2.circle(img, c, 470, INK, 14, LINE)
    cv2.circle(img, c, 330, INK, 10, LINE)
    _rim_text(img, "ANT COLONY ORDERING", c, 400, -81, 9.0, 1.7, 5)
    _rim_text(img, "SPLINES IK RUCKIG", c, 400, 108, 9.0, 1.7, 5)
    for deg in (-95, 95):
        a = math.radians(deg)
        cv2.fillPoly(img, [_star((c[0] + 400 * math.sin(a), c[1] - 400 * math.cos(a)), 24, 10, 5)],
                     INK, LINE)
    _centred_text(img, "TRACE", 500, 470, cv2.FONT_HERSHEY_TRIPLEX, 3.4, 12)
    _centred_text(img, "CELL", 500, 610, cv2.FONT_HERSHEY_TRIPLEX, 3.4, 12)
    for i in range(3):
        cv2.fillPoly(img, [_star((420 + 80 * i, 700), 26, 11, 5)], INK, LINE)
    cv2.fillPoly(img, [_star((500, 300), 40, 16, 5)], INK, LINE)
    return img


def main() -> None:
    default_out = Path(__file__).resolve().parent.parent / "config" / "samples"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=default_out, help="output folder")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name, img in (("logo.png", draw_logo()), ("badge.png", draw_badge())):
        ok, data = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        if not ok:
            raise RuntimeError(f"PNG encoding failed for {name}")
        path = args.out / name
        path.write_bytes(data.tobytes())
        print(f"wrote {path} ({img.shape[1]} x {img.shape[0]} px)")


if __name__ == "__main__":
    main()
