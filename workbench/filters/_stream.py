"""Streaming machinery shared by the filters: a filter's batch decision run on a sliding window
of scans (`ScanWindowStream`) or on chunks of scans with margins (`ChunkStream`), so that the
streaming result equals the batch result on the same data. Internal; the filters expose classes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from workbench.errors import InputError
from workbench.geometry import Mount
from workbench.scan import ScanBlock, ScanBlockError

__all__ = ["ChunkStream", "ChunkedFilter", "ScanWindowStream", "chunked_batch", "with_keep"]

_PER_SCAN = ("t", "ranges", "pan", "tilt", "pose", "codes", "labels", "keep")
_ALL = (*_PER_SCAN, "angles", "beam_time", "meta")

Decide = Callable[[ScanBlock], np.ndarray]


def _unchecked(**fields: object) -> ScanBlock:
    """A ScanBlock from arrays that already passed validation (slices and joins of valid blocks),
    without validating them again: the streaming fast path builds one per pushed scan."""
    block = object.__new__(ScanBlock)
    block.__dict__.update(dict.fromkeys(_ALL))
    block.__dict__.update(fields)
    if block.meta is None:
        block.meta = {}
    return block


def with_keep(block: ScanBlock, keep: np.ndarray) -> ScanBlock:
    """`block` with `keep` (n_scans, n_beams) bool ANDed into its own `keep` (if it has one)."""
    keep = np.asarray(keep, dtype=bool)
    if keep.shape != block.ranges.shape:
        msg = f"keep has shape {keep.shape}, the block's ranges {block.ranges.shape}"
        raise ScanBlockError(msg)
    out = object.__new__(ScanBlock)
    out.__dict__.update(block.__dict__)
    out.keep = keep if block.keep is None else keep & block.keep
    out.meta = dict(block.meta)
    return out


def _decided(block: ScanBlock, keep: np.ndarray) -> ScanBlock:
    """`with_keep` for a (n_scans, n_beams) bool `keep` made for `block` (no checks): the
    streaming fast path returns one per push."""
    out = object.__new__(ScanBlock)
    fields = out.__dict__
    fields.update(block.__dict__)
    prior = fields["keep"]
    fields["keep"] = keep if prior is None else keep & prior
    fields["meta"] = dict(block.meta)
    return out


def _concat(blocks: Sequence[ScanBlock], fields: Sequence[str] = _PER_SCAN) -> ScanBlock:
    if len(blocks) == 1:
        return blocks[0]
    first = blocks[0]
    out: dict[str, object] = {
        "angles": first.angles,
        "beam_time": first.beam_time,
        "meta": first.meta,
    }
    for name in fields:
        parts = [getattr(b, name) for b in blocks]
        if all(p is not None for p in parts):
            out[name] = np.concatenate(parts)
        elif any(p is not None for p in parts):
            msg = f"stream: field {name!r} is present in some blocks and missing in others"
            raise ScanBlockError(msg)
    return _unchecked(**out)


def _slice(block: ScanBlock, start: int, stop: int | None) -> ScanBlock:
    if start == 0 and (stop is None or stop >= block.n_scans):
        return block
    fields = {name: getattr(block, name) for name in _ALL}
    for name in _PER_SCAN:
        if fields[name] is not None:
            fields[name] = fields[name][start:stop]
    return _unchecked(**fields)


class _Checker:
    """Cheap consistency checks across pushed blocks: same beam layout, time increasing."""

    def __init__(self) -> None:
        self.angles: np.ndarray | None = None
        self.last_t = -np.inf

    def check(self, block: ScanBlock) -> None:
        if not isinstance(block, ScanBlock):
            msg = f"push: expected a ScanBlock, got {type(block).__name__}"
            raise TypeError(msg)
        if self.angles is None:
            self.angles = block.angles
        elif block.angles is not self.angles and not np.array_equal(block.angles, self.angles):
            msg = (
                f"push: the block has a different beam layout ({block.n_beams} beams) "
                f"from the stream's first block ({self.angles.size} beams)"
            )
            raise ScanBlockError(msg)
        if block.n_scans:
            if block.t[0] <= self.last_t:
                msg = f"push: scan time must increase, got t={float(block.t[0])!r} after {float(self.last_t)!r}"
                raise ScanBlockError(msg)
            self.last_t = block.t[-1]

    def reset(self) -> None:
        self.__init__()


class ScanWindowStream:
    """Streaming form of a decision that for scan i reads scans i − lookback … i + lookahead.

    The decision is the batch function itself, run on the held context, the pending scans and
    the new block; a scan is emitted once `lookahead` later scans have arrived (so the output is
    delayed by `lookahead` scans) and `flush()` emits the rest as the batch function treats the
    end of the data. Equal to batch by construction for any split of the stream into blocks.

    Parameters
    ----------
    decide : callable(ScanBlock) -> (n_scans, n_beams) bool
    lookback, lookahead : int — scans.
    needs : fields of the block `decide` reads (only these are joined; a speed-up).
    """

    def __init__(
        self,
        decide: Decide,
        *,
        lookback: int,
        lookahead: int,
        needs: Sequence[str] = _PER_SCAN,
    ) -> None:
        if lookback < 0 or lookahead < 0:
            msg = f"lookback and lookahead must be >= 0, got {lookback}, {lookahead}"
            raise InputError(msg)
        self.decide = decide
        self.lookback, self.lookahead = int(lookback), int(lookahead)
        self.needs = tuple(needs)
        self._check = _Checker()
        self._context: dict[str, np.ndarray] | None = None  # the `needs` of the last scans
        self._pending: list[ScanBlock] = []
        self._n_pending = 0

    @property
    def latency_scans(self) -> int:
        """How many scans a reading waits before its decision is out."""
        return self.lookahead

    def push(self, block: ScanBlock) -> ScanBlock | None:
        """Feed the next block; returns the scans now decided (with `keep`), or None."""
        self._check.check(block)
        if block.n_scans == 0:
            return None
        self._pending.append(block)
        self._n_pending += block.n_scans
        if self._n_pending <= self.lookahead:
            return None
        return self._emit(self._n_pending - self.lookahead)

    def flush(self) -> ScanBlock | None:
        """The end of the stream: decide and return every held scan; the stream starts afresh."""
        out = self._emit(self._n_pending) if self._n_pending else None
        self._context, self._pending, self._n_pending = None, [], 0
        self._check.reset()
        return out

    def _emit(self, k: int) -> ScanBlock:
        ctx = self._context
        c = 0 if ctx is None else len(ctx["ranges"])
        if ctx is None and len(self._pending) == 1:
            work = self._pending[0]
        else:
            arrays = {}
            for name in self.needs:
                parts = [getattr(b, name) for b in self._pending]
                if any(p is None for p in parts):
                    continue
                if ctx is not None and name in ctx:
                    parts.insert(0, ctx[name])
                arrays[name] = parts[0] if len(parts) == 1 else np.concatenate(parts)
            first = self._pending[0]
            work = _unchecked(
                angles=first.angles, beam_time=first.beam_time, meta=first.meta, **arrays
            )
        keep = np.asarray(self.decide(work), dtype=bool)
        # the output: whole pending blocks where the split allows (no copy), else a slice
        rows, m = 0, 0
        while rows < k:
            rows += self._pending[m].n_scans
            m += 1
        head = _concat(self._pending[:m])
        rest = self._pending[m:]
        if rows > k:
            rest.insert(0, _slice(head, k, None))
            head = _slice(head, 0, k)
        out = with_keep(head, keep[c : c + k])
        self._pending = rest
        self._n_pending -= k
        if self.lookback:
            lo, hi = max(0, c + k - self.lookback), c + k
            self._context = {
                name: getattr(work, name)[lo:hi]
                for name in ("ranges", *self.needs)
                if getattr(work, name) is not None
            }
        return out


def chunked_batch(block: ScanBlock, decide: Decide, *, window: int, margin: int) -> np.ndarray:
    """Run `decide` on consecutive chunks of `window` scans (0: the whole block), each seen with
    up to `margin` scans of context on either side; returns the joined keep mask."""
    n = block.n_scans
    if window <= 0 or window >= n:
        return np.asarray(decide(block), dtype=bool)
    keep = np.zeros(block.ranges.shape, dtype=bool)
    for start in range(0, n, window):
        stop = min(n, start + window)
        lo, hi = max(0, start - margin), min(n, stop + margin)
        part = np.asarray(decide(_slice(block, lo, hi)), dtype=bool)
        keep[start:stop] = part[start - lo : stop - lo]
    return keep


class ChunkStream:
    """Streaming form of `chunked_batch`: emits each chunk of `window` scans once `margin` scans
    after it have arrived (latency up to window + margin − 1 scans); `window = 0` holds the whole
    stream and decides it at `flush()` (an offline filter run on a stream)."""

    def __init__(self, decide: Decide, *, window: int, margin: int) -> None:
        if window < 0 or margin < 0:
            msg = f"window and margin must be >= 0, got {window}, {margin}"
            raise InputError(msg)
        self.decide = decide
        self.window, self.margin = int(window), int(margin)
        self._check = _Checker()
        self._context: ScanBlock | None = None
        self._pending: list[ScanBlock] = []
        self._n_pending = 0

    @property
    def latency_scans(self) -> int | None:
        """Worst-case scans a reading waits (None: until the end of the stream)."""
        return None if self.window == 0 else self.window + self.margin - 1

    def push(self, block: ScanBlock) -> ScanBlock | None:
        self._check.check(block)
        if block.n_scans == 0:
            return None
        self._pending.append(block)
        self._n_pending += block.n_scans
        if self.window == 0:
            return None
        outs = []
        while self._n_pending >= self.window + self.margin:
            outs.append(self._emit_chunk())
        return _join_outputs(outs)

    def flush(self) -> ScanBlock | None:
        outs = []
        if self.window == 0:
            if self._n_pending:
                pending = _concat(self._pending)
                outs.append(with_keep(pending, self.decide(pending)))
        else:
            while self._n_pending:
                outs.append(self._emit_chunk())
        self._context, self._pending, self._n_pending = None, [], 0
        self._check.reset()
        return _join_outputs(outs)

    def _emit_chunk(self) -> ScanBlock:
        pending = _concat(self._pending)
        k = min(self.window, pending.n_scans)
        ahead = min(pending.n_scans, k + self.margin)
        seen = _slice(pending, 0, ahead)
        parts = [self._context, seen] if self._context is not None else [seen]
        work = _concat(parts)
        keep = np.asarray(self.decide(work), dtype=bool)
        c = 0 if self._context is None else self._context.n_scans
        out = with_keep(_slice(pending, 0, k), keep[c : c + k])
        if self.margin:
            joined = _concat(parts)
            self._context = _slice(joined, max(0, c + k - self.margin), c + k)
        rest = _slice(pending, k, None) if k < pending.n_scans else None
        self._pending = [rest] if rest is not None else []
        self._n_pending = pending.n_scans - k
        return out


def _join_outputs(outs: list[ScanBlock]) -> ScanBlock | None:
    if not outs:
        return None
    return _concat(outs)


class ChunkedFilter:
    """Base of the streaming classes of the window-decided filters (cas, sor, ror): parameters
    from a params dataclass (plus keyword overrides), a mount, and a `ChunkStream` over the
    subclass's `decide(block) -> keep`. Subclasses set `name` and `params_type`."""

    name: str = ""
    params_type: type = object

    def __init__(
        self, params: object | None = None, *, mount: object | None = None, **overrides: object
    ) -> None:
        params = params or self.params_type()
        self.params = dataclasses.replace(params, **overrides) if overrides else params
        self.mount = mount or Mount()
        self._stream = ChunkStream(
            self.decide, window=self.params.window, margin=self.params.margin
        )

    def decide(self, block: ScanBlock) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def latency_scans(self) -> int | None:
        return self._stream.latency_scans

    def push(self, block: ScanBlock) -> ScanBlock | None:
        return self._stream.push(block)

    def flush(self) -> ScanBlock | None:
        return self._stream.flush()
