"""Answering with a model, serialised once.

A sync endpoint that returns a model makes FastAPI validate it again in a
second thread-pool hop; returning the serialised ``Response`` skips both (the
model was built, and so validated, by the endpoint). ``response_model`` on the
route still documents the shape.
"""

from __future__ import annotations

from fastapi import Response
from pydantic import BaseModel


def json_response(model: BaseModel, status_code: int = 200) -> Response:
    return Response(model.model_dump_json(), status_code=status_code, media_type="application/json")
