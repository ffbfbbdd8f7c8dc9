"""A tiny cohort through a real daemon (``clients.cohort_bench``) equals the in-process run (``sim.cohort``).

Decisions are a pure function of config and transcript and the daemon's fit is the in-process one on the same
states, so trials, priors and configs must be equal exactly, not within a tolerance. Four students, a refit
after every two and one outlier each way, pomcp-robust with 64 particles and 40 simulations over 3 levels:
seconds per student (about 15 s of CPU in all, several minutes of wall time on a loaded machine).
"""

from __future__ import annotations

import argparse

import pytest

from clients import cohort_bench
from clients.bench import LOCAL_DAEMON, register_cohort_via_daemon
from clients.testing import local_server
from sim import cohort as cohorts
from sim.bench import cohort as cohort_cli
from sim.zoo.run import CAP_PER_LEVEL

COHORT = cohorts.Cohort(students=4, refit_every=2, levels=3, cap=3 * CAP_PER_LEVEL, outliers=1,
                        teacher_params={"particles": 64, "simulations": 40})


@pytest.fixture(scope="module")
def reference():
    return cohorts.run_cohort(COHORT, workers=1)


@pytest.fixture(scope="module")
def server():
    with local_server() as s:
        yield s


def test_a_cohort_fit_by_the_driver_through_the_daemon_equals_the_in_process_run_and_replays(reference, server):
    doc = cohort_bench.run_cohort_via_daemon(server.url, server.key, COHORT, reference, refit="driver")
    check = cohort_bench.cross_check(doc, reference, COHORT)
    assert check["differences"] == [] and check["compared"] == 4 + 2
    assert [s["prior"] for s in doc["students"]] == [s["prior"] for s in reference["students"]]
    assert doc["priors"] == reference["priors"] and len(doc["priors"]) == 2
    # students 1-2 started flat, 3-4 from version 1; the outliers from the last (2)
    assert [s["prior_version"] for s in doc["daemon"]["students"]] == [None, None, 1, 1]
    assert {o["prior_version"] for o in doc["daemon"]["outliers"]} == {2}
    assert cohort_cli.table(doc) == cohort_cli.table(reference)
    # student 1 (flat) after both refits and student 3 (version 1) after the second replay to what was stored
    replayed = cohort_bench.replay([doc["daemon"]["students"][i]["student_id"] for i in (0, 2)], server.db_url)
    assert [r["ok"] for r in replayed] == [True, True], replayed


def test_the_daemons_automatic_refit_equals_the_in_process_run_too(reference, server):
    """The daemon counts a student as finished when its teacher graduates it, and the benchmark teaches on until
    the true state is proficient: a refit that fires meanwhile still reads each student at its graduation, as the
    in-process run does, so the automatic refit's priors equal the in-process ones whenever it ran."""
    doc = cohort_bench.run_cohort_via_daemon(server.url, server.key, COHORT, reference, refit="auto")
    assert [s["prior_version"] for s in doc["daemon"]["students"]] == [None, None, 1, 1]
    check = cohort_bench.cross_check(doc, reference, COHORT)
    assert check["differences"] == [] and doc["priors"] == reference["priors"] and len(doc["priors"]) == 2
    assert any(s["graduated_at"] is not None and s["graduated_at"] < s["trials"] - 1
               for s in doc["daemon"]["students"]), "no student was taught on after its graduation: a weak check"


def test_a_fit_that_differs_is_reported_with_the_students_taught_under_a_version_that_differed(reference):
    doc = {"students": reference["students"], "outliers": reference["outliers"],
           "priors": [{**reference["priors"][0], "broad": 0.3}, {**reference["priors"][1], "broad": 0.3}],
           "daemon": {"flat_students": [], "fits": [{"version": 1, "after": 2, "fitted_at": "2026-01-01T00:00:02"},
                                                    {"version": 2, "after": 4, "fitted_at": "2026-01-01T00:00:05"}],
                      "students": [], "outliers": []}}
    other = {**reference["priors"][0], "broad": 0.3}
    teacher = {0: cohort_bench._teacher(COHORT, None), 1: cohort_bench._teacher(COHORT, other)}
    last = cohort_bench._teacher(COHORT, reference["priors"][1])
    for i, s in enumerate(reference["students"]):
        doc["daemon"]["students"].append({"student_id": f"s{i + 1}", "prior_version": None if i < 2 else 1,
                                          "teacher": teacher[0 if i < 2 else 1], "graduated_at": 7,
                                          "trials": s["prior"]["trials"],
                                          "archived_at": f"2026-01-01T00:00:0{2 * i + 1}"})
    doc["daemon"]["outliers"] = [{"prior_version": 2, "teacher": last} for _ in reference["outliers"]]
    diffs = cohort_bench.cross_check(doc, reference, COHORT)["differences"]
    fits = [d for d in diffs if d.startswith("prior version")]
    assert fits[0] == "prior version 1 differs from the in-process fit 0", diffs
    assert fits[1] == ("prior version 2 differs from the in-process fit 1: fit on students 3-4, taught under a "
                       "version that differed already"), diffs


def test_daemon_mode_is_registered_on_teachd_bench_cohort():
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="bench")
    cohort_cli.register(sub)
    register_cohort_via_daemon(sub)
    args = parser.parse_args(["cohort", "--daemon", "--refit", "driver", "--students", "4"])
    assert args.daemon == LOCAL_DAEMON and args.refit == "driver"
    assert parser.parse_args(["cohort", "--daemon", "http://h:1"]).daemon == "http://h:1"
    assert parser.parse_args(["cohort"]).daemon is None
