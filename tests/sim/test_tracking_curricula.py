"""Tracking curricula: the thesis's and the reference's schedules, continuous difficulty."""

from __future__ import annotations

import pytest

pytest.importorskip("gymnasium")

from sim.tracking import plume_curriculum, trail_curriculum
from sim.tracking.curricula import make_curriculum


def test_trail_schedules():
    thesis = trail_curriculum()
    assert [p.length for p in thesis.levels] == [10, 30, 50, 70, 90]
    assert all(p.breaks == ((0.5, 0.6),) for p in thesis.levels)
    assert all((p.width, p.diff_rate, p.radius, p.max_steps) == (5, 0.02, 70, 200) for p in thesis.levels)
    ref = trail_curriculum("reference")
    assert ref.n_levels == 6 and ref.params(6).length == 100 and ref.params(6).breaks == ((0.5, 0.63),)
    assert thesis.tau == 0.95


def test_plume_schedules():
    thesis = plume_curriculum()
    assert thesis.n_levels == 24
    assert [p.start_rate for p in thesis.levels] == pytest.approx([1 / (0.5 + 0.1 * k) for k in range(24)])
    ref = plume_curriculum("reference")
    assert [round(p.start_rate, 3) for p in ref.levels] == [2.0, 0.8, 0.5, 0.364, 0.286, 0.235, 0.2, 0.174]
    assert thesis.tau == 0.9 and all(p.wind_speed == 5 and p.length_scale == 20 for p in ref.levels)


def test_continuous_difficulty_spans_the_levels():
    t = trail_curriculum()
    assert t.at(0.0).length == 10 and t.at(1.0).length == 90 and t.at(0.5).length == 50
    p = plume_curriculum()
    assert p.at(0.0).start_rate == pytest.approx(2.0) and p.at(1.0).start_rate == pytest.approx(1 / 2.8)
    rates = [p.at(x / 10).start_rate for x in range(11)]
    assert rates == sorted(rates, reverse=True)  # harder = lower start rate


def test_bad_levels_and_names_are_refused():
    t = trail_curriculum()
    for bad in (0, 6):
        with pytest.raises(ValueError):
            t.params(bad)
    with pytest.raises(ValueError):
        t.at(1.5)
    with pytest.raises(ValueError):
        make_curriculum("maze")
    with pytest.raises(ValueError):
        trail_curriculum("nope")


def test_continuous_grid_maps_daemon_levels_to_difficulty():
    from sim.tracking.curricula import ContinuousGrid

    grid = ContinuousGrid(trail_curriculum(), resolution=0.01, increment=0.1)
    assert grid.n_levels == 100 and grid.tau == 0.95
    assert grid.params(100).length == 90 and grid.params(50).length == 50
    assert grid.daemon_curriculum() == {"kind": "continuous", "low": 0.0, "high": 1.0, "resolution": 0.01,
                                        "increment": 0.1}
    with pytest.raises(ValueError):
        grid.params(101)
