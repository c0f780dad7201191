"""The numba compilation modes of every kernel and compiled step of the package.

Compiled without numba's reference counting (_nrt=False): the step's functions allocate nothing
and only take views of the arrays they are given, and with it every array argument and slice
cost an incref/decref call (about a quarter of the compiled step's time). IEEE division
(error_model="numpy"): no zero-division branch per division, the same result wherever the
division is defined. jit_alloc: for the few loops that allocate their outputs.
keyed: cached under a directory keyed by the whole package's source (jit_cache.py says why).
"""
from __future__ import annotations

import numba

from .jit_cache import keyed

jit = keyed(numba.njit(cache=True, fastmath=False, nogil=True, _nrt=False, error_model="numpy"))
# the small scalar kernels of the hot path, inlined into their callers by numba itself
jit_inline = keyed(numba.njit(cache=True, fastmath=False, nogil=True, inline="always", _nrt=False, error_model="numpy"))
jit_alloc = keyed(numba.njit(cache=True, fastmath=False, nogil=True))
