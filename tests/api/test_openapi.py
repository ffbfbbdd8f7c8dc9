"""The HTTP contract: openapi.yaml is what the app serves, and the live daemon keeps to it (schemathesis)."""

from __future__ import annotations

import os
from pathlib import Path

import httpx
import pytest
import schemathesis
from schemathesis import GenerationMode
from schemathesis.core.parameters import ParameterLocation
from schemathesis.specs.openapi import checks as openapi_checks

from server.api.app import create_app
from server.api.openapi import render_yaml
from tests.store.backends import BACKENDS

from .conftest import serve

OPENAPI = Path(__file__).resolve().parents[2] / "openapi.yaml"
# Per operation: enough to find a 5xx or a shape that strays, bounded for the suite's time. Raise it for a deeper
# search: TEACHD_SCHEMATHESIS_EXAMPLES=500 make test PYTEST_ARGS=tests/api/test_openapi.py
EXAMPLES = int(os.environ.get("TEACHD_SCHEMATHESIS_EXAMPLES", "25"))


def test_openapi_yaml_is_what_the_app_serves():
    assert OPENAPI.read_text() == render_yaml(create_app()), "openapi.yaml is stale: run `make openapi`"


def test_operation_ids_are_stable():
    import yaml

    doc = yaml.safe_load(OPENAPI.read_text())
    ids = sorted(op["operationId"] for item in doc["paths"].values() for op in item.values())
    assert ids == sorted(["put_student", "get_student", "list_students", "archive_student", "post_trials",
                          "list_trials", "get_assignment", "post_override", "post_block_end", "list_decisions",
                          "list_teachers",
                          "livez", "readyz", "metrics"])


@pytest.fixture(scope="module", params=BACKENDS)
def live(request):
    with serve(request.param) as server:
        # A few real students, so that generated ids sometimes hit one (schemathesis also finds them itself).
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as c:
            for sid in ("a", "m1", "0"):
                c.put(f"/v1/students/{sid}", json={"curriculum": {"kind": "discrete", "levels": 3},
                                                   "teacher": {"name": "adaptive"}})
        served = httpx.get(f"{server.url}/openapi.json").json()
        assert served == create_app().openapi()
        yield server


schema = schemathesis.openapi.from_path(OPENAPI)
# Under CI the examples are the same every run (a failure there is reproducible, never a flake); elsewhere they
# vary, so that every local run explores a little more.
schema.config.generation.update(max_examples=EXAMPLES, deterministic=bool(os.environ.get("CI")))


@schema.parametrize()
def test_the_daemon_keeps_to_its_contract(case, live):
    # Every response: no 5xx, a documented status and content type, a body matching its schema, headers as
    # documented, invalid input refused. Not checked: that every schema-valid body is accepted, because some
    # rules are the student's own and no schema can say them (a level within *this* student's curriculum,
    # parameters of *this* teacher), and those are refused with a 422 that names them.
    headers = {"Authorization": f"Bearer {live.key}"}
    component = case.meta.components.get(ParameterLocation.HEADER) if case.meta else None
    if component is not None and component.mode == GenerationMode.NEGATIVE:
        headers = {}  # a case that means to send invalid headers (no key, say): do not mend it
    case.call_and_validate(base_url=live.url, headers=headers,
                           excluded_checks=[openapi_checks.positive_data_acceptance])
