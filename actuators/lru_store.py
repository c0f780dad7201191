"""A least-recently-used store for what a process computes once per distinct input: the
generated gait cycles (gaits/cache.py), the feedforward tables (robot/feedforward.py), a
recording's run property (tools/recording/rrd.py) and its static content
(tools/recording/static_content.py).

Each caller makes its own key where functools.lru_cache, keyed by the call's arguments,
cannot serve: the gait and feedforward stores by a digest of inputs that are not hashable as
they stand (arrays, files, code), the run property by the RunConfig's repr (equal configs
can differ in repr and so in JSON), the static content by a small tuple (the model object's
id, the scheme). The lock
guards the store, not the computation: two threads missing the same key both compute it,
and the later `put` keeps its (equal) result.
"""
from __future__ import annotations

import collections
import threading


class LruStore:
    def __init__(self):
        self._items: collections.OrderedDict = collections.OrderedDict()
        self._lock = threading.Lock()

    def get(self, key):
        """The value stored under key (now the most recently used), or None."""
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
            return hit

    def put(self, key, value, max_items: int) -> None:
        """Store value under key, then let the least recently used go beyond max_items (the
        caller's bound, read at each put, so that a caller's setting can change)."""
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > max_items:
                self._items.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()

    def __len__(self) -> int:
        return len(self._items)
