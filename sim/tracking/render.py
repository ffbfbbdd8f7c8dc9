"""The egocentric observation (thesis 4.1.1, B.6; reference 4.2), drawn incrementally.

What the agent sees: a ``size x size x 3`` uint8 image of a square ``view``
units wide, centred on the agent across and heading up. Red: its path since the
episode started, a one-unit-wide line. Green: every odour sample it took, a
3 x 3-unit patch of value ``255 * odour``, later samples over earlier ones.
Blue: unused. Defaults: the reference's 160 x 160 from an 80 x 80 view. Like
the reference, the agent sits ``behind_shift * view / 2`` units above the
centre (12 at the defaults: it sees 52 units behind it and 27 ahead, at output
rows 54-55, columns 80-81; ``behind_shift=0`` puts it at the centre). (Spec 4.2
says the shift lets it see "more ahead"; the reference code shifts the agent
up, so it sees more of its past.)

How it is drawn, and why it is fast. The two renderers below define the same image
through one rule: the path and the patches are rasterised once into a *world*
grid of one-unit cells (positions relative to the episode's start), and output
pixel ``(r, c)`` shows the cell at ``A + T_k[r, c]``, where ``A`` is the cell
the agent is in and ``T_k`` a table of cell offsets for heading ``k * 45``
degrees (the only headings the agent can have), computed once per geometry.

* ``IncrementalRenderer`` keeps the world grid for the whole episode: a step
  draws one new segment and one patch, and the view is one gather of
  ``size**2`` cells, so a step costs the same at step 1 and step 1000.
* ``RedrawRenderer`` is the baseline: every step it clears a grid around the
  agent and redraws the whole history into it, segment by segment and patch by
  patch, in plain Python, the way the reference renders (spec 9), then
  gathers. Its image equals the incremental one exactly (a test checks it).

Departures from the reference's image (reference 4.2): the reference rasterises
in the rotated frame and rescales x2 bilinearly (skimage); here the grid lives
in the world frame and the view samples it with the agent snapped to its cell's
centre, nearest-neighbour. Positions thus move in whole-cell steps and a line
at 45 degrees is drawn in world cells; the picture is otherwise the same
(agent position, scale, channels, patch size). The reference also leaves the
last row and column of its 80 x 80 grid without patches; we do not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

#: Unit vectors of the 8 headings (compass: 0 = north, clockwise), exact on the axes.
_S = math.sqrt(0.5)
# Python floats, not an array: the step loop is scalar code, and numpy scalars would slow it.
HEADINGS: tuple[tuple[float, float], ...] = (
    (0.0, 1.0), (_S, _S), (1.0, 0.0), (_S, -_S), (0.0, -1.0), (-_S, -_S), (-1.0, 0.0), (-_S, _S))

PATCH = 1  # a sniff patch reaches this many cells either side (3 x 3)


def segment_cells(x0: float, y0: float, x1: float, y1: float) -> list[tuple[int, int]]:
    """Cells a straight segment passes through: samples at most half a cell apart, floored (8-connected)."""
    dx, dy = x1 - x0, y1 - y0
    n = math.ceil(2.0 * max(abs(dx), abs(dy))) + 1
    if n == 1:
        return [(math.floor(x0), math.floor(y0))]
    inv = 1.0 / (n - 1)
    return [(math.floor(x0 + i * inv * dx), math.floor(y0 + i * inv * dy)) for i in range(n)]


def green_value(odour: float) -> int:
    """The green byte of an odour in [0, 1] (truncated, as the reference's uint8 cast; clipped at 255)."""
    return min(255, max(0, int(odour * 255.0)))


@dataclass(frozen=True)
class ViewGeometry:
    """Size and placement of the view, and the per-heading cell offset tables.

    When ``size`` is a whole multiple ``k`` of the view's width in cells (160 =
    2 x 80 at the defaults), the view is sampled on an ``m x m`` grid (``m =
    size / k``, one sample per unit) and every sample becomes a ``k x k`` block,
    as the reference renders 80 x 80 and rescales x2. Otherwise every output
    pixel is sampled (``k = 1``).
    """

    size: int = 160
    view: float = 80.0
    behind_shift: float = 0.3

    def __post_init__(self):
        if self.size < 8 or self.view <= 0:
            raise ValueError(f"observation size must be >= 8 pixels and view positive, got {self.size}, "
                             f"{self.view}")
        if not 0.0 <= self.behind_shift < 1.0:
            raise ValueError("behind_shift must be in [0, 1)")

    @cached_property
    def block(self) -> int:
        cells = round(self.view)
        if abs(self.view - cells) < 1e-9 and cells >= 1 and self.size % cells == 0:
            return self.size // cells
        return 1

    @property
    def grid(self) -> int:
        """Samples per side (``size / block``)."""
        return self.size // self.block

    @cached_property
    def agent_sample(self) -> tuple[int, int]:
        """(row, column) of the sample that shows the agent's own cell.

        As the reference: column ``m // 2``; row ``m - 1 - (m // 2 + int(behind_shift * m / 2))``
        (27 of 80 at the defaults, i.e. output rows 54-55 and columns 80-81).
        """
        m = self.grid
        return m - 1 - (m // 2 + int(self.behind_shift * m / 2)), m // 2

    @property
    def agent_pixel(self) -> tuple[int, int]:
        """Top-left output pixel of the agent's block."""
        r, c = self.agent_sample
        return r * self.block, c * self.block

    @cached_property
    def offsets(self) -> np.ndarray:
        """(8, grid, grid, 2) int64: (dx, dy) cell offsets from the agent's cell, per heading."""
        m = self.grid
        s = m / self.view  # samples per unit
        ra, ca = self.agent_sample
        right = (np.arange(m) - ca) / s  # x' across the image, left to right
        ahead = (ra - np.arange(m)) / s  # y' down the image: the top is ahead
        xr, ya = np.meshgrid(right, ahead)  # [row, col]
        out = np.empty((8, m, m, 2), dtype=np.int64)
        for k, (fx, fy) in enumerate(HEADINGS):
            rx, ry = fy, -fx  # the agent's right, for heading (fx, fy)
            # The agent stands at its cell's centre: a sample at offset d reads cell floor(0.5 + d).
            out[k, ..., 0] = np.floor(0.5 + xr * rx + ya * fx)
            out[k, ..., 1] = np.floor(0.5 + xr * ry + ya * fy)
        return out

    @cached_property
    def reach(self) -> int:
        """The farthest cell (Chebyshev) any sample reads, plus the patch."""
        return int(np.abs(self.offsets).max()) + PATCH + 1

    def tables(self, side: int) -> tuple[int, np.ndarray]:
        """(lowest, (8, grid**2) non-negative offsets) into a row-major grid with ``side`` columns.

        Sample ``i`` of heading ``k`` for an agent in flat cell ``a`` is cell
        ``a + lowest + table[k, i]`` (offsets shifted so that a slice, not an
        addition, applies the agent's cell).
        """
        o = self.offsets
        flat = (o[..., 1] * side + o[..., 0]).reshape(8, -1)
        lowest = int(flat.min())
        return lowest, (flat - lowest).astype(np.intp)


class _Grid:
    """A square grid of one-unit cells; each cell holds ``block`` copies of its (R, G, B) bytes.

    Storing each cell already repeated across its output block makes one
    gather yield whole output rows; the block's rows come from one repeat.
    """

    def __init__(self, geometry: ViewGeometry, side: int, lowest_tables=None):
        self.geometry, self.side = geometry, side
        self.k = geometry.block
        self.cells = np.zeros((side, side, 3 * self.k), dtype=np.uint8)
        self.flat = self.cells.view(f"V{3 * self.k}").reshape(-1)
        self.lowest, self.tables = lowest_tables or geometry.tables(side)

    def view_at(self, flat_cell: int, heading: int) -> np.ndarray:
        g, k = self.geometry, self.k
        start = flat_cell + self.lowest
        rows = np.take(self.flat[start:], self.tables[heading]).view(np.uint8)
        if k == 1:
            return rows.reshape(g.size, g.size, 3)
        return np.repeat(rows.reshape(g.grid, 1, g.grid * 3 * k), k, axis=1).reshape(g.size, g.size, 3)


class IncrementalRenderer:
    """The observation at O(view) per step: a persistent world grid plus one gather.

    ``reset(max_steps, step)`` sizes the grid so that the agent's view never
    leaves it (the agent moves at most ``step`` units per step) and clears
    only what the last episode drew. Positions are relative to the episode's start.
    """

    def __init__(self, geometry: ViewGeometry):
        self.geometry = geometry
        self._grid: _Grid | None = None
        self._bbox: list[int] | None = None

    def reset(self, max_steps: int, step: float = 3.0) -> None:
        extent = math.ceil(step * max_steps) + self.geometry.reach + 2
        side = 2 * extent + 1
        if self._grid is None or side > self._grid.side:
            self._extent = extent
            self._grid = _Grid(self.geometry, side)
            # A memoryview takes scalar byte writes several times faster than a numpy array does.
            self._bytes = memoryview(self._grid.cells.reshape(-1))
            self._green = self._grid.cells[..., 1::3]
            self._red_at = tuple(range(0, 3 * self._grid.k, 3))  # byte offsets of a cell's red copies
        elif self._bbox is not None:
            x0, x1, y0, y1 = self._bbox
            self._grid.cells[y0:y1 + 1, x0:x1 + 1] = 0
        self._bbox = None

    def _touch(self, gx: int, gy: int) -> None:
        b = self._bbox
        if b is None:
            self._bbox = [gx - PATCH, gx + PATCH, gy - PATCH, gy + PATCH]
            return
        b[0] = min(b[0], gx - PATCH)
        b[1] = max(b[1], gx + PATCH)
        b[2] = min(b[2], gy - PATCH)
        b[3] = max(b[3], gy + PATCH)

    def move(self, x0: float, y0: float, x1: float, y1: float) -> None:
        e, side, width = self._extent, self._grid.side, 3 * self._grid.k
        buf, red_at = self._bytes, self._red_at
        for cx, cy in segment_cells(x0, y0, x1, y1):
            at = ((cy + e) * side + cx + e) * width
            for j in red_at:
                buf[at + j] = 255
        self._touch(math.floor(x1) + e, math.floor(y1) + e)

    def sniff(self, x: float, y: float, green: int) -> None:
        e = self._extent
        gx, gy = math.floor(x) + e, math.floor(y) + e
        self._green[gy - PATCH:gy + PATCH + 1, gx - PATCH:gx + PATCH + 1] = green
        self._touch(gx, gy)

    def observe(self, x: float, y: float, heading: int) -> np.ndarray:
        e, grid = self._extent, self._grid
        return grid.view_at((math.floor(y) + e) * grid.side + math.floor(x) + e, heading)

    def advance(self, x0: float, y0: float, x1: float, y1: float, green: int, heading: int) -> np.ndarray:
        """``move``, ``sniff`` and ``observe`` in one call: the env's step (the hot path, so written flat)."""
        e, grid = self._extent, self._grid
        side, width, buf = grid.side, 3 * grid.k, self._bytes
        for cx, cy in segment_cells(x0, y0, x1, y1):
            at = ((cy + e) * side + cx + e) * width
            for j in self._red_at:
                buf[at + j] = 255
        gx, gy = math.floor(x1) + e, math.floor(y1) + e
        self._green[gy - PATCH:gy + PATCH + 1, gx - PATCH:gx + PATCH + 1] = green
        self._touch(gx, gy)
        rows = np.take(grid.flat[gy * side + gx + grid.lowest:], grid.tables[heading])
        if grid.k == 1:
            return rows.view(np.uint8).reshape(self.geometry.size, self.geometry.size, 3)
        m = self.geometry.grid
        return np.repeat(rows.view(np.uint8).reshape(m, 1, m * width), grid.k, axis=1).reshape(
            self.geometry.size, self.geometry.size, 3)


class RedrawRenderer:
    """The baseline: the same image, redrawn from the whole history at every step (spec 9).

    It keeps the history and, at each ``observe``, rasterises every segment and
    every patch again, point by point in Python, into a grid around the agent
    just large enough for the view; the cost grows with the episode's length.
    """

    def __init__(self, geometry: ViewGeometry):
        self.geometry = geometry
        self._w = geometry.reach
        self._side = 2 * self._w + 1
        self._tables = geometry.tables(self._side)
        self._segments: list[tuple[float, float, float, float]] = []
        self._sniffs: list[tuple[float, float, int]] = []

    def reset(self, max_steps: int, step: float = 3.0) -> None:
        self._segments, self._sniffs = [], []

    def move(self, x0, y0, x1, y1) -> None:
        self._segments.append((x0, y0, x1, y1))

    def sniff(self, x, y, green) -> None:
        self._sniffs.append((x, y, green))

    def advance(self, x0, y0, x1, y1, green, heading) -> np.ndarray:
        self.move(x0, y0, x1, y1)
        self.sniff(x1, y1, green)
        return self.observe(x1, y1, heading)

    def observe(self, x: float, y: float, heading: int) -> np.ndarray:
        w, side = self._w, self._side
        ax, ay = math.floor(x), math.floor(y)
        red = np.zeros((side, side), dtype=np.uint8)
        green = np.zeros((side, side), dtype=np.uint8)
        for seg in self._segments:
            for cx, cy in segment_cells(*seg):
                i, j = cx - ax + w, cy - ay + w
                if 0 <= i < side and 0 <= j < side:
                    red[j, i] = 255
        for sx, sy, g in self._sniffs:
            gx, gy = math.floor(sx) - ax + w, math.floor(sy) - ay + w
            for j in range(gy - PATCH, gy + PATCH + 1):
                for i in range(gx - PATCH, gx + PATCH + 1):
                    if 0 <= i < side and 0 <= j < side:
                        green[j, i] = g
        grid = _Grid(self.geometry, side, lowest_tables=self._tables)
        grid.cells[..., 0::3] = red[..., None]
        grid.cells[..., 1::3] = green[..., None]
        return grid.view_at(w * side + w, heading)


class ReferenceStyleRenderer:
    """For timing only: the reference's own rendering algorithm (spec 4.2, 9), written as it does it.

    Every step, the whole history is rotated into the agent's frame with
    numpy, the path is drawn point by point with per-pixel numpy rounding
    (``2 (|dx| + |dy|)`` Manhattan steps per segment), every sniff as a 3 x 3
    patch, into a fresh ``view x view`` canvas, which is then flipped and
    upscaled. Two liberties, both in its favour: the x2 upscale is a pixel
    repeat rather than skimage's bilinear ``rescale``, and it draws both
    channels in one pass. Its image is close to, not equal to, the others'
    (it rasterises in the rotated frame); it is not an observation we serve.
    """

    def __init__(self, geometry: ViewGeometry):
        self.geometry = geometry
        self._n = round(geometry.view)
        self._shift = int(geometry.behind_shift * self._n / 2)
        self._k = max(1, geometry.size // self._n)

    def reset(self, max_steps: int, step: float = 3.0) -> None:
        self._pos: list[tuple[float, float]] = []
        self._sniffs: list[tuple[float, float, int]] = []

    def move(self, x0, y0, x1, y1) -> None:
        if not self._pos:
            self._pos.append((x0, y0))
        self._pos.append((x1, y1))

    def sniff(self, x, y, green) -> None:
        self._sniffs.append((x, y, green))

    def advance(self, x0, y0, x1, y1, green, heading) -> np.ndarray:
        self.move(x0, y0, x1, y1)
        self.sniff(x1, y1, green)
        return self.observe(x1, y1, heading)

    def observe(self, x: float, y: float, heading: int) -> np.ndarray:
        n, half = self._n, self._n // 2
        h = heading * math.pi / 4
        rot = np.array([[math.cos(h), -math.sin(h)], [math.sin(h), math.cos(h)]])
        img = np.zeros((2, n, n))
        pos = np.array(self._pos if self._pos else [(x, y)])
        ego = (pos - np.array([x, y])) @ rot.T + half
        ego[:, 1] += self._shift
        for i in range(len(ego) - 1):
            p, d = ego[i], ego[i + 1] - ego[i]
            steps = int(2 * np.sum(np.abs(d)))
            for j in range(steps):
                px = np.round(p[0] + j * d[0] / steps).astype(int)
                py = np.round(p[1] + j * d[1] / steps).astype(int)
                if 0 <= px < n and 0 <= py < n:
                    img[0, px, py] = 255
        sn = np.array([(sx, sy) for sx, sy, _ in self._sniffs]) if self._sniffs else np.zeros((0, 2))
        ego = (sn - np.array([x, y])) @ rot.T + half
        ego[:, 1] += self._shift
        for (ex, ey), (_, _, g) in zip(ego, self._sniffs, strict=True):
            for px in range(int(ex) - PATCH, int(ex) + PATCH + 1):
                for py in range(int(ey) - PATCH, int(ey) + PATCH + 1):
                    if 0 <= px < n - 1 and 0 <= py < n - 1:
                        img[1, np.round(px).astype(int), np.round(py).astype(int)] = g
        k = self._k
        out = np.zeros((n * k, n * k, 3), dtype=np.uint8)
        for c in range(2):
            out[..., c] = np.repeat(np.repeat(np.flip(img[c].T, axis=0), k, axis=0), k, axis=1)
        return out


RENDERERS = {"incremental": IncrementalRenderer, "redraw": RedrawRenderer,
             "reference": ReferenceStyleRenderer}


def make_renderer(name: str, geometry: ViewGeometry):
    try:
        return RENDERERS[name](geometry)
    except KeyError:
        raise ValueError(f"unknown renderer {name!r}; known: {', '.join(RENDERERS)}") from None
