"""schemathesis hooks for teachd (tests/api/schemathesis.toml): one check more, for every operation."""

from __future__ import annotations

import schemathesis

#: Refusals by rules beyond any JSON Schema keyword (across fields, of the stored student, of free-form JSON's
#: bounds): the only ones a schema-valid request may meet in request validation.
BEYOND_THE_SCHEMA = {"value_error", "assertion_error", "json_too_deep", "json_too_large", "json_too_many_members",
                     "ended_before_started"}  # a trial's ended_at before its started_at: across two fields


@schemathesis.check
def refused_only_by_a_rule_beyond_the_schema(ctx, response, case):
    """A schema-valid request refused with 422 met a rule the schema cannot say: one of the stored student (the
    service's problem, which lists no ``errors``) or a validator's own (``BEYOND_THE_SCHEMA``). A type, range,
    pattern, length or required field refused in validation means the OpenAPI schema is looser than the server."""
    meta = case.meta
    if meta is None or not meta.generation.mode.is_positive or response.status_code != 422:
        return None
    loose = [e for e in response.json().get("errors") or [] if e.get("type") not in BEYOND_THE_SCHEMA]
    if loose:
        where = ", ".join(f"{'.'.join(e['loc'])} ({e['type']}: {e['msg']})" for e in loose[:3])
        raise AssertionError(f"schema-valid data refused by the server's validation: {where}; the OpenAPI schema "
                             "is looser than the server")
    return None
