"""The tracking worlds as Gymnasium environments (thesis 4.1-4.3; reference 4.2).

``TrailEnv`` and ``PlumeEnv`` share one agent and one observation:

* Actions, ``Discrete(3)``: 0 turns left 45 degrees, 1 goes straight, 2 turns
  right 45 degrees; then the agent advances ``step_size`` (3) units. Headings are
  compass-style (0 = north, clockwise); every episode starts heading north, at
  the trail's start or at the plume's sampled start point.
* After moving, the agent samples the odour where it stands (a trail's
  concentration; a plume's Poisson detections times ``odour_gain``), and the
  observation is drawn (``sim.tracking.render``).
* Reward: ``success_reward`` (100) and ``terminated`` when the agent is within
  ``target_radius`` (3) of the target, nothing otherwise; ``truncated`` after
  ``max_steps`` steps (200 for trails; 3 x the start distance for plumes).
  "Within": a square box ``|dx|, |dy| <= 3`` by default, as the reference's
  ``np.isclose(atol=3)``; ``target_shape="disc"`` uses the Euclidean distance
  the thesis text describes.
* ``info["is_success"]`` on every step; the world's parameters (a ``TrailParams``
  or ``PlumeParams``) persist across episodes and change through
  ``set_params`` or ``reset(options={"params": ...})`` (a params object or a
  dict of fields to change); a curriculum wrapper uses that.

Departures from the reference: episodes end after exactly ``max_steps`` steps
(the reference's counter lets one more through), and the Gymnasium API
(``terminated``/``truncated``, ``reset(seed=..., options=...)``) replaces the old
Gym one. ``render_mode="rgb_array"`` draws the world (``sim.tracking.picture``).
"""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .plume import Plume, PlumeParams
from .render import HEADINGS, ViewGeometry, green_value, make_renderer
from .trail import Trail, TrailParams, sample_trail

LEFT, STRAIGHT, RIGHT = 0, 1, 2


class TrackingEnv(gym.Env):
    """The agent, the observation and the episode logic; subclasses supply the world."""

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 10}
    Params: type = object

    def __init__(self, params=None, *, obs_size: int = 160, view: float = 80.0, behind_shift: float = 0.3,
                 renderer: str = "incremental", step_size: float = 3.0, target_radius: float = 3.0,
                 target_shape: str = "box", success_reward: float = 100.0, render_mode: str | None = None,
                 picture_size: int = 480):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        if target_shape not in ("box", "disc"):
            raise ValueError("target_shape must be 'box' or 'disc'")
        self.params = self._coerce(params)
        self.geometry = ViewGeometry(size=obs_size, view=view, behind_shift=behind_shift)
        self.renderer_name = renderer
        self._renderer = make_renderer(renderer, self.geometry)
        self.step_size, self.target_radius, self.target_shape = step_size, target_radius, target_shape
        self.success_reward = success_reward
        self.render_mode, self.picture_size = render_mode, picture_size
        self.action_space = spaces.Discrete(3)
        self.observation_space = spaces.Box(0, 255, (obs_size, obs_size, 3), dtype=np.uint8)
        self.path: list[tuple[float, float]] = []
        self.max_steps = 0
        self._t = 0

    # -- what a world provides ---------------------------------------------------
    def _new_world(self) -> tuple[tuple[float, float], tuple[float, float], int]:
        """Sample the episode's world; return (start, target, max_steps)."""
        raise NotImplementedError

    def _odour(self, x: float, y: float) -> float:
        """The odour the agent perceives at (x, y), in [0, 1] (it may draw on ``self.np_random``)."""
        raise NotImplementedError

    # -- parameters ----------------------------------------------------------------
    def _coerce(self, params):
        if params is None:
            return self.Params()
        if isinstance(params, self.Params):
            return params
        if isinstance(params, dict):
            return self.Params(**params)
        raise TypeError(f"params must be a {self.Params.__name__} or a dict of its fields")

    def set_params(self, params) -> None:
        """Change the world's parameters from the next episode on (a params object, or a dict of changes)."""
        if isinstance(params, dict):
            known = {f.name for f in fields(self.Params)}
            bad = set(params) - known
            if bad:
                raise ValueError(f"unknown {self.Params.__name__} fields: {sorted(bad)}")
            params = self.params.with_(**params)
        self.params = self._coerce(params)

    # -- Gymnasium API -------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options and options.get("params") is not None:
            self.set_params(options["params"])
        (sx, sy), (tx, ty), self.max_steps = self._new_world()
        self._start, self._target = (float(sx), float(sy)), (float(tx), float(ty))
        self._x, self._y, self._k, self._t = self._start[0], self._start[1], 0, 0
        self.path = [self._start]
        self._renderer.reset(self.max_steps, self.step_size)
        self._renderer.sniff(0.0, 0.0, green_value(self._odour(self._x, self._y)))
        return self._observe(), {"max_steps": self.max_steps}

    def step(self, action):
        a = int(action)
        if not 0 <= a <= 2:
            raise ValueError(f"action must be 0 (left), 1 (straight) or 2 (right), got {action!r}")
        k = self._k = (self._k + a - 1) % 8
        fx, fy = HEADINGS[k]
        x0, y0 = self._x, self._y
        x, y = self._x, self._y = x0 + self.step_size * fx, y0 + self.step_size * fy
        self._t += 1
        self.path.append((x, y))
        sx, sy = self._start
        obs = self._renderer.advance(x0 - sx, y0 - sy, x - sx, y - sy, green_value(self._odour(x, y)), k)
        dx, dy = x - self._target[0], y - self._target[1]
        r = self.target_radius
        if self.target_shape == "box":
            success = -r <= dx <= r and -r <= dy <= r
        else:
            success = dx * dx + dy * dy <= r * r
        truncated = not success and self._t >= self.max_steps
        return (obs, self.success_reward if success else 0.0, success, truncated,
                {"is_success": success, "steps": self._t})

    def _observe(self) -> np.ndarray:
        sx, sy = self._start
        return self._renderer.observe(self._x - sx, self._y - sy, self._k)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .picture import draw_world

        return draw_world(self, self.picture_size)

    # -- for pictures and tests ----------------------------------------------------
    @property
    def heading(self) -> float:
        """The agent's compass heading in radians."""
        return self._k * math.pi / 4

    @property
    def position(self) -> tuple[float, float]:
        return self._x, self._y

    @property
    def target(self) -> tuple[float, float]:
        return self._target


class TrailEnv(TrackingEnv):
    """Follow a ground trail from its start to its end.

    Thesis 4.2; reference ``TrailEnv`` + ``MeanderTrail``.
    """

    Params = TrailParams

    def _new_world(self):
        self.trail: Trail = sample_trail(self.params, self.np_random)
        start, end = self.trail.start, self.trail.end
        return (start[0], start[1]), (end[0], end[1]), int(self.params.max_steps)

    def _odour(self, x, y):
        return self.trail.odour(x, y)


class PlumeEnv(TrackingEnv):
    """Find the source of an airborne plume from a start of given detection rate.

    Thesis 4.3; reference ``PlumeTrail``.
    """

    Params = PlumeParams

    def _new_world(self):
        self.plume = Plume(self.params)
        sx, sy = self.plume.sample_start(self.params.start_rate, self.np_random)
        if self.params.max_steps is not None:
            max_steps = int(self.params.max_steps)
        else:
            max_steps = max(1, round(self.params.distance_factor * math.hypot(sx, sy)))
        return (sx, sy), (0.0, 0.0), max_steps

    def _odour(self, x, y):
        return self.plume.detect(x, y, self.np_random) * self.params.odour_gain
