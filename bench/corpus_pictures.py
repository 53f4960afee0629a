"""A generated corpus of the pictures users bring (nothing downloaded), drawn with OpenCV.

Every picture is made by a small function from a seeded random generator, so the corpus is the
same on every machine: text in every Hershey font (three sizes, three stroke widths each), 1- and
2-pixel lines and curves, dotted and dashed lines, thin spirals, concentric rings, touching and
overlapping shapes, shapes with holes, speckle noise, gradients and smooth photo-like shading,
dithered halftones, checkerboards whose squares touch at the corners, JPEG artefacts, and very
small and very large canvases.

    from bench.corpus_pictures import PICTURES, picture_bytes
    data = picture_bytes("text_simplex")       # PNG (or JPEG) bytes

:data:`PICTURES` maps each name to its maker; :data:`NASTY` names the handful the test suite
plans on every run (tests/test_picture_corpus.py); ``python bench/corpus.py`` plans them all.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable

import cv2
import numpy as np

WHITE = 255
INK = 0

Maker = Callable[[np.random.Generator], np.ndarray]
"""Draws one grey (rows, cols) uint8 picture (dark ink on white unless said) from a generator."""

HERSHEY_FONTS = {
    "simplex": cv2.FONT_HERSHEY_SIMPLEX,
    "plain": cv2.FONT_HERSHEY_PLAIN,
    "duplex": cv2.FONT_HERSHEY_DUPLEX,
    "complex": cv2.FONT_HERSHEY_COMPLEX,
    "triplex": cv2.FONT_HERSHEY_TRIPLEX,
    "complex_small": cv2.FONT_HERSHEY_COMPLEX_SMALL,
    "script_simplex": cv2.FONT_HERSHEY_SCRIPT_SIMPLEX,
    "script_complex": cv2.FONT_HERSHEY_SCRIPT_COMPLEX,
    "simplex_italic": cv2.FONT_HERSHEY_SIMPLEX | cv2.FONT_ITALIC,
}
TEXT_SCALES = (0.5, 1.0, 2.0)
"""Hershey font scales of the three text sizes (about 11, 22 and 44 px tall capitals)."""
TEXT_THICKNESSES = (1, 2, 3)
"""Stroke widths of the text, px."""


def canvas(rows: int, cols: int, value: int = WHITE) -> np.ndarray:
    """A (rows, cols) uint8 page filled with ``value``."""
    return np.full((rows, cols), value, np.uint8)


def _text(font: int) -> Maker:
    def make(rng: np.random.Generator) -> np.ndarray:
        img = canvas(420, 640)
        y = 10
        for scale in TEXT_SCALES:
            for thick in TEXT_THICKNESSES:
                (_, h), base = cv2.getTextSize("Ag", font, scale, thick)
                y += h + base + 4
                cv2.putText(img, f"Rag Bag {scale:g}/{thick} &%$", (8, y), font, scale, INK, thick, cv2.LINE_8)
        return img
    return make


def lines(thickness: int, antialias: bool = False) -> Maker:
    """Straight lines at many angles, ``thickness`` px wide."""
    def make(rng: np.random.Generator) -> np.ndarray:
        img = canvas(300, 400)
        for _ in range(14):
            p, q = rng.integers(5, (395, 295), size=(2, 2))
            cv2.line(img, tuple(map(int, p)), tuple(map(int, q)), INK, thickness,
                     cv2.LINE_AA if antialias else cv2.LINE_8)
        return img
    return make


def curves(thickness: int) -> Maker:
    """Sine waves, ellipse arcs and a Bezier-like squiggle, ``thickness`` px wide."""
    def make(rng: np.random.Generator) -> np.ndarray:
        img = canvas(300, 400)
        x = np.arange(10, 390)
        for k in range(3):
            y = 60 + 80 * k + 25 * np.sin(x / (12 + 9 * k) + rng.uniform(0, 6))
            cv2.polylines(img, [np.column_stack([x, y]).astype(np.int32)], False, INK, thickness)
        for _ in range(4):
            c = tuple(int(v) for v in rng.integers(60, (340, 240)))
            axes = tuple(int(v) for v in rng.integers(15, 60, 2))
            cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, float(rng.uniform(90, 300)), INK, thickness)
        return img
    return make


def dashed(dash: int, gap: int, thickness: int) -> Maker:
    """Dashed (or, with ``dash`` 1, dotted) lines and circles: ``dash`` px on, ``gap`` px off."""
    def make(rng: np.random.Generator) -> np.ndarray:
        img = canvas(300, 400)
        for k in range(6):
            a = np.array([10.0, 20 + 45 * k])
            b = np.array([390.0, 40 + 40 * k])
            n = int(np.linalg.norm(b - a) // (dash + gap))
            for i in range(n):
                p = a + (b - a) * (i * (dash + gap)) / np.linalg.norm(b - a)
                q = a + (b - a) * (i * (dash + gap) + dash - 1) / np.linalg.norm(b - a)
                cv2.line(img, tuple(map(int, p)), tuple(map(int, q)), INK, thickness)
        for i in range(0, 360, 12):
            cv2.ellipse(img, (200, 150), (120, 90), 0, i, i + 12 * dash / (dash + gap), INK, thickness)
        return img
    return make


def spiral(thickness: int, turns: float, pitch_px: float) -> Maker:
    """An Archimedean spiral, ``thickness`` px wide, arms ``pitch_px`` apart."""
    def make(rng: np.random.Generator) -> np.ndarray:
        img = canvas(400, 400)
        t = np.linspace(0.0, 2 * np.pi * turns, int(4000 * turns))
        r = 4 + pitch_px * t / (2 * np.pi)
        pts = np.column_stack([200 + r * np.cos(t), 200 + r * np.sin(t)])
        cv2.polylines(img, [np.round(pts).astype(np.int32)], False, INK, thickness)
        return img
    return make


def rings(thickness: int, gap: int) -> Maker:
    """Concentric circles ``thickness`` px wide, ``gap`` px apart."""
    def make(rng: np.random.Generator) -> np.ndarray:
        img = canvas(400, 400)
        for r in range(6, 190, thickness + gap):
            cv2.circle(img, (200, 200), r, INK, thickness)
        return img
    return make


def touching_shapes(rng: np.random.Generator) -> np.ndarray:
    """Rectangles and squares that share edges and corners, and circles tangent to each other."""
    img = canvas(300, 400)
    for i in range(5):
        for j in range(3):
            if (i + j) % 2 == 0:
                cv2.rectangle(img, (20 + 30 * i, 20 + 30 * j), (49 + 30 * i, 49 + 30 * j), INK, -1)
    cv2.rectangle(img, (200, 20), (260, 80), INK, -1)
    cv2.rectangle(img, (261, 20), (320, 80), INK, -1)  # shares an edge, one pixel apart
    for k in range(5):
        cv2.circle(img, (40 + 40 * k, 200), 20, INK, -1)  # tangent circles
    cv2.circle(img, (300, 200), 40, INK, 2)
    cv2.circle(img, (340, 200), 40, INK, 2)  # rings that cross
    return img


def overlapping_shapes(rng: np.random.Generator) -> np.ndarray:
    """Random filled and outlined circles, triangles and rectangles over each other."""
    img = canvas(300, 400)
    for _ in range(25):
        kind = rng.integers(3)
        c = tuple(int(v) for v in rng.integers(20, (380, 280)))
        thick = int(rng.choice([-1, 1, 2, 3]))
        if kind == 0:
            cv2.circle(img, c, int(rng.integers(5, 50)), INK if rng.random() < 0.7 else WHITE, thick)
        elif kind == 1:
            tri = (np.array(c) + rng.integers(-50, 50, (3, 2))).astype(np.int32)
            if thick < 0:
                cv2.fillPoly(img, [tri], INK)
            else:
                cv2.polylines(img, [tri], True, INK, thick)
        else:
            d = rng.integers(5, 60, 2)
            cv2.rectangle(img, c, (c[0] + int(d[0]), c[1] + int(d[1])), INK, thick)
    return img


def holes(rng: np.random.Generator) -> np.ndarray:
    """Filled shapes with holes: a ring, a frame, a plate with small and one-pixel holes."""
    img = canvas(300, 400)
    cv2.circle(img, (70, 70), 50, INK, -1)
    cv2.circle(img, (70, 70), 25, WHITE, -1)
    cv2.rectangle(img, (150, 20), (260, 130), INK, -1)
    cv2.rectangle(img, (160, 30), (250, 120), WHITE, -1)
    cv2.rectangle(img, (20, 160), (380, 290), INK, -1)
    for k in range(30):
        x, y = int(30 + 11 * k), int(170 + (k % 5) * 22)
        r = int(k % 4)
        if r == 0:
            img[y, x] = WHITE  # one-pixel hole
        else:
            cv2.circle(img, (x, y), r, WHITE, -1)
    return img


def speckle(density: float, blob: int) -> Maker:
    """Random ink specks (salt and pepper of ``blob`` px) over a light page at ``density``."""
    def make(rng: np.random.Generator) -> np.ndarray:
        img = canvas(240, 320)
        mask = rng.random((240 // blob, 320 // blob)) < density
        big = np.kron(mask, np.ones((blob, blob), bool))
        img[: big.shape[0], : big.shape[1]][big] = INK
        return img
    return make


def noise_on_shape(rng: np.random.Generator) -> np.ndarray:
    """A large dark disc on grey sensor noise: the noise must not become contours."""
    img = np.clip(rng.normal(200, 18, (300, 400)), 0, 255).astype(np.uint8)
    cv2.circle(img, (200, 150), 90, 40, -1)
    return img


def gradient(axis: int) -> Maker:
    """A linear grey ramp along ``axis`` (0 = down, 1 = across)."""
    def make(rng: np.random.Generator) -> np.ndarray:
        ramp = np.linspace(0, 255, 400)
        img = np.tile(ramp, (300, 1)) if axis == 1 else np.tile(ramp[:300, None], (1, 400))
        return img.astype(np.uint8)
    return make


def radial_gradient(rng: np.random.Generator) -> np.ndarray:
    """A radial grey ramp: the threshold cuts one circle with a staircase edge."""
    y, x = np.mgrid[:300, :400]
    r = np.hypot(x - 200, y - 150)
    return np.clip(255 * r / r.max(), 0, 255).astype(np.uint8)


def smooth_photo(sigma: float) -> Maker:
    """Photo-like smooth shading: white noise blurred at ``sigma`` px plus a lit sphere."""
    def make(rng: np.random.Generator) -> np.ndarray:
        field = cv2.GaussianBlur(rng.normal(0, 1, (300, 400)), (0, 0), sigma)
        field = (field - field.min()) / max(float(np.ptp(field)), 1e-9)
        y, x = np.mgrid[:300, :400]
        sphere = np.clip(1 - np.hypot(x - 260, y - 140) / 90, 0, 1) ** 0.5
        return np.clip(255 * (0.6 * field + 0.4 * sphere), 0, 255).astype(np.uint8)
    return make


def portrait(rng: np.random.Generator) -> np.ndarray:
    """A 'photo' of a face-like arrangement of blurred ellipses (eyes, nose, mouth, hair)."""
    img = canvas(400, 300, 230)
    cv2.ellipse(img, (150, 200), (100, 140), 0, 0, 360, 170, -1)
    for x in (110, 190):
        cv2.ellipse(img, (x, 170), (20, 10), 0, 0, 360, 60, -1)
        cv2.circle(img, (x, 170), 5, 10, -1)
    cv2.ellipse(img, (150, 280), (40, 12), 0, 0, 180, 70, 3)
    cv2.ellipse(img, (150, 80), (110, 50), 0, 180, 360, 40, -1)
    img = cv2.GaussianBlur(img, (0, 0), 4)
    return np.clip(img.astype(np.float64) + rng.normal(0, 6, img.shape), 0, 255).astype(np.uint8)


def floyd_steinberg(grey: np.ndarray) -> np.ndarray:
    """Floyd-Steinberg error diffusion of ``grey`` (uint8) to black and white."""
    img = grey.astype(np.float64)
    rows, cols = img.shape
    for y in range(rows):
        for x in range(cols):
            old = img[y, x]
            new = 255.0 if old >= 128 else 0.0
            img[y, x] = new
            err = old - new
            if x + 1 < cols:
                img[y, x + 1] += err * 7 / 16
            if y + 1 < rows:
                if x > 0:
                    img[y + 1, x - 1] += err * 3 / 16
                img[y + 1, x] += err * 5 / 16
                if x + 1 < cols:
                    img[y + 1, x + 1] += err / 16
    return img.astype(np.uint8)


def dithered(rng: np.random.Generator) -> np.ndarray:
    """A soft disc, error-diffused to black and white pixels (a halftone scan)."""
    y, x = np.mgrid[:120, :160]
    grey = np.clip(255 * np.hypot(x - 80, y - 60) / 70, 0, 255)
    return floyd_steinberg(grey)


def bayer(rng: np.random.Generator) -> np.ndarray:
    """A ramp halftoned with a 4 x 4 ordered (Bayer) matrix: diagonal pixel clusters."""
    m = np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]]) * 16 + 8
    ramp = np.tile(np.linspace(0, 255, 160), (120, 1))
    return np.where(ramp > np.tile(m, (30, 40)), WHITE, INK).astype(np.uint8)


def halftone_dots(rng: np.random.Generator) -> np.ndarray:
    """Newspaper halftone: dots on a grid whose size follows a smooth shade (some touch)."""
    img = canvas(300, 400)
    y, x = np.mgrid[6:300:12, 6:400:12]
    shade = 0.5 + 0.5 * np.sin(x / 70.0) * np.cos(y / 50.0)
    for xi, yi, s in zip(x.ravel(), y.ravel(), shade.ravel()):
        cv2.circle(img, (int(xi), int(yi)), int(round(7 * s)), INK, -1)
    return img


def checkerboard(square: int, rows: int = 8, cols: int = 8) -> Maker:
    """A checkerboard of ``square`` px squares: neighbouring squares touch only at a corner."""
    def make(rng: np.random.Generator) -> np.ndarray:
        board = (np.add.outer(np.arange(rows), np.arange(cols)) % 2).astype(bool)
        big = np.kron(board, np.ones((square, square), bool))
        img = canvas(big.shape[0] + 2 * square, big.shape[1] + 2 * square)
        img[square:-square, square:-square][big] = INK
        return img
    return make


def scanned_page(rng: np.random.Generator) -> np.ndarray:
    """A page of small text with paper noise and a slight blur, as a scanner delivers it."""
    img = canvas(600, 450)
    words = ["robot", "cell", "trace", "the", "of", "ink", "arm", "plan", "a", "spline", "JAKA"]
    y = 24
    while y < 580:
        x = 12
        while x < 400:
            w = words[int(rng.integers(len(words)))]
            cv2.putText(img, w, (x, y), cv2.FONT_HERSHEY_COMPLEX_SMALL, 0.7, INK, 1, cv2.LINE_AA)
            x += 12 * len(w) + 10
        y += 22
    img = cv2.GaussianBlur(img, (0, 0), 0.7).astype(np.float64)
    return np.clip(img + rng.normal(0, 10, img.shape), 0, 255).astype(np.uint8)


def hand_drawn(rng: np.random.Generator) -> np.ndarray:
    """Wobbly strokes of varying width, as a pen sketch of a horse-like animal."""
    img = canvas(300, 400)
    for _ in range(12):
        p = rng.uniform((40, 40), (360, 260))
        heading = rng.uniform(0, 2 * np.pi)
        pts = [p]
        for _ in range(60):
            heading += rng.normal(0, 0.25)
            p = np.clip(p + 4 * np.array([np.cos(heading), np.sin(heading)]), 2, (397, 297))
            pts.append(p)
        cv2.polylines(img, [np.array(pts).astype(np.int32)], False, INK, int(rng.integers(1, 4)), cv2.LINE_AA)
    return img


def phantom(rng: np.random.Generator) -> np.ndarray:
    """A Shepp-Logan-like phantom: nested grey ellipses (a medical slice)."""
    img = canvas(256, 256, 0)
    for (cx, cy, a, b, ang, val) in [(128, 128, 92, 69, 0, 200), (128, 126, 87, 65, 0, 60),
                                     (150, 128, 11, 31, -18, 120), (106, 128, 16, 41, 18, 120),
                                     (128, 90, 21, 25, 0, 160), (128, 160, 5, 5, 0, 160),
                                     (118, 190, 5, 3, 0, 160), (138, 190, 3, 5, 0, 160)]:
        cv2.ellipse(img, (cx, cy), (a, b), ang, 0, 360, val, -1)
    return img


def grid_1px(rng: np.random.Generator) -> np.ndarray:
    """A one-pixel grid: a single region whose many holes touch it on every side."""
    img = canvas(201, 201)
    img[::10, :] = INK
    img[:, ::10] = INK
    return img


def star_zigzag(rng: np.random.Generator) -> np.ndarray:
    """Thin stars with sharp spikes and a zigzag of 1-pixel teeth."""
    img = canvas(300, 400)
    for cx, thick in ((90, 1), (220, 2)):
        t = np.linspace(0, 2 * np.pi, 25)[:-1]
        r = np.where(np.arange(24) % 2 == 0, 80, 15)
        pts = np.column_stack([cx + r * np.cos(t), 120 + r * np.sin(t)]).astype(np.int32)
        cv2.polylines(img, [pts], True, INK, thick)
    x = np.arange(20, 380, 3)
    zig = np.column_stack([x, 260 + 6 * (np.arange(len(x)) % 2)]).astype(np.int32)
    cv2.polylines(img, [zig], False, INK, 1)
    cv2.fillPoly(img, [np.array([[330, 40], [390, 40], [330, 41]], np.int32)], INK)  # a sliver
    return img


def crossing_lines(rng: np.random.Generator) -> np.ndarray:
    """Hatching: 2-px lines crossing at shallow angles (tiny loops at every crossing)."""
    img = canvas(300, 400)
    for k in range(-300, 400, 14):
        cv2.line(img, (k, 0), (k + 300, 300), INK, 2)
        cv2.line(img, (k + 300, 0), (k + 200, 300), INK, 1)
    return img


def tiny_canvas(size: int) -> Maker:
    """A ``size`` x ``size`` px picture with a dark blob (an icon scaled far up)."""
    def make(rng: np.random.Generator) -> np.ndarray:
        img = canvas(size, size)
        c = size // 2
        cv2.circle(img, (c, c), max(size // 3, 1), INK, -1)
        if size >= 8:
            img[1, 1] = INK
        return img
    return make


def large_canvas(rng: np.random.Generator) -> np.ndarray:
    """A 4000 x 3000 px page with a few big shapes and 1-px hairlines (a large scan)."""
    img = canvas(3000, 4000)
    cv2.circle(img, (1200, 1500), 700, INK, 18)
    cv2.rectangle(img, (2200, 600), (3600, 2400), INK, -1)
    cv2.rectangle(img, (2500, 900), (3300, 2100), WHITE, -1)
    cv2.putText(img, "BIG", (300, 2800), cv2.FONT_HERSHEY_TRIPLEX, 12, INK, 30)
    cv2.line(img, (100, 100), (3900, 300), INK, 1)
    return img


def dots_2000(rng: np.random.Generator) -> np.ndarray:
    """1,600 small discs and 200 rings (two contours each) on a 50 x 36 grid: the 2,000-contour
    picture (at 150 mm wide and more)."""
    img = canvas(36 * 16, 50 * 16)
    for k in range(1800):
        x, y = 8 + 16 * (k % 50), 8 + 16 * (k // 50)
        cv2.circle(img, (x, y), int(rng.integers(4, 7)), INK, 2 if k % 9 == 0 else -1)
    return img


def wide_strip(rng: np.random.Generator) -> np.ndarray:
    """A 2000 x 60 px strip of text (a banner: extreme aspect ratio)."""
    img = canvas(60, 2000)
    cv2.putText(img, "TRACECELL banner " * 4, (10, 45), cv2.FONT_HERSHEY_DUPLEX, 1.3, INK, 2)
    return img


def logo_like(rng: np.random.Generator) -> np.ndarray:
    """Bold shapes and letters with round and sharp corners (what a logo looks like)."""
    img = canvas(300, 400)
    cv2.circle(img, (90, 150), 70, INK, -1)
    cv2.circle(img, (90, 150), 40, WHITE, -1)
    cv2.fillPoly(img, [np.array([[180, 230], [250, 60], [320, 230]], np.int32)], INK)
    cv2.putText(img, "TC", (170, 290), cv2.FONT_HERSHEY_DUPLEX, 2, INK, 5)
    return img


def jpeg(maker: Maker, quality: int) -> Maker:
    """``maker``'s picture encoded and decoded as JPEG at ``quality`` (ringing and blocks)."""
    def make(rng: np.random.Generator) -> np.ndarray:
        ok, data = cv2.imencode(".jpg", maker(rng), [cv2.IMWRITE_JPEG_QUALITY, quality])
        assert ok
        return cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    make.__doc__ = f"{maker.__doc__} (JPEG quality {quality})"
    return make


PICTURES: dict[str, Maker] = {
    **{f"text_{name}": _text(font) for name, font in HERSHEY_FONTS.items()},
    "lines_1px": lines(1),
    "lines_2px": lines(2),
    "lines_1px_aa": lines(1, antialias=True),
    "curves_1px": curves(1),
    "curves_2px": curves(2),
    "curves_3px": curves(3),
    "dotted_1px": dashed(1, 3, 1),
    "dotted_2px": dashed(2, 2, 2),
    "dashed_1px": dashed(8, 4, 1),
    "dashed_2px": dashed(12, 6, 2),
    "spiral_1px": spiral(1, 8, 11),
    "spiral_2px": spiral(2, 10, 9),
    "spiral_tight": spiral(2, 12, 4),
    "rings_1px": rings(1, 3),
    "rings_2px_gap1": rings(2, 1),
    "rings_3px": rings(3, 4),
    "touching_shapes": touching_shapes,
    "overlapping_shapes": overlapping_shapes,
    "holes": holes,
    "speckle_sparse": speckle(0.002, 1),
    "speckle_blobs": speckle(0.01, 3),
    "speckle_dense": speckle(0.15, 1),
    "noise_on_shape": noise_on_shape,
    "gradient_across": gradient(1),
    "gradient_down": gradient(0),
    "radial_gradient": radial_gradient,
    "photo_smooth": smooth_photo(25.0),
    "photo_busy": smooth_photo(8.0),
    "portrait": portrait,
    "dithered": dithered,
    "bayer": bayer,
    "halftone_dots": halftone_dots,
    "checker_1px": checkerboard(1, 24, 24),
    "checker_3px": checkerboard(3, 16, 16),
    "checker_20px": checkerboard(20),
    "scanned_page": scanned_page,
    "hand_drawn": hand_drawn,
    "phantom": phantom,
    "grid_1px": grid_1px,
    "star_zigzag": star_zigzag,
    "crossing_lines": crossing_lines,
    "logo_like": logo_like,
    "tiny_3px": tiny_canvas(3),
    "tiny_8px": tiny_canvas(8),
    "tiny_16px": tiny_canvas(16),
    "large_canvas": large_canvas,
    "wide_strip": wide_strip,
    "dots_2000": dots_2000,
    "jpeg_text_q10": jpeg(_text(cv2.FONT_HERSHEY_SIMPLEX), 10),
    "jpeg_logo_q5": jpeg(logo_like, 5),
    "jpeg_lines_q20": jpeg(lines(2), 20),
    "jpeg_checker_q15": jpeg(checkerboard(3, 16, 16), 15),
    "jpeg_photo_q30": jpeg(smooth_photo(12.0), 30),
    "jpeg_hand_q10": jpeg(hand_drawn, 10),
}
"""Every corpus picture by name."""

NASTY = {"lines_1px": 60.0, "curves_1px": 150.0, "star_zigzag": 150.0, "hand_drawn": 150.0,
         "jpeg_hand_q10": 150.0, "dithered": 60.0, "spiral_2px": 150.0, "dotted_1px": 150.0,
         "tiny_3px": 60.0}
"""The slice the test suite plans on every run, each at the width (mm) where it broke the
planner before planning.cleaning (one-pixel spurs, out-and-back strokes, corner-touching pixels,
tiny loops: "`x` must be strictly increasing" from CubicSpline; the long spiral: the joint
limits fit ran out of iterations), or is refused (one-pixel dots, a 3 x 3 px canvas); all small
enough to plan in seconds."""


def picture_grey(name: str) -> np.ndarray:
    """The grey (rows, cols) uint8 picture ``name``, from a generator seeded by the name."""
    return PICTURES[name](np.random.default_rng(zlib.crc32(name.encode())))


def picture_bytes(name: str) -> bytes:
    """``name`` as PNG bytes (JPEG pictures are decoded and stored losslessly: the artefacts
    are in the pixels)."""
    ok, data = cv2.imencode(".png", picture_grey(name))
    assert ok
    return data.tobytes()
