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


class FeatureTooSmallError(NoContoursError):
    """Every contour of the picture is below the smallest drawable feature (the minimum area /
    length at the picture's scale); the message says how wide to place the picture instead."""

    code = "feature_too_small"


class InvalidContoursError(PlanningError):
    """Contours given directly are malformed (too few points, NaN/inf, wrong shape)."""

    code = "invalid_contours"


class InvalidPlacementError(PlanningError):
    """The placement of the picture on the work plane is invalid (zero/negative size, ...)."""

    code = "invalid_placement"


class OrderingError(PlanningError):
    """The ordering problem is malformed or the method/parameters are unknown."""

    code = "ordering_error"


class InvalidOptionsError(PlanningError):
    """An extraction or threshold option is out of range (negative size, unknown method, ...)."""

    code = "invalid_options"


class ContourLimitError(PlanningError):
    """The contours (from a picture or given directly) exceed a configured budget."""

    code = "contour_limit"


class TooManyContoursError(ContourLimitError):
    """More contours than ``ExtractionOptions.max_contours`` survived filtering."""

    code = "too_many_contours"


class TooManyPointsError(ContourLimitError):
    """The kept contours hold more points than ``ExtractionOptions.max_points``."""

    code = "too_many_points"


class RobotModelError(PlanningError):
    """A robot description (preset name, TOML, URDF, D-H table or limits) is invalid."""

    code = "robot_model_error"


class UnreachableError(PlanningError):
    """A pose the job needs cannot be reached by the arm (no IK solution inside the limits).

    Attributes:
        index: index of the first unreachable pose in the sequence that was checked.
        position_mm: (3,) base-frame position of that pose, mm.
    """

    code = "unreachable"

    def __init__(self, index: int, position_mm, detail: str = "") -> None:
        self.index = int(index)
        self.position_mm = [float(v) for v in position_mm]
        self.detail = detail
        x, y, z = self.position_mm
        text = f"pose {self.index} at ({x:.1f}, {y:.1f}, {z:.1f}) mm (base frame) is unreachable"
        super().__init__(f"{text}: {detail}" if detail else text)

    def __reduce__(self) -> tuple[type, tuple[int, list[float], str]]:
        """Pickle by the constructor's arguments (the error crosses process boundaries)."""
        return self.__class__, (self.index, self.position_mm, self.detail)


class SingularityError(PlanningError):
    """The job's motion would pass near a singularity of the arm (manipulability below
    :data:`planning.kinematics.MIN_MANIPULABILITY`, where the validator refuses the plan): a
    contour runs through a pose the arm can barely move from, or a move changes the arm's
    configuration.

    Attributes:
        position_mm: (3,) base-frame position of the tool at the first such sample, mm.
        manipulability: the arm's manipulability there (dimensionless).
    """

    code = "singularity"

    def __init__(self, position_mm, manipulability: float, detail: str) -> None:
        self.position_mm = [float(v) for v in position_mm]
        self.manipulability = float(manipulability)
        self.detail = detail
        super().__init__(detail)

    def __reduce__(self) -> tuple[type, tuple[list[float], float, str]]:
        """Pickle by the constructor's arguments (the error crosses process boundaries)."""
        return self.__class__, (self.position_mm, self.manipulability, self.detail)


class TrajectoryError(PlanningError):
    """The trajectory stage cannot build a motion (bad parameters, no fitting speed, ...)."""

    code = "trajectory_error"


class ValidationFailedError(PlanningError):
    """A plan failed validation and must never be streamed.

    Attributes:
        report: the :class:`planning.validation.ValidationReport` that failed (``to_dict()``).
    """

    code = "validation_failed"

    def __init__(self, message: str, report: object | None = None) -> None:
        self.report = report
        super().__init__(message)


class UnreadableDrawingError(PictureError):
    """The bytes are not a parseable SVG or DXF drawing (malformed XML, broken DXF structure)."""

    code = "unreadable_drawing"


class ForbiddenMarkupError(PictureError):
    """An SVG declares a DTD or XML entities (the billion-laughs family): refused unparsed."""

    code = "forbidden_markup"


class ExternalReferenceError(PictureError):
    """A drawing refers to another file or a URL (``<use href="a.svg#x">``, ``<image href=...>``,
    CSS ``@import``/``url(...)``, a DXF external reference); nothing outside the document is read."""

    code = "external_reference"


class DecompressedTooLargeError(ContourLimitError):
    """A compressed drawing (``.svgz``) inflates to more than the allowed size (a gzip bomb)."""

    code = "decompressed_too_large"


class DrawingTooDeepError(ContourLimitError):
    """Elements (SVG groups, ``<use>`` chains; DXF blocks inside blocks) nest deeper than allowed."""

    code = "drawing_too_deep"


class TooManyElementsError(ContourLimitError):
    """The drawing holds more elements than allowed once every ``<use>`` / INSERT is expanded."""

    code = "too_many_elements"


class UnknownLayerError(InvalidOptionsError):
    """The job selects a DXF layer the drawing does not have."""

    code = "unknown_layer"
