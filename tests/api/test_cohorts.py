"""Cohorts over HTTP, on every backend: create and confirm, list and archive; students that take the cohort's
config and its current prior (``prior_version``); the prior's fit, by hand and after every ``refit_every``
finished students; ``teachd replay`` of a cohort student before and after later refits.

Students are driven to graduation fast: POMCP over 3 levels with 64 particles and 50 simulations, posting
successes at the level assigned (about 20 trials each), or finished by archiving them (stopped by the trainer).
"""

from __future__ import annotations

import subprocess
import time
import uuid

from clients.testing import teachd_command

HTTP_TIMEOUT_S = 60.0
POMCP = {"name": "pomcp", "params": {"particles": 64, "simulations": 50}}
COHORT = {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": POMCP, "decide_every": 2}


def new_id(prefix: str) -> str:
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


def put_cohort(http, body: dict | None = None, **extra) -> str:
    cid = new_id("line")
    r = http.put(f"/v1/cohorts/{cid}", json={**(body or COHORT), **extra})
    assert r.status_code == 201, r.text
    return cid


def put_student(http, cid: str, **body) -> dict:
    sid = body.pop("sid", None) or new_id("m")
    r = http.put(f"/v1/students/{sid}", json={"cohort": cid, **body})
    assert r.status_code == 201, r.text
    return r.json()


def graduate(http, sid: str, limit: int = 300) -> int:
    """Post successes at the level assigned until the student graduates; the trials it took."""
    assignment = http.get(f"/v1/students/{sid}/assignment").json()
    for n in range(limit):
        if assignment["graduated"]:
            return n
        r = http.post(f"/v1/students/{sid}/trials", json={"trials": [
            {"trial_id": f"{sid}-{n}", "level": assignment["level"], "outcome": "success"}]})
        assert r.status_code == 200, r.text
        assignment = r.json()["assignment"]
    raise AssertionError(f"{sid} did not graduate in {limit} trials")


def post_successes(http, sid: str, n: int) -> None:
    for i in range(n):
        level = http.get(f"/v1/students/{sid}/assignment").json()["level"]
        r = http.post(f"/v1/students/{sid}/trials", json={"trials": [
            {"trial_id": f"{sid}-s{i}", "level": level, "outcome": "success"}]})
        assert r.status_code == 200 and not r.json()["assignment"]["graduated"], r.text


def wait_for_version(http, cid: str, version: int, timeout_s: float = 60.0) -> dict:
    """The cohort's prior once its current version is ``version`` (an automatic refit runs in the background)."""
    deadline = time.monotonic() + timeout_s
    while True:
        prior = http.get(f"/v1/cohorts/{cid}/prior").json()
        if (prior["current"] or {}).get("version") == version:
            return prior
        assert time.monotonic() < deadline, f"no prior version {version} within {timeout_s} s: {prior}"
        time.sleep(0.1)


def replay(server, sid: str) -> subprocess.CompletedProcess:
    return subprocess.run([*teachd_command(), "replay", sid, "--db", server.db_url], capture_output=True,
                          text=True, timeout=120, check=False)


def test_a_cohort_is_created_then_confirmed_and_another_body_is_409(http):
    cid = new_id("line")
    first = http.put(f"/v1/cohorts/{cid}", json={**COHORT, "metadata": {"species": "mouse"}})
    assert first.status_code == 201, first.text
    c = first.json()
    assert c["teacher"]["params"]["particles"] == 64 and "eps_prior" in c["teacher"]["params"]  # resolved
    assert (c["refit_every"], c["students"], c["finished"], c["prior_version"]) == (5, 0, 0, None)
    again = http.put(f"/v1/cohorts/{cid}", json={**COHORT, "metadata": {"species": "mouse"}})
    assert again.status_code == 200 and again.json() == c
    other = http.put(f"/v1/cohorts/{cid}", json={**COHORT, "decide_every": 3, "metadata": {"species": "mouse"}})
    assert other.status_code == 409 and other.json()["code"] == "cohort-exists", other.text
    assert "config" in other.json()["detail"]
    prior = {"params": ["eps"], "components": [{"weight": 1, "mean": [0], "sd": [1]}]}
    given = http.put(f"/v1/cohorts/{new_id('line')}", json={**COHORT, "teacher": {"name": "pomcp",
                                                                                  "params": {"prior": prior}}})
    assert given.status_code == 422 and "learned" in given.json()["detail"], given.text
    assert http.get(f"/v1/cohorts/{new_id('none')}").status_code == 404


def test_a_cohort_whose_flat_prior_the_fit_cannot_divide_out_is_refused(http):
    # pomcp-robust's lapse_zero puts a point mass at no lapse in the flat prior: the fit's importance weights
    # (1 / the flat density) would be wrong, so such a cohort is refused before any student learns from it
    body = {**COHORT, "teacher": {"name": "pomcp-robust", "params": {"particles": 64, "lapse_zero": 0.5}}}
    cid = new_id("zero")
    refused = http.put(f"/v1/cohorts/{cid}", json=body)
    assert refused.status_code == 422 and "lapse_zero" in refused.json()["detail"], refused.text
    assert http.get(f"/v1/cohorts/{cid}").status_code == 404  # nothing was stored
    body["teacher"]["params"]["lapse_zero"] = 0.0
    assert http.put(f"/v1/cohorts/{cid}", json=body).status_code == 201


def test_cohorts_are_listed_by_page_and_an_archived_one_takes_no_new_student(http):
    prefix = new_id("page")
    ids = [f"{prefix}-{i}" for i in range(3)]
    for cid in ids:
        assert http.put(f"/v1/cohorts/{cid}", json=COHORT).status_code == 201
    seen, after = [], None
    while True:
        page = http.get("/v1/cohorts", params={"limit": 2, **({"after": after} if after else {})}).json()
        seen += [c["cohort_id"] for c in page["items"]]
        after = page["next_after"]
        if after is None:
            break
    assert [c for c in seen if c.startswith(prefix)] == ids
    archived = http.post(f"/v1/cohorts/{ids[1]}/archive").json()
    assert archived["archived"] and http.post(f"/v1/cohorts/{ids[1]}/archive").json() == archived  # idempotent
    listed = {c["cohort_id"] for c in http.get("/v1/cohorts", params={"limit": 500}).json()["items"]}
    assert ids[1] not in listed and ids[0] in listed
    everything = http.get("/v1/cohorts", params={"limit": 500, "archived": "true"}).json()["items"]
    assert ids[1] in {c["cohort_id"] for c in everything}
    refused = http.put(f"/v1/students/{new_id('m')}", json={"cohort": ids[1]})
    assert refused.status_code == 409 and refused.json()["code"] == "archived" and "unarchive" in refused.text
    assert not http.post(f"/v1/cohorts/{ids[1]}/unarchive").json()["archived"]
    put_student(http, ids[1])


def test_a_student_in_a_cohort_takes_its_config_and_must_agree_with_it(http):
    cid = put_cohort(http)
    cohort = http.get(f"/v1/cohorts/{cid}").json()
    s = put_student(http, cid, seed=11, metadata={"animal": "m-1"})
    assert (s["cohort"], s["prior_version"], s["seed"], s["metadata"]) == (cid, None, 11, {"animal": "m-1"})
    assert (s["curriculum"], s["teacher"], s["decide_every"]) == (cohort["curriculum"], cohort["teacher"], 2)
    same = put_student(http, cid, curriculum=COHORT["curriculum"], teacher=POMCP, decide_every=2)  # agrees: fine
    assert same["teacher"] == cohort["teacher"]
    differs = http.put(f"/v1/students/{new_id('m')}", json={"cohort": cid, "decide_every": 5})
    assert differs.status_code == 409 and differs.json()["code"] == "cohort-config", differs.text
    assert "decide_every" in differs.json()["detail"]
    assert http.put(f"/v1/students/{new_id('m')}", json={"cohort": new_id("none")}).status_code == 404
    bare = http.put(f"/v1/students/{new_id('m')}", json={"seed": 1})
    assert bare.status_code == 422 and "cohort" in bare.text
    assert [x["student_id"] for x in http.get("/v1/students", params={"cohort": cid}).json()["items"]] == sorted(
        [s["student_id"], same["student_id"]])
    roster = http.get("/v1/roster", params={"cohort": cid}).json()["items"]
    assert sorted(e["student_id"] for e in roster) == sorted([s["student_id"], same["student_id"]])
    assert {e["cohort"] for e in roster} == {cid}


def test_the_fit_is_refused_with_too_few_finished_students_or_no_belief(http):
    cid = put_cohort(http)
    s = put_student(http, cid)
    graduate(http, s["student_id"])
    refused = http.post(f"/v1/cohorts/{cid}/prior/fit")
    assert refused.status_code == 409 and refused.json()["code"] == "too-few-finished", refused.text
    assert "at least 2" in refused.json()["detail"]
    assert http.get(f"/v1/cohorts/{cid}/prior").json() == {"cohort_id": cid, "current": None, "prior": None,
                                                           "fit_on": [], "history": []}
    adaptive = put_cohort(http, {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": {"name": "adaptive"}})
    refused = http.post(f"/v1/cohorts/{adaptive}/prior/fit")
    assert refused.status_code == 409 and refused.json()["code"] == "no-belief", refused.text


def test_a_refit_after_every_k_finished_and_students_keep_the_prior_they_started_from(http, server):
    cid = put_cohort(http, refit_every=2)
    first = [put_student(http, cid)["student_id"] for _ in range(3)]
    graduated_after = graduate(http, first[0])
    http.post(f"/v1/students/{first[1]}/trials", json={"trials": [{"trial_id": "t1", "level": 1,
                                                                    "outcome": "failure"}]})
    assert http.post(f"/v1/students/{first[1]}/archive").status_code == 200  # stopped by the trainer: finished
    v1 = wait_for_version(http, cid, 1)
    assert v1["current"]["trigger"] == "auto" and v1["current"]["students"] == 2
    assert sorted(f["student_id"] for f in v1["fit_on"]) == sorted(first[:2])
    # Each belief was read after every trial its student had: all of the graduate's, the archived one's one.
    assert {f["student_id"]: f["trials"] for f in v1["fit_on"]} == {first[0]: graduated_after, first[1]: 1}
    summary = v1["current"]["summary"]
    assert set(summary) == {"eps", "lr"} and 0.0 <= summary["lr"]["q05"] <= summary["lr"]["q95"] <= 1.0
    assert -5.0 <= summary["eps"]["q05"] <= summary["eps"]["mean"] <= summary["eps"]["q95"] <= 5.0

    # A student created now starts from version 1: in its stored config, and recorded.
    body = {"cohort": cid, "seed": 5, "metadata": {"animal": "late"}}
    sid = new_id("m")
    created = http.put(f"/v1/students/{sid}", json=body).json()
    assert created["prior_version"] == 1 and created["teacher"]["params"]["prior"] == v1["prior"]
    post_successes(http, sid, 4)  # two decisions (too few to graduate): a transcript to replay
    done = replay(server, sid)
    assert done.returncode == 0 and "ok" in done.stdout, done.stdout + done.stderr

    # A refit by hand: version 2. The student keeps version 1; the same PUT again still confirms it.
    fitted = http.post(f"/v1/cohorts/{cid}/prior/fit")
    assert fitted.status_code == 201 and fitted.json()["version"] == 2 and fitted.json()["trigger"].startswith("api:")
    again = http.put(f"/v1/students/{sid}", json=body)
    assert again.status_code == 200, again.text
    assert again.json()["prior_version"] == 1 and again.json()["teacher"] == created["teacher"]
    assert http.put(f"/v1/students/{sid}", json={**body, "seed": 6}).status_code == 409
    done = replay(server, sid)
    assert done.returncode == 0 and "ok" in done.stdout, done.stdout + done.stderr
    newer = put_student(http, cid)  # (version 2 was fit on the same students as 1: the same prior, another version)
    assert newer["prior_version"] == 2
    assert newer["teacher"]["params"]["prior"] == http.get(f"/v1/cohorts/{cid}/prior").json()["prior"]

    # Two more finished, not fit on yet (the third of the first students, and the newer one): version 3.
    graduate(http, first[2])
    http.post(f"/v1/students/{newer['student_id']}/archive")
    history = wait_for_version(http, cid, 3)["history"]
    assert [(v["version"], v["trigger"][:4], v["students"]) for v in history] == [(1, "auto", 2), (2, "api:", 2),
                                                                                    (3, "auto", 4)]
    assert http.get(f"/v1/cohorts/{cid}").json()["prior_version"] == 3
    done = replay(server, sid)  # after both later refits, the student replays as stored
    assert done.returncode == 0 and "ok" in done.stdout, done.stdout + done.stderr


def test_teachd_cohort_fit_and_show(http, server):
    cid = put_cohort(http, refit_every=0)
    for _ in range(2):
        s = put_student(http, cid)["student_id"]
        http.post(f"/v1/students/{s}/archive")
    assert http.get(f"/v1/cohorts/{cid}/prior").json()["current"] is None  # refit_every 0: only when asked
    tenant = "test"
    fit = subprocess.run([*teachd_command(), "cohort", "fit", cid, "--tenant", tenant, "--db", server.db_url],
                         capture_output=True, text=True, timeout=120, check=False)
    assert fit.returncode == 0 and "prior version 1, fit on 2 students" in fit.stdout, fit.stdout + fit.stderr
    show = subprocess.run([*teachd_command(), "cohort", "show", cid, "--tenant", tenant, "--db", server.db_url],
                          capture_output=True, text=True, timeout=120, check=False)
    assert show.returncode == 0 and "v1" in show.stdout and "cli" in show.stdout, show.stdout + show.stderr
    assert show.stdout.count("(archived after trial 0)") == 2, show.stdout  # where each belief was read
    assert http.get(f"/v1/cohorts/{cid}/prior").json()["current"]["trigger"] == "cli"
    missing = subprocess.run([*teachd_command(), "cohort", "show", new_id("none"), "--tenant", tenant, "--db",
                              server.db_url], capture_output=True, text=True, timeout=120, check=False)
    assert missing.returncode == 2 and "PUT /v1/cohorts/" in missing.stderr


def test_compare_groups_by_cohort(http):
    cid = put_cohort(http)
    for _ in range(2):
        graduate(http, put_student(http, cid)["student_id"])
    groups = http.get("/v1/compare", params={"cohorts": "true"}).json()["items"]
    mine = [g for g in groups if g["name"] == f"cohort {cid}"]
    assert mine and mine[0]["students"] == 2 and mine[0]["graduated"] and mine[0]["group"]


def teach(http, sid: str, extra: int) -> list[dict]:
    """Successes at the level assigned, one post each, until the student graduates, then ``extra`` more at the final
    level (a rig keeping a graduated animal on): the trials posted, in order."""
    posted, assignment = [], http.get(f"/v1/students/{sid}/assignment").json()
    while not assignment["graduated"] or extra:
        if assignment["graduated"]:
            extra -= 1
        trial = {"trial_id": f"t{len(posted)}", "level": assignment["level"], "outcome": "success"}
        r = http.post(f"/v1/students/{sid}/trials", json={"trials": [trial]})
        assert r.status_code == 200, r.text
        assignment = r.json()["assignment"]
        posted.append(trial)
        assert len(posted) < 300, f"{sid} did not graduate in 300 trials"
    return posted


def test_a_prior_is_a_function_of_the_transcripts_whenever_the_fit_runs(http):
    """Two cohorts, the same students (seeds) and transcripts, taught with other timings: in one the automatic refit
    races trials posted to its graduates after their graduation; in the other one student's whole transcript goes
    in one post (its graduation mid-batch, decisions after it: its belief there is replayed, not kept from the
    live step), the other is taught on and archived, and the fit comes by hand at the end. Each belief is read at
    the student's graduation, so the priors are equal, float for float."""
    raced, later = new_id("raced"), new_id("later")
    assert http.put(f"/v1/cohorts/{raced}", json={**COHORT, "refit_every": 2}).status_code == 201
    assert http.put(f"/v1/cohorts/{later}", json={**COHORT, "refit_every": 0}).status_code == 201
    transcripts = {}
    for name, seed in (("a", 21), ("b", 22)):
        sid = put_student(http, raced, sid=f"{raced}-{name}", seed=seed)["student_id"]
        transcripts[name] = teach(http, sid, extra=6)  # the refit fires at b's graduation, while b goes on
    a = put_student(http, later, sid=f"{later}-a", seed=21)["student_id"]
    r = http.post(f"/v1/students/{a}/trials", json={"trials": transcripts["a"]})
    assert r.status_code == 200, r.text
    assert http.get(f"/v1/students/{a}/assignment", params={"wait": 30}).json()["graduated"]
    b = put_student(http, later, sid=f"{later}-b", seed=22)["student_id"]
    assert teach(http, b, extra=6) == transcripts["b"]
    assert http.post(f"/v1/students/{b}/archive").status_code == 200  # graduated, taught on, archived: its graduation
    fitted = http.post(f"/v1/cohorts/{later}/prior/fit")
    assert fitted.status_code == 201, fitted.text

    auto, by_hand = wait_for_version(http, raced, 1), http.get(f"/v1/cohorts/{later}/prior").json()
    assert auto["current"]["trigger"] == "auto" and auto["prior"] == by_hand["prior"]
    assert auto["current"]["summary"] == by_hand["current"]["summary"]
    strip = lambda fit_on: [{k: v for k, v in f.items() if k != "student_id"} for f in fit_on]  # noqa: E731
    assert strip(auto["fit_on"]) == strip(by_hand["fit_on"])
    for f, name in zip(auto["fit_on"], "ab", strict=True):
        assert f["finished"] == "graduated" and f["trials"] == len(transcripts[name]) - 6  # not its last trial
        decisions = http.get(f"/v1/students/{f['student_id']}/decisions", params={"limit": 500}).json()["items"]
        graduation = next(d for d in decisions if d["action"] == "graduate")
        assert (f["decision_seq"], f["trials"]) == (graduation["seq"], graduation["trial_count"])
    # Fit again by hand later: the same prior (now from the kept beliefs), another version.
    again = http.post(f"/v1/cohorts/{later}/prior/fit")
    assert again.status_code == 201 and http.get(f"/v1/cohorts/{later}/prior").json()["prior"] == by_hand["prior"]
