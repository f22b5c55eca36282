"""A bounded queue between the live loop's threads that drops its oldest item when full.

Dropping the oldest keeps latency bounded: a consumer that falls behind sees the newest
frames, and the producer (a camera on its own clock) never waits. A consumer that must see
every item (a wall that records every frame) is fed with :meth:`put_wait` instead, which
waits for room.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")

__all__ = ["Closed", "DropOldestQueue"]


class Closed(Exception):  # noqa: N818 - a state, not a failure
    """The queue was closed and everything in it has been taken."""


class DropOldestQueue(Generic[T]):
    def __init__(self, size: int) -> None:
        if size < 1:
            raise ValueError("a queue needs room for at least one item")
        self._items: deque[T] = deque()
        self._size = size
        self._ready = threading.Condition()
        self._closed = False
        self.dropped = 0

    def put(self, item: T) -> None:
        """Add ``item``; when full, the oldest item is dropped (and counted)."""
        with self._ready:
            if len(self._items) >= self._size:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self._ready.notify_all()

    def put_wait(self, item: T, stop: threading.Event) -> None:
        """Add ``item`` once there is room; give up when ``stop`` is set or the queue closes."""
        with self._ready:
            while len(self._items) >= self._size and not (self._closed or stop.is_set()):
                self._ready.wait(0.05)
            if not (self._closed or stop.is_set()):
                self._items.append(item)
                self._ready.notify_all()

    def take(self) -> T:
        """The oldest item, waiting as long as it takes; :class:`Closed` once the queue is
        closed and empty."""
        with self._ready:
            self._ready.wait_for(lambda: self._items or self._closed)
            return self._pop()

    def get(self, timeout_s: float) -> T | None:
        """The oldest item, waiting up to ``timeout_s`` (None when none came); :class:`Closed`
        once the queue is closed and empty."""
        with self._ready:
            if not self._ready.wait_for(lambda: self._items or self._closed, timeout_s):
                return None
            return self._pop()

    def _pop(self) -> T:
        """The oldest item, under the lock once there is one or the queue is closed."""
        if not self._items:
            raise Closed
        item = self._items.popleft()
        self._ready.notify_all()
        return item

    def close(self) -> None:
        """No more items will come; takers get what is left, then :class:`Closed`."""
        with self._ready:
            self._closed = True
            self._ready.notify_all()
