"""Random smooth, complex-safe maps, metrics and potentials for the theory tests.

Every function is built from ``tanh``, ``exp``, ``sin`` and polynomials so that the
core's complex-step derivatives are exact to rounding, and test tolerances can be
tight. Hypothesis draws a seed and dimensions; numpy builds the system from the seed.
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from rmp_drake.core import CallableMap

seeds = st.integers(min_value=0, max_value=2**32 - 1)
dims = st.integers(min_value=1, max_value=4)


class RandomMap:
    """``ψ(x) = A₂ tanh(A₁ x + b) + C x``: a smooth nonlinear map ``Rⁿ → Rᵐ``."""

    def __init__(self, rng: np.random.Generator, n: int, m: int) -> None:
        h = 3
        self.A1 = rng.normal(size=(h, n))
        self.b = rng.normal(size=h)
        self.A2 = rng.normal(size=(m, h))
        self.C = rng.normal(size=(m, n))
        self.n, self.m = n, m

    def __call__(self, x):
        return self.A2 @ np.tanh(self.A1 @ x + self.b) + self.C @ x

    def jacobian(self, x):
        t = np.tanh(self.A1 @ x + self.b)
        return self.A2 @ ((1 - t**2)[:, None] * self.A1) + self.C

    def jdot_xdot(self, x, xd):
        """Exact second derivative along ``ẋ``: ``A₂ (−2 t (1 − t²) (A₁ẋ)²)``."""
        t = np.tanh(self.A1 @ x + self.b)
        u = self.A1 @ xd
        return self.A2 @ (-2 * t * (1 - t**2) * u**2)

    def task_map(self) -> CallableMap:
        """This map as a core task map with its exact derivatives."""
        return CallableMap(self, self.m, self.jacobian, self.jdot_xdot)

    def Jdot(self, x, xd):
        """The matrix ``J̇ = d/dt J(x(t))``."""
        t = np.tanh(self.A1 @ x + self.b)
        u = self.A1 @ xd
        return self.A2 @ ((-2 * t * (1 - t**2) * u)[:, None] * self.A1)


class RandomMetric:
    """``G(x, ẋ) = R(x) + Lᵀ D(x, ẏ) L`` with ``d_j = e^{a_jᵀx} (c₀ + ẏ_j²)``, ``ẏ = Lẋ``.

    ``ẏ_j ∂d_j/∂ẏ_j = 2 e^{a_jᵀx} ẏ_j² ≥ 0``: the form of Theorem 2. ``R(x) ≻ 0``.
    With ``velocity_dependent=False`` the ``ẏ²`` factor is dropped.
    """

    def __init__(self, rng, m: int, velocity_dependent: bool = True) -> None:
        k = m + 1
        self.P = rng.normal(size=(m, m)) + 2 * np.eye(m)
        self.p = 0.5 * rng.normal(size=(m, m))
        self.L = rng.normal(size=(k, m))
        self.a = 0.5 * rng.normal(size=(k, m))
        self.c0 = rng.uniform(0.2, 1.0)
        self.velocity_dependent = velocity_dependent
        self.m = m

    def __call__(self, x, xd):
        scale = np.exp(self.p @ np.sin(x))
        R = self.P.T @ (scale[:, None] * self.P)
        yd = self.L @ xd
        d = np.exp(self.a @ x) * (self.c0 + (yd**2 if self.velocity_dependent else 0.0))
        return R + self.L.T @ (d[:, None] * self.L)


class RandomPotential:
    """``Φ(x) = ½ xᵀ Q x + Σ sin(vᵢᵀ x)`` and a constant damping ``B = SᵀS``."""

    def __init__(self, rng, m: int) -> None:
        Q = rng.normal(size=(m, m))
        self.Q = Q @ Q.T + np.eye(m)
        self.V = rng.normal(size=(2, m))
        S = rng.normal(size=(m, m))
        self.B0 = S.T @ S

    def __call__(self, x):
        return 0.5 * x @ self.Q @ x + np.sum(np.sin(self.V @ x))

    def damping(self, x, xd):
        return self.B0


def random_state(rng, n: int, scale: float = 1.0):
    """A random ``(x, ẋ)`` pair."""
    return scale * rng.normal(size=n), scale * rng.normal(size=n)


def rk4(fn, state, dt: float, steps: int):
    """Classic RK4 for ``ṡ = fn(s)``; returns the list of states."""
    out = [state]
    for _ in range(steps):
        k1 = fn(state)
        k2 = fn(state + 0.5 * dt * k1)
        k3 = fn(state + 0.5 * dt * k2)
        k4 = fn(state + dt * k3)
        state = state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(state)
    return out
