"""The generated picture corpus (bench/corpus_pictures.py) through the real planner.

The quick slice (``NASTY``: the pictures that crashed the planner before contour cleaning, and
two that must be refused) runs here on every CI run; the whole corpus is ``python
bench/corpus.py``. Every run must end in a plan that passed validation, or in a refusal whose
code is one of the documented planning error codes (docs/zenoh-api.md) with a message saying
what to change. A crash (any other exception) or a plan that failed validation fails the test.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from bench.corpus import plan_picture
from bench.corpus_pictures import HERSHEY_FONTS, NASTY, PICTURES, picture_bytes, picture_grey
from planning.errors import PlanningError

ROOT = Path(__file__).resolve().parents[1]


def planning_codes() -> set[str]:
    """Codes of every PlanningError class."""
    todo, codes = [PlanningError], set()
    while todo:
        cls = todo.pop()
        codes.add(cls.code)
        todo.extend(cls.__subclasses__())
    return codes


DOCUMENTED = {code for code in planning_codes() if f"`{code}`" in (ROOT / "docs" / "zenoh-api.md").read_text()}


def test_every_planning_error_code_is_documented() -> None:
    missing = planning_codes() - DOCUMENTED - {"planning_error", "picture_error", "contour_limit"}
    assert not missing, f"planning error codes not in docs/zenoh-api.md: {sorted(missing)}"


def test_corpus_covers_the_kinds_and_is_deterministic() -> None:
    assert len(PICTURES) >= 60
    assert {f"text_{name}" for name in HERSHEY_FONTS} <= set(PICTURES)
    for kind in ("lines_1px", "lines_2px", "dotted_1px", "dashed_2px", "spiral_1px", "rings_1px",
                 "touching_shapes", "overlapping_shapes", "holes", "speckle_dense", "gradient_across",
                 "photo_smooth", "dithered", "checker_1px", "jpeg_text_q10", "tiny_3px", "large_canvas"):
        assert kind in PICTURES
    assert picture_bytes("jpeg_hand_q10") == picture_bytes("jpeg_hand_q10")
    sizes = set()
    for name in ("tiny_3px", "large_canvas", "text_simplex", "speckle_dense"):
        grey = picture_grey(name)
        assert grey.dtype == np.uint8 and grey.ndim == 2
        assert 0 < int((grey < 128).sum()) < grey.size  # ink and paper both present
        sizes.add(grey.shape)
    assert min(s[0] * s[1] for s in sizes) <= 9 and max(s[0] * s[1] for s in sizes) >= 12_000_000
    decoded = cv2.imdecode(np.frombuffer(picture_bytes("jpeg_logo_q5"), np.uint8), cv2.IMREAD_GRAYSCALE)
    assert len(np.unique(decoded)) > 20  # JPEG ringing: many grey levels, not two


@pytest.mark.parametrize("name", list(NASTY))
def test_quick_corpus_slice_plans_or_is_refused_with_a_documented_code(name: str) -> None:
    row = plan_picture(name, "paper-arm", NASTY[name])
    outcome = row["outcome"]
    assert outcome == "planned" or (
        outcome.startswith("refused:") and outcome.split(":", 1)[1] in DOCUMENTED
    ), f"{name}: {outcome}: {row['message']}"
    if outcome == "planned":
        assert row["contours"] >= 1 and row["cycle_s"] > 0 and row["max_deviation_mm"] <= 0.1
        stages = row["stage_cpu_s"]
        assert set(stages) == {"contours", "ordering", "trajectory", "validation"} == set(row["stage_s"])
        assert min(stages.values()) >= 0.0 and sum(stages.values()) <= row["plan_cpu_s"] + 1e-3
    else:
        assert len(row["message"]) > 40 and any(w in row["message"] for w in ("width_mm", "2 px", "raise"))


def test_quick_corpus_slice_on_the_jaka_preset() -> None:
    for name in ("star_zigzag", "curves_1px"):
        row = plan_picture(name, "jaka-zu7", NASTY[name])
        assert row["outcome"] == "planned", f"{name}: {row['outcome']}: {row['message']}"
        assert row["max_deviation_mm"] <= 0.1


@pytest.mark.parametrize(("name", "robot", "code"), [
    ("gradient_across", "jaka-zu7", "unreachable"),  # a corner only another configuration reaches
    ("checker_3px", "paper-arm", "singularity"),  # a square's corner where the arm is stretched out
])
def test_pictures_near_a_singularity_at_300_mm_are_refused_saying_where(name: str, robot: str, code: str) -> None:
    """The full corpus's only plans that failed validation (manipulability, at 300 mm wide): now
    refused by the planner with the documented code and where, never a plan the validator rejects."""
    row = plan_picture(name, robot, 300.0)
    assert row["outcome"] == f"refused:{code}", f"{name}: {row['outcome']}: {row['message']}"
    assert "move or shrink the picture" in row["message"] and "contour 0" in row["message"]
