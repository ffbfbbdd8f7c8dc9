"""The egocentric observation: incremental equals the redraw baseline; what the agent sees where."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from sim.tracking import PlumeEnv, TrailEnv, TrailParams, ViewGeometry
from sim.tracking.render import segment_cells


def _episodes(cls, seed, steps, **kw):
    """Observations of an incremental and a redraw env driven by the same seeded actions."""
    inc, red = cls(renderer="incremental", **kw), cls(renderer="redraw", **kw)
    oi, _ = inc.reset(seed=seed)
    orr, _ = red.reset(seed=seed)
    yield oi, orr
    actions = np.random.default_rng(seed).integers(0, 3, steps)
    for a in actions:
        ri, rr = inc.step(a), red.step(a)
        yield ri[0], rr[0]
        if ri[2] or ri[3]:
            oi, _ = inc.reset()
            orr, _ = red.reset()
            yield oi, orr


@pytest.mark.parametrize("cls", [TrailEnv, PlumeEnv])
@pytest.mark.parametrize("kw", [{}, {"obs_size": 100, "behind_shift": 0.0}, {"obs_size": 84, "view": 42}])
def test_incremental_rendering_equals_the_redraw_baseline(cls, kw):
    # 260 steps: past a 200-step episode, so a reset (which clears only what was drawn) is covered.
    params = {"max_steps": 200} if cls is PlumeEnv else {"length": 30.0}
    n = 0
    for oi, orr in _episodes(cls, 7, 260, params=params, **kw):
        assert oi.shape == orr.shape == (kw.get("obs_size", 160),) * 2 + (3,)
        assert np.array_equal(oi, orr), f"step {n}"
        n += 1
    assert n > 260


def test_observation_channels_and_agent_placement():
    env = TrailEnv(params=TrailParams(length=90.0, heading=math.pi))  # trail runs south; we go north
    obs, _ = env.reset(seed=0)
    # The agent's block: rows 54-55, columns 80-81 (12 units above the centre, as the reference).
    assert env.geometry.agent_pixel == (54, 80)
    assert (obs[54:56, 80:82, 1] == 255).all()  # the start sample is on the trail: odour 1
    assert (obs[52:58, 78:84, 1] == 255).all()  # a 3 x 3-unit patch: 6 x 6 pixels
    assert not obs[..., 2].any()
    for _ in range(5):
        obs, *_ = env.step(1)
    # The 15 units walked north are a red line straight below the agent, 2 px wide: rows 54..85.
    col = obs[:, 80:82, 0]
    assert (col[54:86] == 255).all() and not col[:54].any() and not col[86:].any()
    assert not obs[:, :78, 0].any() and not obs[:, 84:, 0].any()
    # The start (odour 1) is now 15 units behind; the agent stands off the trail.
    assert obs[84, 80, 1] == 255 and obs[54, 80, 1] < 255


def test_view_rotates_with_the_heading():
    env = TrailEnv(params=TrailParams(length=90.0))
    env.reset(seed=0)
    for _ in range(4):
        env.step(1)  # 12 north
    obs, *_ = env.step(2)  # turn right: heading north-east, so the way back south is behind-right
    rows, cols = np.nonzero(obs[..., 0])
    assert rows.min() >= 54 and rows.max() > 70 and cols.min() >= 80 and cols.max() > 90
    obs, *_ = env.step(2)  # heading east: the 12 units walked north are a horizontal line to the right,
    red = obs[..., 0] > 0  # about 5 units behind the agent (10 px below its row)
    assert red[60:70, 84:106].any(axis=0).all() and not red[:, :80].any()


@pytest.mark.parametrize("shift,row", [(0.3, 27), (0.0, 39)])
def test_geometry_places_the_agent(shift, row):
    g = ViewGeometry(behind_shift=shift)
    assert g.block == 2 and g.grid == 80 and g.agent_sample == (row, 40)
    for k in range(8):
        assert tuple(g.offsets[k, row, 40]) == (0, 0)  # the agent's sample reads its own cell
    assert tuple(g.offsets[0, row - 1, 40]) == (0, 1)  # heading north, one row up is one unit north
    assert tuple(g.offsets[0, row, 41]) == (1, 0)  # and one column right is one unit east
    assert tuple(g.offsets[2, row - 1, 40]) == (1, 0)  # heading east, ahead is +x
    assert tuple(g.offsets[2, row, 41]) == (0, -1)  # and right is south
    assert tuple(g.offsets[1, row - 2, 40]) == (1, 1)  # heading north-east, 2 ahead ~ (1.41, 1.41)


def test_segments_are_8_connected():
    rng = np.random.default_rng(0)
    for _ in range(200):
        x0, y0, x1, y1 = rng.uniform(-20, 20, 4)
        cells = np.array(segment_cells(x0, y0, x1, y1))
        assert tuple(cells[0]) == (math.floor(x0), math.floor(y0))
        assert tuple(cells[-1]) == (math.floor(x1), math.floor(y1))
        assert np.abs(np.diff(cells, axis=0)).max(initial=0) <= 1


@pytest.mark.parametrize("cls", [TrailEnv, PlumeEnv])
def test_rgb_array_render_draws_the_world(cls):
    env = cls(render_mode="rgb_array", picture_size=200)
    env.reset(seed=2)
    for a in [1, 1, 2, 1, 0, 1]:
        env.step(a)
    pic = env.render()
    assert pic.shape == (200, 200, 3) and pic.dtype == np.uint8
    assert (pic == 0).all(axis=-1).any()  # the black path
    assert len(np.unique(pic.reshape(-1, 3), axis=0)) > 10  # an odour field, not a flat picture
    assert cls().render() is None  # no render mode, no picture


def test_reference_style_renderer_draws_nearly_the_same_path():
    from scipy.ndimage import distance_transform_edt

    ref, inc = TrailEnv(renderer="reference"), TrailEnv(renderer="incremental")
    ref.reset(seed=1)
    inc.reset(seed=1)
    for a in np.random.default_rng(0).integers(0, 3, 40):
        r, i = ref.step(a)[0] > 0, inc.step(a)[0] > 0
        # The reference rasterises in the rotated frame at the agent's exact position; we rasterise in
        # world cells and snap the agent to its cell's centre (<= 0.71 unit), and either rounding moves a
        # pixel by up to a unit: every lit pixel of one is within 2.5 units (5 px) of one of the other.
        for c in (0, 1):
            if r[..., c].any() or i[..., c].any():
                assert distance_transform_edt(~i[..., c])[r[..., c]].max(initial=0) <= 5.0
                assert distance_transform_edt(~r[..., c])[i[..., c]].max(initial=0) <= 5.0
