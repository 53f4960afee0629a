"""Base of the planner's settings models (pydantic): immutable, validated by field constraints.

Unknown keys, NaN/inf, ``true``/``false`` for a number and out-of-range values are refused.
Constructing a model (or ``model_validate``, e.g. a settings file) raises pydantic's
``ValidationError`` with each key's location; :meth:`SettingsModel.checked` and
:meth:`SettingsModel.with_` raise the model's planning error instead (a job's or a command line's
error code, e.g. ``invalid_options``), naming the key. ``model_copy(update=...)`` does not
validate: use ``with_``.
"""

from __future__ import annotations

from typing import Any, ClassVar, Self

from pydantic import BaseModel, ConfigDict, ValidationError, ValidationInfo, field_validator

from planning.errors import InvalidOptionsError, PlanningError


def describe_errors(exc: ValidationError, prefix: str = "") -> str:
    """One line per pydantic error: ``<prefix><key>: <message> (got <value>)``."""
    lines = []
    for err in exc.errors():
        key = ".".join(str(part) for part in err["loc"])
        got = f" (got {err['input']!r})" if err["type"] != "missing" and not isinstance(err["input"], dict) else ""
        where = (prefix + key).rstrip(".")
        lines.append(f"{where}: {err['msg']}{got}" if where else err["msg"])
    return "; ".join(lines)


class SettingsModel(BaseModel):
    """A planner settings model; ``invalid`` is the planning error :meth:`checked` raises."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)
    invalid: ClassVar[type[PlanningError]] = InvalidOptionsError

    @field_validator("*", mode="before")
    @classmethod
    def _no_booleans_for_numbers(cls, value: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        if isinstance(value, bool) and field is not None and field.annotation in (int, float):
            raise ValueError(f"must be a number, not {value!r}")  # pydantic would read it as 1 / 0
        return value

    @classmethod
    def checked(cls, **fields: Any) -> Self:
        """Validated settings; a bad key or value raises ``cls.invalid`` naming it."""
        try:
            return cls(**fields)
        except ValidationError as exc:
            raise cls.invalid(f"invalid {cls.__name__}: {describe_errors(exc)}") from None

    def with_(self, **changes: Any) -> Self:
        """A validated copy with ``changes`` (raises ``self.invalid``)."""
        return self.checked(**{**self.model_dump(), **changes})
