"""A rig a trial behind, through ``teachd rig``'s ``SubjectConfig(count_late=True)``, against a real daemon. The
rig's trials say which assignment they ran under (the client fills ``assignment_seq`` in): a trial run at the
level the teacher just left, before any trial ran under the new assignment, joins its own assignment's block
(the decision is made again over it); once the rig has run the new level, one more at the old level is ``late``
(kept as evidence), never ``off_level``."""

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
        a = rig.report({"subject_id": subject, "session_id": "s1", "trial_index": 3, "outcome": "success",
                        "level": level})  # the rig had not switched yet
        assert a.level == level + 1 and a.seq == 1  # decided again, over four trials
        rig.report({"subject_id": subject, "session_id": "s1", "trial_index": 4, "outcome": "success",
                    "level": level + 1})
        rig.report({"subject_id": subject, "session_id": "s1", "trial_index": 5, "outcome": "success",
                    "level": level})  # an old level again, after the new one ran
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {server.key}"}) as http:
            trials = http.get(f"/v1/students/{subject}/trials").json()["items"]
    assert [t["verdict"] for t in trials] == ["counted"] * 5 + ["late"]
    assert [t["assignment_seq"] for t in trials] == [0, 0, 0, 0, 1, 0]
    assert "kept as evidence" in trials[-1]["reason"]
