"""What a rig is told with an assignment: the level's task parameters and when it applies; configs without them
serialise, and hash, as before."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from server.store.records import sha256_of
from server.teaching.config import Delivery
from server.teaching.curriculum import DiscreteCurriculum
from server.teaching.engine import Engine, StudentConfig, TeacherSpec, TrialObservation, resolve_config

LEVEL_PARAMS = [{"contrast": 1.0, "reward_ul": 3.0}, {"contrast": 0.5, "reward_ul": 2.5},
                {"contrast": 0.25, "reward_ul": 2.0}]


def config(**extra) -> StudentConfig:
    curriculum = extra.pop("curriculum", DiscreteCurriculum(levels=3))
    return resolve_config(StudentConfig(curriculum=curriculum, teacher=TeacherSpec(name="incremental"), seed=1,
                                        **extra))


def test_a_config_without_level_params_or_applies_serialises_as_before():
    dumped = config().model_dump(mode="json")
    # The keys a config had before these settings existed: its hash (config_sha256) is unchanged.
    assert set(dumped) == {"curriculum", "teacher", "estimator", "decide_every", "count_omission", "count_abort",
                           "seed"}
    assert dumped["curriculum"] == {"kind": "discrete", "levels": 3}
    assert StudentConfig.model_validate(dumped) == config()


def test_level_params_and_applies_are_part_of_the_config_and_its_hash():
    plain = config().model_dump(mode="json")
    with_params = config(curriculum=DiscreteCurriculum(levels=3, params=LEVEL_PARAMS)).model_dump(mode="json")
    now = config(applies="now").model_dump(mode="json")
    assert with_params["curriculum"]["params"] == LEVEL_PARAMS and now["applies"] == "now"
    assert len({sha256_of(plain), sha256_of(with_params), sha256_of(now)}) == 3
    assert StudentConfig.model_validate(with_params).model_dump(mode="json") == with_params


def test_the_delivery_gives_each_level_its_params():
    e = Engine(config(curriculum=DiscreteCurriculum(levels=3, params=LEVEL_PARAMS), applies="next_session"))
    assert e.delivery.applies == "next_session"
    _, state = e.start()
    assert e.delivery.params_of(state["level"]) == LEVEL_PARAMS[0]
    for _ in range(20):
        state = e.observe(state, [TrialObservation(state["level"], "success")]).state
    assert state["level"] == 3 and e.delivery.params_of(3) == LEVEL_PARAMS[2]
    assert Delivery.of_config(config().model_dump(mode="json")) == Delivery(None, "next_trial")


def test_the_level_params_must_be_one_object_per_level():
    with pytest.raises(ValidationError, match="2 objects for 3 levels"):
        DiscreteCurriculum(levels=3, params=LEVEL_PARAMS[:2])
    with pytest.raises(ValidationError, match=r"params\.1"):
        DiscreteCurriculum.model_validate_json('{"levels": 2, "params": [{}, 0.5]}')
    with pytest.raises(ValidationError, match="applies"):
        StudentConfig(curriculum=DiscreteCurriculum(levels=3), teacher=TeacherSpec(name="final"), seed=1,
                      applies="tomorrow")
