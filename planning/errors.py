"""One hierarchy for every planning failure.

Each class carries a stable machine-readable ``code`` (used in job status and plan.json) and a
message a user can act on. Catch :class:`PlanningError` to handle all of them.
"""


class PlanningError(Exception):
    """Base of every error the planner raises on bad input or impossible jobs."""

    code = "planning_error"

    def to_dict(self) -> dict[str, str]:
        """JSON-ready form: ``{"error": code, "message": text}``."""
        return {"error": self.code, "message": str(self)}


class PictureError(PlanningError):
    """The picture cannot be turned into contours."""

    code = "picture_error"


class EmptyPictureError(PictureError):
    """The picture data is empty (zero bytes)."""

    code = "empty_picture"


class UnreadablePictureError(PictureError):
    """The bytes or file are not a decodable PNG/JPEG image."""

    code = "unreadable_picture"


class PictureTooLargeError(PictureError):
    """The picture exceeds the configured pixel budget."""

    code = "picture_too_large"


class NoContoursError(PictureError):
    """The picture (after thresholding and filtering) holds no contour to draw."""

    code = "no_contours"


class InvalidContoursError(PlanningError):
    """Contours given directly are malformed (too few points, NaN/inf, wrong shape)."""

    code = "invalid_contours"


class InvalidPlacementError(PlanningError):
    """The placement of the picture on the work plane is invalid (zero/negative size, ...)."""

    code = "invalid_placement"


class OrderingError(PlanningError):
    """The ordering problem is malformed or the method/parameters are unknown."""

    code = "ordering_error"
