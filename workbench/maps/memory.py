"""Eq. (13): the accumulated obstacle map, with forgetting on the data clock.

The rule, for one observation of one cell with step g (eq. 12):

    map[m][n] = min(max(map[m][n], 0) + 2, 9)   if g > threshold   (an obstacle observation)
    map[m][n] = 0                               if g ≤ threshold   (a free observation)

with −1 = unknown (never observed), 0 = free, 1 … 9 = obstacle (the larger, the longer it is
remembered), and forgetting: every 10 s of data time, every obstacle cell of the 300 × 300 cells
around the robot loses 1, down to 0. The increment (the paper's equation adds 2, its text says
1), the cap, the period and the window are parameters.

`reference_cell` is the rule written out for one cell as a plain loop over its events: the
definition every other form is tested against. `step` is the same rule element-wise (the survey
path: one observation of every cell); `ObstacleMemory` keeps the map in tiles and applies a batch
of observations in closed form (after a cell's last free observation only its obstacle
observations count, each adding the increment, capped), which an oracle test holds to
`reference_cell` on random event sequences. Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from workbench.errors import InputError
from workbench.maps.tiles import TileGrid

__all__ = ["FREE", "UNKNOWN", "ObstacleMemory", "forget", "reference_cell", "step"]

#: memory of a cell never observed
UNKNOWN = -1
#: memory of a cell last observed free (g ≤ threshold)
FREE = 0


def reference_cell(
    events: Iterable[str], *, increment: int = 2, cap: int = 9, value: int = UNKNOWN
) -> int:
    """Eq. (13) for one cell, event by event: the readable definition.

    Parameters
    ----------
    events : ``"obstacle"`` (an observation with g > threshold), ``"free"`` (g ≤ threshold) or
        ``"forget"`` (a forgetting step while the cell is inside the robot's window), in order.
    increment, cap : the rule's parameters (paper: 2, 9).
    value : the memory before the first event (default unknown, −1).

    Returns
    -------
    int — the memory after the last event.

    Examples
    --------
    >>> reference_cell(["obstacle", "obstacle", "forget", "obstacle"])
    5
    >>> reference_cell(["obstacle"] * 6), reference_cell(["obstacle", "free"])
    (9, 0)
    >>> reference_cell(["forget"]), reference_cell(["free", "forget"])
    (-1, 0)
    """
    for event in events:
        if event == "obstacle":
            value = min(max(value, 0) + increment, cap)
        elif event == "free":
            value = FREE
        elif event == "forget":
            if value >= 1:  # free and unknown cells are untouched
                value -= 1
        else:
            msg = f"reference_cell: unknown event {event!r} (obstacle, free or forget)"
            raise InputError(msg)
    return value


def step(
    value: np.ndarray, obstacle: np.ndarray, *, increment: int = 2, cap: int = 9
) -> np.ndarray:
    """One observation of every cell at once: eq. (13) element-wise, as `reference_cell`.

    value : int array — the memory before (−1 unknown, 0 free, ≥ 1 obstacle).
    obstacle : bool array (same shape) — g > threshold.
    Returns an int8 array: min(max(v, 0) + increment, cap) where `obstacle`, 0 elsewhere.

    >>> step(np.array([-1, -1, 0, 8]), np.array([True, False, True, True])).tolist()
    [2, 0, 2, 9]
    """
    value = np.asarray(value, dtype=np.int64)
    return np.where(obstacle, np.minimum(np.maximum(value, 0) + increment, cap), FREE).astype(
        np.int8
    )


def forget(value: np.ndarray, steps: np.ndarray | int) -> np.ndarray:
    """Eq. (13)'s forgetting element-wise: every obstacle cell (v ≥ 1) loses `steps` (≥ 0, per
    cell or one for all), down to 0; free and unknown cells are untouched (`reference_cell`'s
    ``"forget"``, `steps` times). Returns an array of `value`'s dtype.

    >>> forget(np.array([-1, 0, 1, 5, 9], np.int8), 2).tolist()
    [-1, 0, 0, 3, 7]
    """
    value = np.asarray(value)
    # a value is at most the cap (<= 127): more steps than that all end at 0, so any gap,
    # however long (a 100-year pause is 3e8 steps), fits the int16 arithmetic
    steps = np.minimum(np.maximum(np.asarray(steps, np.int64), 0), 127).astype(np.int16)
    lower = np.maximum(value.astype(np.int16) - steps, 0)
    return np.where(value >= 1, lower, value).astype(value.dtype)


class ObstacleMemory:
    """The accumulated obstacle map of eq. (13), world-anchored and tiled like the height map.

    Values: −1 unknown (never observed), 0 free, 1 … cap obstacle. An observation of a cell sets
    it to min(max(v, 0) + increment, cap) when its g exceeds the threshold and to 0 otherwise (the
    paper's equation adds 2, its text says 1: `increment` is configurable; starting from
    max(v, 0) makes the first obstacle observation worth `increment`, not increment − 1).

    Forgetting runs on the data clock: every `forget_period` seconds of data time after the first
    `advance`, every obstacle cell (v ≥ 1) among the `forget_window`² cells centred on the
    robot's cell (m − w//2 … m − w//2 + w − 1, likewise n) loses 1, down to 0; cells outside the
    window, free and unknown cells are untouched. Replays and simulations forget the same way.

    Parameters
    ----------
    increment : int — added per obstacle observation (eq. 13: 2).
    cap : int — the largest value (paper: 9).
    forget_period : float — seconds of data time between forgetting steps (paper: 10).
    forget_window : int — cells per side of the forgetting window (paper: 300).
    tile : int — tile size; use the height map's to pass its keys to `observe_keys`.
    """

    def __init__(
        self,
        *,
        increment: int = 2,
        cap: int = 9,
        forget_period: float = 10.0,
        forget_window: int = 300,
        tile: int = 64,
    ) -> None:
        if not (1 <= increment <= 127 and 1 <= cap <= 127):
            msg = (
                f"ObstacleMemory: increment and cap must be in 1 … 127, got {increment!r}, {cap!r}"
            )
            raise InputError(msg)
        if not forget_period > 0:
            msg = f"ObstacleMemory: forget_period must be > 0 s (inf: never), got {forget_period!r}"
            raise InputError(msg)
        if forget_window < 1:
            msg = f"ObstacleMemory: forget_window must be >= 1 cell, got {forget_window!r}"
            raise InputError(msg)
        self.increment, self.cap = int(increment), int(cap)
        self.forget_period = float(forget_period)
        self.forget_window = int(forget_window)
        self.grid = TileGrid({"memory": (np.int8, UNKNOWN)}, tile=tile)
        self.t0: float | None = None
        self.forgettings = 0

    def observe(self, m: np.ndarray, n: np.ndarray, obstacle: np.ndarray) -> None:
        """One observation of each cell (m, n): obstacle (g > threshold) or free."""
        self.observe_keys(self.grid.keys(m, n), obstacle)

    def observe_keys(self, keys: np.ndarray, obstacle: np.ndarray) -> None:
        """As `observe`, cells given by TileGrid keys (of a grid with the same tile).

        A key may repeat: its observations are applied in the order given (eq. 13 step by step, as
        `reference_cell`; computed in closed form: after the last free observation only the obstacle
        observations count, each adding `increment`, capped)."""
        keys = np.asarray(keys, dtype=np.int64).ravel()
        obstacle = np.asarray(obstacle, dtype=bool).ravel()
        if keys.shape != obstacle.shape:
            msg = f"ObstacleMemory.observe: {keys.shape[0]} cells but {obstacle.shape} decisions"
            raise InputError(msg)
        if keys.size == 0:
            return
        if keys.size > 1 and (keys[1:] < keys[:-1]).any():
            order = np.argsort(keys, kind="stable")
            ks, obst = keys[order], obstacle[order]
        else:  # already in cell order (the pipeline's observations are)
            ks, obst = keys, obstacle
        new = np.empty(ks.size, bool)
        new[0] = True
        np.not_equal(ks[1:], ks[:-1], out=new[1:])
        starts = np.flatnonzero(new)
        ends = np.append(starts[1:], ks.size)
        obs = np.arange(ks.size)
        last_free = np.maximum.accumulate(np.where(obst, -1, obs))[ends - 1]
        had_free = last_free >= starts
        after = np.where(had_free, ends - 1 - last_free, ends - starts).astype(np.int64)
        idx = self.grid.index(ks[starts], create=True)
        mem = self.grid.data["memory"]
        base = np.where(had_free, 0, np.maximum(mem[idx].astype(np.int64), 0))
        mem[idx] = np.where(
            (after == 0) & had_free, 0, np.minimum(base + self.increment * after, self.cap)
        )

    def advance(self, t: float, robot_cell: tuple[int, int]) -> int:
        """Move the data clock to `t` (s); forget around `robot_cell` for every period crossed.

        The first call starts the clock. Returns the number of forgetting steps applied.
        """
        if self.t0 is None:
            self.t0 = float(t)
            return 0
        due = (
            math.floor((t - self.t0) / self.forget_period)
            if math.isfinite(self.forget_period)
            else 0
        )
        steps = due - self.forgettings
        if steps > 0:
            self.forget(robot_cell, steps)
            self.forgettings = due
            return steps
        return 0

    def forget(self, robot_cell: tuple[int, int], steps: int = 1) -> None:
        """Decrease the obstacle cells of the window around `robot_cell` by `steps` (to ≥ 0)."""
        w = self.forget_window
        m0 = int(robot_cell[0]) - w // 2
        n0 = int(robot_cell[1]) - w // 2
        t = self.grid.tile
        for slot, (tm, tn) in self.grid._tiles_in(m0, m0 + w, n0, n0 + w):
            view = self.grid.view("memory", slot)
            a0, a1 = max(m0, tm * t) - tm * t, min(m0 + w, tm * t + t) - tm * t
            b0, b1 = max(n0, tn * t) - tn * t, min(n0 + w, tn * t + t) - tn * t
            view[a0:a1, b0:b1] = forget(view[a0:a1, b0:b1], int(steps))

    def values(self, bounds: tuple[int, int, int, int]) -> np.ndarray:
        """(m1 − m0, n1 − n0) int8 memory over cells [m0, m1) × [n0, n1)."""
        m0, m1, n0, n1 = bounds
        return self.grid.dense("memory", m0, m1, n0, n1)

    @property
    def nbytes(self) -> int:
        return self.grid.nbytes
