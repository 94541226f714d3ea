"""Consumers behind bounded queues, so that the thread that reads a port never waits for them.

An acquisition reads the port on its own thread (`workbench record`: the main thread reads and
does nothing else) and hands every scan to `Stage`s: the recorder, the live map. A stage runs
its function on its own thread behind a bounded queue; for a device (``wait=False``)
`Stage.offer` never blocks: a scan that finds the queue full is dropped and counted
(`Stage.dropped`), and the reader goes on. A source that can wait (a file, the simulator:
``wait=True``) waits for room instead, so nothing of it is dropped. The queue bounds the memory
a stalled consumer can cost (`capacity` items).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["Stage"]

_STOP = object()


class Stage:
    """`fn(item)` for every item offered, on a thread of its own, in order.

    Parameters
    ----------
    name : str
        The thread's name (and the stage's in messages).
    fn : callable
        Called with each item; an exception stops the stage (later items are dropped and
        counted) and is raised again by `close`.
    capacity : int
        Items that may wait; an item offered to a full queue is dropped (or, with `wait`,
        waits for room).
    wait : bool
        True for a source that loses nothing by waiting (a file): `offer` blocks while the
        queue is full instead of dropping.
    """

    def __init__(
        self, name: str, fn: Callable[[Any], None], *, capacity: int, wait: bool = False
    ) -> None:
        if capacity < 1:
            msg = f"{name}: a queue holds at least 1 item, got {capacity}"
            raise ValueError(msg)
        self.name = name
        self.capacity = capacity
        self.wait = wait
        self._fn = fn
        self._queue: queue.Queue[Any] = queue.Queue(capacity)
        #: items offered to a full queue (or after the stage failed)
        self.dropped = 0
        #: items `fn` finished
        self.done = 0
        #: the most items that waited at once
        self.peak = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def offer(self, item: Any) -> bool:
        """Queue `item` for the stage; False (and counted in `dropped`) when the queue is full
        or the stage has failed. Never blocks, unless the stage was made with `wait`."""
        if self.error is not None:
            self.dropped += 1
            return False
        try:
            if self.wait:
                while self.error is None:
                    try:
                        self._queue.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                else:
                    self.dropped += 1
                    return False
            else:
                self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1
            return False
        self.peak = max(self.peak, self._queue.qsize())
        return True

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            if self.error is not None:
                self.dropped += 1
                continue
            try:
                self._fn(item)
            except BaseException as err:  # handed to the caller by close()
                self.error = err
                continue
            self.done += 1

    def close(self) -> None:
        """Let the stage finish what is queued, stop its thread, and raise its error if it
        had one."""
        if self._thread.is_alive():
            self._queue.put(_STOP)  # blocks only until the stage takes one more item
            self._thread.join()
        if self.error is not None:
            raise self.error
