"""actuators/lru_store.py: what is let go is the least recently used, not the oldest stored."""
from mckibben_biped.actuators.lru_store import LruStore


def test_a_get_keeps_an_entry_and_the_least_recently_used_goes():
    s = LruStore()
    s.put(b"a", 1, 2)
    s.put(b"b", 2, 2)
    assert s.get(b"a") == 1          # a is now the most recently used
    s.put(b"c", 3, 2)
    assert len(s) == 2 and s.get(b"b") is None and s.get(b"a") == 1 and s.get(b"c") == 3
    s.put(b"d", 4, 1)                # a smaller bound at a put lets the rest go
    assert len(s) == 1 and s.get(b"d") == 4
    s.clear()
    assert len(s) == 0 and s.get(b"d") is None
