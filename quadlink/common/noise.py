"""Counter-based normal numbers: the sensor noise of a simulated vehicle as a pure function of
(seed, period, channel), so that a vehicle's noise never depends on the order in which vehicles
are flown, on the thread or the Dask worker that flies it, or on the path (Python or compiled:
quadlink.batch compiles gauss, quadlink.simulate calls it). Pure.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import cos, log, sqrt

_M32 = 0xFFFFFFFF


def _h32(x: int) -> int:
    """A 32-bit integer hash (Wellons' lowbias32: xor-shift, multiply). Every product's low 32
    bits are kept, which int64 arithmetic that wraps (numba's) and Python's exact integers
    agree on, so the compiled and the Python path give the same words."""
    x &= _M32
    x ^= x >> 16
    x = (x * 0x7FEB352D) & _M32
    x ^= x >> 15
    x = (x * 0x846CA68B) & _M32
    return x ^ (x >> 16)


def gauss(seed: int, k: int, j: int) -> float:
    """A standard normal number for (seed >= 0, period k, channel j): Box-Muller of two uniform
    numbers of 53 bits, each from two words hashed from the counter. The same in Python and
    compiled, whatever the order in which numbers are asked for."""
    base = _h32(_h32(_h32(seed) ^ (seed >> 32)) ^ k)
    j4 = 4 * j
    w0, w1 = _h32(base ^ _h32(j4)), _h32(base ^ _h32(j4 + 1))
    w2, w3 = _h32(base ^ _h32(j4 + 2)), _h32(base ^ _h32(j4 + 3))
    u1 = ((w0 >> 5) * 67108864 + (w1 >> 6) + 1) / 9007199254740992.0  # (0, 1]
    u2 = ((w2 >> 5) * 67108864 + (w3 >> 6)) / 9007199254740992.0
    return sqrt(-2.0 * log(u1)) * cos(6.283185307179586 * u2)


def noisy(s: Sequence[float], sigma: Sequence[float], seed: int, k: int) -> tuple[float, ...]:
    """State s with each component j offset by sigma[j] gauss(seed, k, j), as quadlink.batch
    offsets what its laws see."""
    return tuple(s[j] + sigma[j] * gauss(seed, k, j) for j in range(12))
