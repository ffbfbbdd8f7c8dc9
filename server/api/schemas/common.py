"""Shapes shared by every resource: problems (errors), identifiers, strict JSON values."""

from __future__ import annotations

import json
import re
from datetime import UTC, datetime
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, StringConstraints

ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$"
ID_DESCRIPTION = "1-128 characters: letters, digits and . _ : @ ~ + = - (starting with a letter or digit)"
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")


def _printable(value: str) -> str:
    if _CONTROL.search(value):
        raise ValueError("control characters are not allowed")
    return value


def _utc(value: datetime) -> datetime:
    """Aware UTC; a time without a zone is taken as UTC."""
    if value.tzinfo is None:
        value = value.replace(tzinfo=UTC)
    try:
        return value.astimezone(UTC)
    except OverflowError:
        raise ValueError("the time is outside the representable range once converted to UTC") from None


def strict_json(value: Any) -> Any:
    """Refuse what JSON cannot carry faithfully: NaN and infinities, lone surrogates."""
    try:
        json.dumps(value, allow_nan=False, ensure_ascii=False).encode("utf-8")
    except ValueError as exc:
        raise ValueError(f"not strict JSON: {exc}") from None
    return value


ClientId = Annotated[str, StringConstraints(pattern=ID_PATTERN), Field(description=ID_DESCRIPTION)]
Text = Annotated[str, AfterValidator(_printable), AfterValidator(strict_json)]
UtcDatetime = Annotated[datetime, AfterValidator(_utc)]
JsonObject = Annotated[dict[str, Any], AfterValidator(strict_json)]


class Problem(BaseModel):
    """An error, as RFC 9457 problem details (``application/problem+json``)."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(..., description="a URI reference naming the kind of problem: /problems/<code>")
    title: str = Field(..., description="the kind of problem in words")
    status: int = Field(..., description="the HTTP status")
    detail: str = Field(..., description="what was wrong in this request and what to do")
    code: str = Field(..., description="stable slug of the problem, for programs")
    instance: str | None = Field(None, description="the request path")
    errors: list[dict[str, Any]] | None = Field(None, description="validation errors: loc, msg, type")
