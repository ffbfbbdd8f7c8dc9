"""The PPO tracker's contract: what a curriculum env must provide, said where help() shows it, and an
ImportError that names the rl extra where it is missing."""

from __future__ import annotations

import os
import pydoc
import subprocess
import sys
from pathlib import Path

import pytest

from clients.ppo_tracker import CurriculumEnv, LevelCurriculum

ROOT = Path(__file__).resolve().parents[2]


def test_help_shows_the_classes_own_docstrings_and_the_contract():
    pytest.importorskip("stable_baselines3")
    from clients.ppo_tracker import CurriculumWrapper, TeacherCallback

    wrapper, callback = pydoc.render_doc(CurriculumWrapper), pydoc.render_doc(TeacherCallback)
    assert "A curriculum env taught by teachd" in wrapper and "CurriculumEnv" in wrapper
    assert "An SB3 callback that lets teachd set the level" in callback and "LevelQueue" in callback
    assert "env: 'Any', curriculum: 'LevelCurriculum'" in wrapper


def test_the_tracking_worlds_fit_the_contract_and_an_env_without_set_params_is_refused():
    gym = pytest.importorskip("gymnasium")
    from clients.ppo_tracker import CurriculumWrapper
    from sim.tracking import PlumeEnv, TrailEnv, trail_curriculum

    assert isinstance(TrailEnv(), CurriculumEnv) and isinstance(PlumeEnv(), CurriculumEnv)
    assert isinstance(trail_curriculum(), LevelCurriculum)

    class Plain(gym.Env):
        observation_space = action_space = gym.spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            return 0, {}

        def step(self, action):
            return 0, 0.0, True, False, {"is_success": True}

    with pytest.raises(TypeError, match=r"Plain cannot be taught: a curriculum env has set_params"):
        CurriculumWrapper(Plain(), trail_curriculum())


def test_without_the_rl_extra_the_rl_pieces_say_what_to_install(tmp_path):
    for name in ("gymnasium", "stable_baselines3", "torch"):  # as if not installed
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text(f"raise ModuleNotFoundError(\"No module named '{name}'\")\n")
    program = (
        "import clients.ppo_tracker as t\n"
        "assert t.OutcomePoster and t.HttpLink and t.CurriculumEnv\n"  # the rest works without the extra
        "for name in ('CurriculumWrapper', 'TeacherCallback', 'Tracker'):\n"
        "    try:\n"
        "        getattr(t, name)\n"
        "    except ImportError as exc:\n"
        "        print(name, exc)\n"
        "    else:\n"
        "        raise SystemExit(name + ' imported')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, env=env, timeout=60,
                          check=False)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert len(lines) == 3 and all("from the rl extra: pip install 'teachd[rl]'" in line for line in lines)
    assert lines[0].startswith("CurriculumWrapper clients.ppo_tracker.CurriculumWrapper needs gymnasium")
