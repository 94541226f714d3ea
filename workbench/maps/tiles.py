"""World-anchored sparse grids: named per-cell arrays in square tiles created on first write.

The storage under the height map (eq. 7) and the obstacle memory (eq. 13): cells (m, n) are
addressed by packed int64 keys, tiles are created where data falls, so a map grows in every
direction without clipping and its memory follows the area seen. `partition_tiles` cuts a set
of tiles into rectangular regions that are mostly full, so a dense view of a sparse map (two
patches kilometres apart, a long diagonal drive) costs memory in proportion to the tiles, not
to their bounding box. Pure numpy.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from workbench.errors import InputError

__all__ = ["REGION_MAX_TILES", "REGION_MIN_TILES", "REGION_WASTE", "TileGrid", "partition_tiles"]

#: tile indices are offset by this to pack them into a non-negative int64 key
_TILE_OFFSET = 1 << 20
_TILE_BITS_AXIS = 21

#: `partition_tiles` keeps a map whole when its box has at most this many tiles (1024 tiles of
#: 64² cells: 61 m square at 3 cm, as every map before sparse maps was) …
REGION_MIN_TILES = 1024
#: … else each region's box has at most this many times the tiles it holds, so a sparse map
#: holds at most 4 × the area seen, and never more than REGION_MAX_TILES
REGION_WASTE = 4.0
#: the largest box of one region, in tiles (4096 tiles of 64² cells: 16.8 M cells, 123 m square
#: at 3 cm): the dense analysis of a region costs about 120 bytes per cell at its peak
REGION_MAX_TILES = 4096


def partition_tiles(
    tm: np.ndarray,
    tn: np.ndarray,
    *,
    min_tiles: int = REGION_MIN_TILES,
    waste: float = REGION_WASTE,
    max_tiles: int = REGION_MAX_TILES,
) -> list[np.ndarray]:
    """Cut a set of tiles into regions whose bounding boxes are mostly full.

    tm, tn : (k,) int — tile indices (distinct). The whole set is one region when its bounding
    box (in tiles) has at most `min_tiles` tiles (every ordinary drive: the map as before).
    Otherwise it is cut until each part's box has at most `waste` × its tiles and at most
    `max_tiles`: a part is cut in two at the widest run of empty tile rows or columns if there
    is one (nothing on either side can then touch the other: no obstacle is cut), else across
    its longer side at the median tile (an obstacle on that line is listed once per side), and
    each half is judged again. The boxes together hold at most max(`min_tiles`, `waste` × k)
    tiles: memory follows the area seen, not the span between its patches.

    Returns a list of index arrays into `tm` (each sorted), ordered by their first tile.
    """
    tm = np.asarray(tm, dtype=np.int64)
    tn = np.asarray(tn, dtype=np.int64)
    if tm.size == 0:
        return []
    done: list[np.ndarray] = []
    todo = [np.arange(tm.size)]
    box = (int(np.ptp(tm)) + 1) * (int(np.ptp(tn)) + 1)
    if box <= min(min_tiles, max_tiles):
        return todo
    while todo:
        idx = todo.pop()
        a, b = tm[idx], tn[idx]
        span_a = int(a.max() - a.min()) + 1
        span_b = int(b.max() - b.min()) + 1
        box = span_a * span_b
        if idx.size == 1 or (box <= waste * idx.size and box <= max_tiles):
            done.append(np.sort(idx))
            continue
        best: tuple[int, np.ndarray] | None = None  # (empty rows, mask of the lower part)
        for coord in (a, b):
            values = np.unique(coord)
            if values.size < 2:
                continue
            gaps = np.diff(values)
            at = int(np.argmax(gaps))
            if gaps[at] > 1 and (best is None or gaps[at] - 1 > best[0]):
                best = (int(gaps[at]) - 1, coord <= values[at])
        if best is None:  # no empty row: cut the longer side in two halves of the tiles
            coord = a if span_a >= span_b else b
            values = np.sort(coord)
            cut = values[values.size // 2]
            if cut == values[0]:  # more than half the tiles on the lowest row
                cut = values[values > cut][0]
            best = (0, coord < cut)
        lower = best[1]
        todo.extend((idx[~lower], idx[lower]))
    done.sort(key=lambda i: (int(tm[i].min()), int(tn[i].min())))
    return done


class TileGrid:
    """Named per-cell arrays stored in square tiles, created on first write.

    Cells are addressed by an int64 key that packs (tile_x, tile_y, local_x, local_y), so sorting
    keys groups cells by tile. Tiles cover ±2²⁰ tiles around the anchor on each axis (±2,000 km
    at 64 cells of 3 cm). The tiles live in one pool per field (`data[name]`, flat, tile slot ×
    T² + local index) that doubles when full, so a batch of cells is read and written with one
    fancy-indexing operation whatever the number of tiles it touches; `slots` maps a tile key to
    its slot. A pool's spare capacity (beyond the tiles in use) is zero and costs no writes.

    Parameters
    ----------
    fields : {name: (dtype, fill value)} — the arrays every tile holds.
    tile : int — cells per tile side, a power of two from 4 to 1024.
    """

    def __init__(self, fields: dict[str, tuple[Any, Any]], tile: int = 64) -> None:
        if (
            isinstance(tile, bool)
            or not isinstance(tile, int)
            or tile < 4
            or tile > 1024
            or tile & (tile - 1)
        ):
            msg = f"TileGrid: tile must be a power of two in 4 … 1024, got {tile!r}"
            raise InputError(msg)
        self.tile = tile
        self.bits = tile.bit_length() - 1
        self.size = tile * tile
        self.fields = {name: (np.dtype(dt), fill) for name, (dt, fill) in fields.items()}
        self.slots: dict[int, int] = {}
        self._capacity = 0
        self.data: dict[str, np.ndarray] = {
            name: np.empty(0, dt) for name, (dt, _) in self.fields.items()
        }
        self._sorted_keys = np.empty(0, np.int64)  # tile keys, ascending, and their slots
        self._sorted_slots = np.empty(0, np.int64)
        self._limit = _TILE_OFFSET * tile

    # -- keys --------------------------------------------------------------------------------
    def keys(self, m: np.ndarray, n: np.ndarray, *, check: bool = True) -> np.ndarray:
        """(k,) int64 keys of cells (m, n); raises for cells beyond the grid's reach (unless
        `check` is False, for neighbours of cells already known to be valid)."""
        m = np.asarray(m, dtype=np.int64)
        n = np.asarray(n, dtype=np.int64)
        if (
            check
            and m.size
            and (
                m.min() < -self._limit
                or m.max() >= self._limit
                or n.min() < -self._limit
                or n.max() >= self._limit
            )
        ):
            bad = int(np.flatnonzero((np.abs(m) >= self._limit) | (np.abs(n) >= self._limit))[0])
            msg = (
                f"TileGrid: cell ({int(m.ravel()[bad])}, {int(n.ravel()[bad])}) is beyond "
                f"±{self._limit} cells of the anchor"
            )
            raise InputError(msg)
        b = self.bits
        tm = (m >> b) + _TILE_OFFSET
        tn = (n >> b) + _TILE_OFFSET
        tile_key = (tm << _TILE_BITS_AXIS) | tn
        return (tile_key << (2 * b)) | ((m & (self.tile - 1)) << b) | (n & (self.tile - 1))

    def cells(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of `keys`: (m, n) int64 cell indices."""
        keys = np.asarray(keys, dtype=np.int64)
        b = self.bits
        tile_key = keys >> (2 * b)
        tm = (tile_key >> _TILE_BITS_AXIS) - _TILE_OFFSET
        tn = (tile_key & ((1 << _TILE_BITS_AXIS) - 1)) - _TILE_OFFSET
        lm = (keys >> b) & (self.tile - 1)
        ln = keys & (self.tile - 1)
        return tm * self.tile + lm, tn * self.tile + ln

    def tile_index(self, tile_key: int) -> tuple[int, int]:
        """(tile_x, tile_y) of a packed tile key: the tile covers cells tile·T … tile·T + T − 1."""
        return (
            (tile_key >> _TILE_BITS_AXIS) - _TILE_OFFSET,
            (tile_key & ((1 << _TILE_BITS_AXIS) - 1)) - _TILE_OFFSET,
        )

    def _tile_key(self, tm: int, tn: int) -> int:
        return ((tm + _TILE_OFFSET) << _TILE_BITS_AXIS) | (tn + _TILE_OFFSET)

    # -- storage -----------------------------------------------------------------------------
    def _create(self, tile_keys: np.ndarray) -> None:
        new = [int(k) for k in np.unique(tile_keys) if int(k) not in self.slots]
        if not new:
            return
        used = len(self.slots)
        need = used + len(new)
        if need > self._capacity:
            # zeroed pages of their own (untouched until a tile uses them: a pool's spare
            # capacity costs no writes), the tiles in use copied
            cap = max(need, 2 * self._capacity, 4)
            for name, (dt, _) in self.fields.items():
                grown = np.zeros(cap * self.size, dt)
                grown[: used * self.size] = self.data[name][: used * self.size]
                self.data[name] = grown
            self._capacity = cap
        for name, (_, fill) in self.fields.items():  # the new tiles, each page written once
            if fill != 0:
                self.data[name][used * self.size : need * self.size] = fill
        for k in new:
            self.slots[k] = len(self.slots)
        keys = np.fromiter(self.slots.keys(), np.int64, len(self.slots))
        order = np.argsort(keys)
        self._sorted_keys = keys[order]
        self._sorted_slots = np.fromiter(self.slots.values(), np.int64, len(self.slots))[order]

    def index(self, keys: np.ndarray, *, create: bool = False) -> np.ndarray:
        """Flat pool index of every cell key (same shape); −1 for absent tiles unless `create`."""
        keys = np.asarray(keys, dtype=np.int64)
        tk = keys >> (2 * self.bits)
        if create and keys.size:
            pos = np.searchsorted(self._sorted_keys, tk)
            pos = np.minimum(pos, max(self._sorted_keys.size - 1, 0))
            missing = (
                ~(self._sorted_keys[pos] == tk)
                if self._sorted_keys.size
                else np.ones(tk.shape, bool)
            )
            if missing.any():
                self._create(tk[missing])
        if self._sorted_keys.size == 0:
            return np.full(keys.shape, -1, np.int64)
        pos = np.minimum(np.searchsorted(self._sorted_keys, tk), self._sorted_keys.size - 1)
        found = self._sorted_keys[pos] == tk
        flat = self._sorted_slots[pos] * self.size + (keys & (self.size - 1))
        return np.where(found, flat, -1)

    def neighbour_index(self, keys: np.ndarray, dm: np.ndarray, dn: np.ndarray) -> np.ndarray:
        """Pool indices of the cells (m + dm, n + dn) around each cell key (which must exist).

        keys : (u,) int64; dm, dn : (p,) int offsets. Returns (u, p) int64, −1 where the
        neighbour's tile does not exist. Neighbours in the same tile are found by arithmetic,
        only the others by a tile lookup.
        """
        keys = np.asarray(keys, dtype=np.int64)
        dm = np.asarray(dm, dtype=np.int64)
        dn = np.asarray(dn, dtype=np.int64)
        centre = self.index(keys)
        t = self.tile
        lm = ((keys >> self.bits) & (t - 1))[:, None] + dm[None, :]
        ln = (keys & (t - 1))[:, None] + dn[None, :]
        out = centre[:, None] + (dm * t + dn)[None, :]
        outside = (lm < 0) | (lm >= t) | (ln < 0) | (ln >= t)
        if outside.any():
            m, n = self.cells(keys)
            rows, cols = np.nonzero(outside)
            far = self.keys(m[rows] + dm[cols], n[rows] + dn[cols], check=False)
            out[rows, cols] = self.index(far)
        return out

    def directory(self) -> tuple[np.ndarray, np.ndarray]:
        """(tile keys, ascending; their slots), both (n_tiles,) int64: the lookup a compiled
        kernel searches. Read-only by contract; replaced (not updated) when tiles are created."""
        return self._sorted_keys, self._sorted_slots

    def local(self, keys: np.ndarray) -> np.ndarray:
        """Flat index of each key inside its tile."""
        return keys & (self.size - 1)

    def gather(self, name: str, keys: np.ndarray) -> np.ndarray:
        """Field `name` at cells `keys` (any shape, any order); the fill value for absent tiles."""
        idx = self.index(keys)
        dt, fill = self.fields[name]
        if (idx >= 0).all():
            return self.data[name][idx]
        out = np.full(idx.shape, fill, dt)
        ok = idx >= 0
        out[ok] = self.data[name][idx[ok]]
        return out

    def tile_arrays(self, tile_key: int, *, create: bool = True) -> dict[str, np.ndarray] | None:
        """The tile's arrays as flat (T·T,) views (row-major local_x, local_y), or None.

        The views stay valid until the next tile is created (the pool may move)."""
        if tile_key not in self.slots:
            if not create:
                return None
            self._create(np.array([tile_key], np.int64))
        s = self.slots[tile_key] * self.size
        return {name: arr[s : s + self.size] for name, arr in self.data.items()}

    def groups(self, sorted_keys: np.ndarray) -> Iterator[tuple[int, slice]]:
        """(tile key, slice) for runs of one tile in `sorted_keys` (sorted ascending)."""
        if sorted_keys.size == 0:
            return
        tk = sorted_keys >> (2 * self.bits)
        cuts = np.flatnonzero(tk[1:] != tk[:-1]) + 1
        starts = np.concatenate(([0], cuts))
        ends = np.concatenate((cuts, [tk.size]))
        for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
            yield int(tk[s]), slice(s, e)

    def dense(self, name: str, m0: int, m1: int, n0: int, n1: int) -> np.ndarray:
        """Field `name` over cells [m0, m1) × [n0, n1) as a (m1 − m0, n1 − n0) array."""
        dt, fill = self.fields[name]
        out = np.full((max(m1 - m0, 0), max(n1 - n0, 0)), fill, dt)
        t = self.tile
        pool = self.data[name]
        for slot, (tm, tn) in self._tiles_in(m0, m1, n0, n1):
            block = pool[slot * self.size : (slot + 1) * self.size].reshape(t, t)
            a0, a1 = max(m0, tm * t), min(m1, tm * t + t)
            b0, b1 = max(n0, tn * t), min(n1, tn * t + t)
            out[a0 - m0 : a1 - m0, b0 - n0 : b1 - n0] = block[
                a0 - tm * t : a1 - tm * t, b0 - tn * t : b1 - tn * t
            ]
        return out

    def view(self, name: str, slot: int) -> np.ndarray:
        """Field `name` of the tile in `slot` as a (T, T) view."""
        return self.data[name][slot * self.size : (slot + 1) * self.size].reshape(
            self.tile, self.tile
        )

    def _tiles_in(self, m0: int, m1: int, n0: int, n1: int) -> list[tuple[int, tuple[int, int]]]:
        """(slot, (tile_x, tile_y)) of the existing tiles that intersect [m0, m1) × [n0, n1)."""
        if m1 <= m0 or n1 <= n0:
            return []
        b = self.bits
        tm0, tm1, tn0, tn1 = m0 >> b, (m1 - 1) >> b, n0 >> b, (n1 - 1) >> b
        found = []
        if (tm1 - tm0 + 1) * (tn1 - tn0 + 1) <= len(self.slots):
            for tm in range(tm0, tm1 + 1):
                for tn in range(tn0, tn1 + 1):
                    slot = self.slots.get(self._tile_key(tm, tn))
                    if slot is not None:
                        found.append((slot, (tm, tn)))
            return found
        for key, slot in self.slots.items():
            tm, tn = self.tile_index(key)
            if tm0 <= tm <= tm1 and tn0 <= tn <= tn1:
                found.append((slot, (tm, tn)))
        return found

    def items(self) -> Iterator[tuple[tuple[int, int], int]]:
        """((tile_x, tile_y), slot) for every tile."""
        for key, slot in self.slots.items():
            yield self.tile_index(key), slot

    @property
    def reach(self) -> int:
        """Cells m, n in [−reach, reach) are addressable (2²⁰ tiles each side of the anchor)."""
        return self._limit

    @property
    def n_tiles(self) -> int:
        return len(self.slots)

    @property
    def nbytes(self) -> int:
        """Bytes held by the pools (at most twice the tiles in use, while the pool grows)."""
        return sum(a.nbytes for a in self.data.values())
