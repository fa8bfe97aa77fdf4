"""Fixed-step classical Runge-Kutta (RK4) on tuples of floats. Pure.

Butcher tableau (Kutta 1901), held against any textbook:
    0   |
    1/2 | 1/2
    1/2 | 0    1/2
    1   | 0    0    1
    ----+-------------------
        | 1/6  1/3  1/3  1/6
The input is held constant over the step (zero-order hold). Plain sequences, not numpy arrays:
at 12 states numpy's per-call overhead costs more than the arithmetic (DESIGN.md, performance);
zip(strict=False) because the strict check alone costs a tenth of a step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

Vector = Sequence[float]


def rk4_step(
    f: Callable[[float, Sequence[float]], Vector], t: float, y: Sequence[float], h: float
) -> Vector:
    """One RK4 step of y' = f(t, y) from t to t + h."""
    h2 = 0.5 * h
    k1 = f(t, y)
    k2 = f(t + h2, [a + h2 * b for a, b in zip(y, k1, strict=False)])
    k3 = f(t + h2, [a + h2 * b for a, b in zip(y, k2, strict=False)])
    k4 = f(t + h, [a + h * b for a, b in zip(y, k3, strict=False)])
    h6 = h / 6.0
    return [
        a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
        for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=False)
    ]
