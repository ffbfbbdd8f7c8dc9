"""The OpenAPI document: FastAPI's, with every error response as problem+json.

``openapi.yaml`` at the repository root is ``render_yaml(create_app())``; a test
keeps them equal and ``make openapi`` regenerates the file.
"""

from __future__ import annotations

from typing import Any

import yaml
from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from .deps import BEARER_SCHEME
from .problems import MEDIA_TYPE
from .routers import trials
from .schemas.common import Problem
from .schemas.trials import TrialBatch, TrialsPostedPublic

_PROBLEM_REF = {"$ref": "#/components/schemas/Problem"}
_DESCRIPTIONS = {
    "400": "the body is not parseable", "401": "no key, or an unknown or revoked one",
    "403": "the key's scope does not allow this (code insufficient-scope): read < write < admin",
    "404": "no such student (or cohort) for this key's tenant", "409": "contradicts what is stored",
    "413": "the body is too large",
    "415": "the body is not sent as UTF-8 JSON: send it with Content-Type: application/json",
    "422": "invalid input: the problem's errors name each field",
    "503": ("database trouble, retry after Retry-After: code database-unavailable (busy, locked or "
            "unreachable: nothing was written) or outcome-unknown (the connection failed during a write, which "
            "may be stored: retry with the same trial ids)"),
}


def _errors_for(path: str, method: str, secured: bool) -> list[str]:
    codes = ["422", "503"] if path.startswith("/v1/") else []
    if secured:
        codes += ["401", "403"]
    named = "{student_id}" in path or "{cohort_id}" in path
    if named:
        codes.append("404")
    if method in ("put", "post", "delete") and named:
        codes.append("409")
    if method in ("put", "post", "patch"):
        codes += ["400", "413", "415"]
    return sorted(set(codes))


def build(app: FastAPI) -> dict[str, Any]:
    doc = get_openapi(title=app.title, version=app.version, summary=app.summary, description=app.description,
                      routes=app.routes)
    components = doc.setdefault("components", {})
    components["securitySchemes"] = {BEARER_SCHEME: {
        "type": "http", "scheme": "bearer", "description": "an API key: `teachd keys create --tenant NAME`"}}
    schemas = components.setdefault("schemas", {})
    schemas.pop("HTTPValidationError", None)
    schemas.pop("ValidationError", None)
    doc.setdefault("paths", {}).setdefault(trials.PATH, {})["post"] = dict(trials.OPERATION)
    for model in (Problem, TrialBatch, TrialsPostedPublic):  # the problem document; the Starlette route's schemas
        schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
        schemas.update(schema.pop("$defs", {}))
        schemas[model.__name__] = schema
    for path, item in doc.get("paths", {}).items():
        for method, op in item.items():
            responses = op.setdefault("responses", {})
            secured = path.startswith("/v1/")
            if secured:
                op["security"] = [{BEARER_SCHEME: []}]
            for code in _errors_for(path, method, secured):
                responses[code] = {"description": _DESCRIPTIONS[code],
                                   "content": {MEDIA_TYPE: {"schema": _PROBLEM_REF}}}
            for code, response in responses.items():
                if code.startswith(("4", "5")):
                    response["content"] = {MEDIA_TYPE: {"schema": _PROBLEM_REF}}
    return doc


def install_openapi(app: FastAPI) -> None:
    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = build(app)
        return app.openapi_schema
    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to customise the document


def render_yaml(app: FastAPI) -> str:
    return yaml.safe_dump(app.openapi(), sort_keys=False, allow_unicode=True, width=120)
