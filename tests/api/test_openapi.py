"""The HTTP contract: openapi.yaml is what the app serves (that the live daemon keeps to it: test_schemathesis)."""

from __future__ import annotations

from pathlib import Path

from server.api.app import create_app
from server.api.openapi import render_yaml

OPENAPI = Path(__file__).resolve().parents[2] / "openapi.yaml"


def test_openapi_yaml_is_what_the_app_serves():
    assert OPENAPI.read_text() == render_yaml(create_app()), "openapi.yaml is stale: run `make openapi`"


def test_operation_ids_are_stable():
    import yaml

    doc = yaml.safe_load(OPENAPI.read_text())
    ids = sorted(op["operationId"] for item in doc["paths"].values() for op in item.values())
    assert ids == sorted(["put_student", "get_student", "list_students", "archive_student", "post_trials",
                          "list_trials", "get_assignment", "get_engine", "post_override", "post_block_end",
                          "list_decisions",
                          "list_teachers", "void_trial", "unarchive_student", "list_sessions", "export_trials",
                          "get_roster", "get_activity", "get_compare", "put_cohort", "get_cohort", "list_cohorts",
                          "archive_cohort", "unarchive_cohort", "get_cohort_prior", "fit_cohort_prior",
                          "livez", "readyz", "metrics"])
