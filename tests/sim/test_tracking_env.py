"""The tracking worlds: Gymnasium contract, agent, rewards and termination, trail and plume models."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

# Below the skip: these need gymnasium.
from gymnasium.utils.env_checker import check_env  # noqa: E402

from sim.tracking import Plume, PlumeEnv, PlumeParams, TrailEnv, TrailParams, sample_trail  # noqa: E402
from sim.tracking.trail import compass_heading  # noqa: E402


@pytest.mark.parametrize("cls", [TrailEnv, PlumeEnv])
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_passes_gymnasium_env_checker(cls, render_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker's note that an env made without gym.make has no spec
        check_env(cls(render_mode=render_mode), skip_render_check=render_mode is None)


@pytest.mark.parametrize("env_id", ["teachd/Trail-v0", "teachd/Plume-v0"])
def test_registered_with_gymnasium(env_id):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (160, 160, 3) and obs.dtype == np.uint8


@pytest.mark.parametrize("cls", [TrailEnv, PlumeEnv])
def test_seeded_reset_and_steps_are_reproducible(cls):
    a, b = cls(), cls()
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    assert np.array_equal(oa, ob) and a.target == b.target
    for act in [0, 1, 1, 2, 2, 1, 0, 1]:
        ra, rb = a.step(act), b.step(act)
        assert np.array_equal(ra[0], rb[0]) and ra[1:4] == rb[1:4]


def test_actions_turn_45_degrees_and_advance_3():
    env = TrailEnv()
    env.reset(seed=0)
    x0, y0 = env.position
    env.step(1)  # straight: north
    assert env.heading == 0.0 and env.position == pytest.approx((x0, y0 + 3))
    env.step(2)  # right: north-east
    assert env.heading == pytest.approx(math.pi / 4)
    assert env.position == pytest.approx((x0 + 3 / math.sqrt(2), y0 + 3 + 3 / math.sqrt(2)))
    env.step(0)
    env.step(0)  # left twice: north-west
    assert env.heading == pytest.approx(7 * math.pi / 4)
    with pytest.raises(ValueError):
        env.step(3)


def test_reaching_the_target_terminates_with_the_reward():
    # A short trail with a fixed chord heading north ends at (0, chord), chord a little under 9.
    env = TrailEnv(params=TrailParams(length=9.0, heading=0.0))
    env.reset(seed=3)
    tx, ty = env.target
    assert tx == pytest.approx(0.0, abs=1e-9) and 8.0 < ty <= 9.0
    _obs, reward, terminated, truncated, info = env.step(1)
    assert (reward, terminated, truncated, info["is_success"]) == (0.0, False, False, False)
    _obs, reward, terminated, truncated, info = env.step(1)
    assert (reward, terminated, truncated, info["is_success"]) == (100.0, True, False, True)


def test_episode_is_truncated_after_max_steps_without_reward():
    env = TrailEnv(params=TrailParams(length=90.0, max_steps=5, heading=math.pi))  # target far south
    env.reset(seed=0)
    for t in range(1, 6):
        _, reward, terminated, truncated, info = env.step(1)  # walk north, away from it
        assert reward == 0.0 and not terminated and truncated == (t == 5) and info["steps"] == t


def test_target_box_is_the_reference_square_and_disc_is_euclidean():
    box, disc = TrailEnv(params=TrailParams(length=90.0)), TrailEnv(params=TrailParams(length=90.0),
                                                                     target_shape="disc")
    for env in (box, disc):
        env.reset(seed=0)
        x, y = env.position
        env._target = (x + 2.5, y + 3 + 2.5)  # a corner of the box after one step north: 3.54 away
    assert box.step(1)[2] is True
    assert disc.step(1)[2] is False


def test_set_params_and_reset_options_change_the_world():
    env = TrailEnv()
    env.reset(seed=0, options={"params": {"length": 10.0, "breaks": [(0.5, 0.6)]}})
    assert env.params.length == 10.0 and env.params.breaks == ((0.5, 0.6),)
    env.reset(seed=0)
    assert env.params.length == 10.0  # parameters persist until changed
    with pytest.raises(ValueError):
        env.set_params({"lenght": 3})


# -- trails ---------------------------------------------------------------------------------------------

def test_trail_has_its_arc_length_and_chord_heading():
    rng = np.random.default_rng(0)
    for heading in (0.3, -2.0, 3.0):
        t = sample_trail(TrailParams(length=50.0, heading=heading), rng)
        seg = np.diff(t.centre, axis=0)
        assert np.hypot(seg[:, 0], seg[:, 1]).sum() == pytest.approx(50.0, rel=1e-9)
        assert np.array_equal(t.start, [0.0, 0.0])
        assert compass_heading(t.end) == pytest.approx(heading)


def test_trail_heading_covers_the_compass():
    rng = np.random.default_rng(1)
    headings = [compass_heading(sample_trail(TrailParams(length=20.0), rng).end) for _ in range(400)]
    # Uniform on (-pi, pi): each quadrant gets about 100; 50 is > 5 sd below.
    counts = np.histogram(headings, bins=4, range=(-math.pi, math.pi))[0]
    assert counts.min() > 50


def test_trail_odour_is_the_gaussian_profile_and_breaks_are_silent():
    rng = np.random.default_rng(2)
    t = sample_trail(TrailParams(length=90.0, breaks=((0.5, 0.6),)), rng)
    n = len(t.centre)
    assert len(t.emitting) == n - (int(0.6 * n) - int(0.5 * n))
    on = t.centre[int(0.2 * n)]
    assert t.odour(*on) == pytest.approx(1.0)
    mid_break = t.centre[int(0.55 * n)]
    assert t.odour(*mid_break) < 0.05  # the nearest emitter is about 4.5 units away
    assert t.odour(*t.end) == pytest.approx(1.0)
    # The bucketed nearest-point search equals the k-d tree's answer everywhere.
    near = t.centre[::20] + rng.normal(0, 3, (len(t.centre[::20]), 2))
    pts = np.concatenate([rng.uniform(-100, 100, (3000, 2)), near])
    fast = np.array([t.odour(x, y) for x, y in pts])
    assert np.allclose(fast, t.odour_field(pts), atol=1e-12)
    assert t.odour(on[0] + 60, on[1] + 60) == 0.0 or t.odour_field(np.array([on + 60])) > 0


def test_trail_params_are_checked():
    with pytest.raises(ValueError):
        TrailParams(length=0)
    with pytest.raises(ValueError):
        TrailParams(breaks=((0.6, 0.5),))


# -- plumes ---------------------------------------------------------------------------------------------

def test_plume_benchmark_scales_match_the_reference():
    p = Plume(PlumeParams())
    assert p.lam == pytest.approx(7.996, abs=1e-3)
    assert p.drift == pytest.approx(0.125)
    assert p.base_rate == 20.0
    # On the downwind centreline the two exponentials nearly cancel: rate ~ 20 / distance.
    for y in (10.0, 40.0, 100.0):
        assert p.rate(0.0, -y) == pytest.approx(20.0 / y, rel=0.01)
    # Upwind both exponentials decay: 2 * exp(-10 (0.125 + 1/lam)).
    assert p.rate(0.0, 10.0) == pytest.approx(2.0 * math.exp(-10 * (0.125 + 1 / p.lam)))


def test_reference_downwind_extents():
    # spec 4.3 [run]: the 8 reference levels reach about 10, 25, 40, 55, 70, 85, 99, 114 downwind.
    p = Plume(PlumeParams())
    got = [p.downwind_extent(1.0 / (0.5 + 0.75 * k)) for k in range(8)]
    assert got == pytest.approx([10, 25, 40, 55, 70, 85, 99, 114], abs=1.0)


@pytest.mark.parametrize("heading", [0.0, 1.0, -2.5])
def test_plume_start_has_the_requested_rate_in_the_downwind_third(heading):
    p = Plume(PlumeParams(heading=heading))
    rng = np.random.default_rng(4)
    wx, wy = p.downwind
    for rate in (2.0, 0.5, 1 / 2.8, 0.174):
        u_max = p.downwind_extent(rate)
        for _ in range(20):
            x, y = p.sample_start(rate, rng)
            assert p.rate(x, y) == pytest.approx(rate, rel=1e-6)
            u = x * wx + y * wy
            assert u_max * 2 / 3 - 1e-9 <= u <= u_max + 1e-9


def test_plume_episode_length_is_three_start_distances_and_detections_are_poisson():
    env = PlumeEnv(params=PlumeParams(start_rate=0.5))
    env.reset(seed=5)
    assert env.max_steps == round(3 * math.hypot(*env.position))
    p = Plume(PlumeParams())
    rng = np.random.default_rng(0)
    counts = [p.detect(0.0, -10.0, rng) for _ in range(4000)]
    # Poisson with mean ~2: mean within 4 standard errors (sd of the mean = sqrt(2 / 4000) ~ 0.022).
    assert np.mean(counts) == pytest.approx(p.rate(0.0, -10.0), abs=0.09)
    assert np.var(counts) == pytest.approx(p.rate(0.0, -10.0), rel=0.15)
