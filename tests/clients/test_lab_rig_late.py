"""A rig a trial behind, through ``teachd rig``'s ``SubjectConfig(count_late=True)``, against a real daemon: the
trial run at the level the teacher just left comes back ``late`` (kept as evidence), not ``off_level``."""

from __future__ import annotations

import uuid

import httpx

from clients.lab_rig import Rig, Spool, SubjectConfig
from clients.lab_rig import daemon as rig_daemon
from clients.testing import local_server


def test_a_rig_one_trial_behind_has_its_trial_kept_as_late(tmp_path):
    assert "count_late" not in SubjectConfig.discrete(3).body()  # an older daemon takes the body as before
    config = SubjectConfig.discrete(3, teacher="incremental", params={"tau": 0.4}, count_late=True)
    assert config.body()["count_late"] is True
    subject = f"m-{uuid.uuid4().hex[:6]}"
    with local_server() as server, Rig(rig_daemon.make_client(server.url, server.key),
                                       Spool(tmp_path / "spool.sqlite"), config) as rig:
        level = rig.start(subject).level
        for i in range(3):  # three successes: EMA 0.488 > tau, the teacher moves the subject up
            a = rig.report({"subject_id": subject, "session_id": "s1", "trial_index": i, "outcome": "success",
                            "level": level})
        assert a.level == level + 1
        rig.report({"subject_id": subject, "session_id": "s1", "trial_index": 3, "outcome": "success",
                    "level": level})  # the rig had not switched yet
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as http:
            trials = http.get(f"/v1/students/{subject}/trials").json()["items"]
    assert [t["verdict"] for t in trials] == ["counted"] * 3 + ["late"]
    assert "kept as evidence" in trials[-1]["reason"]
