"""The pair dashpot's damping ratio for a restitution coefficient, calibrated by integrating the contact.

A pair whose elastic normal force grows as a power of the overlap, F = K d^n, damped by one dashpot
``c = 2 zeta sqrt(m* k)`` on its normal velocity with ``k = dF/dd`` its own stiffness, rebounds with
a coefficient of restitution that depends on zeta and n only (not on the impact speed, the mass or
K: in the units x = d / d0, t / t0 with K d0^n = m* v0^2 / d0 and t0 = d0 / v0 the motion is
``x'' = -x^n - 2 zeta sqrt(n x^(n-1)) x'``, x(0) = 0, x'(0) = 1). The dashpot never pulls: the total
normal force is clipped at zero, as the kernels do. :func:`restitution_curve` integrates that
equation (RK4) for a grid of damping ratios and exponents; :func:`damping_ratios` inverts it for a
material pair's e, one ratio per exponent of :data:`EXPONENTS`, which the kernels interpolate at each
pair's own exponent (n = 1: a flat face on a flat face under summing; 1.5: Hertz; 2.5: the summing
rule on curved surfaces).
"""

from __future__ import annotations

import functools

import numpy as np

#: Exponents n of the calibration table (uniform, so the kernels index it directly).
EXPONENTS = np.linspace(1.0, 3.0, 9)
EXPONENT_STEP = float(EXPONENTS[1] - EXPONENTS[0])
#: Damping ratios the calibration integrates, denser at the small ratios of high restitution.
_ZETA = 4.0 * np.linspace(0.0, 1.0, 161) ** 2
_DT = 2e-3  # dimensionless time step of the calibration (RK4; e converged to 1e-6)


@functools.cache
def restitution_curve() -> tuple[np.ndarray, np.ndarray]:
    """(zeta grid (Z,), restitution e[n, zeta] (len(EXPONENTS), Z)) of the clipped power-law contact."""
    n = EXPONENTS[:, None] * np.ones_like(_ZETA)[None, :]
    zeta = np.ones_like(EXPONENTS)[:, None] * _ZETA[None, :]
    x = np.zeros_like(n)
    v = np.ones_like(n)
    e = np.full_like(n, np.nan)

    def accel(x, v):
        xp = np.maximum(x, 0.0)
        force = xp**n + 2.0 * zeta * np.sqrt(n * xp ** (n - 1.0)) * v
        return -np.maximum(force, 0.0)

    for _ in range(100000):
        k1x, k1v = v, accel(x, v)
        k2x, k2v = v + 0.5 * _DT * k1v, accel(x + 0.5 * _DT * k1x, v + 0.5 * _DT * k1v)
        k3x, k3v = v + 0.5 * _DT * k2v, accel(x + 0.5 * _DT * k2x, v + 0.5 * _DT * k2v)
        k4x, k4v = v + _DT * k3v, accel(x + _DT * k3x, v + _DT * k3v)
        x_new = x + _DT / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        v_new = v + _DT / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        out = np.isnan(e) & (x_new <= 0.0) & (v_new < 0.0)
        if out.any():
            frac = x[out] / (x[out] - x_new[out])  # the exit speed, interpolated at x = 0
            e[out] = -(v[out] + frac * (v_new[out] - v[out]))
        # separating with the force clipped to zero: it stays clipped (the dashpot term, ~x^((n-1)/2),
        # outlasts the spring term, ~x^n), so the body leaves at its present speed
        coasting = np.isnan(e) & (v_new < 0.0) & (accel(x_new, v_new) == 0.0)
        e[coasting] = -v_new[coasting]
        x, v = x_new, v_new
        if not np.isnan(e).any():
            break
    return _ZETA.copy(), e


def damping_ratios(restitution: float) -> np.ndarray:
    """Damping ratio zeta per exponent of :data:`EXPONENTS` that gives ``restitution`` (in (0, 1]), shape (K,)."""
    zeta, e = restitution_curve()
    if restitution >= 1.0:
        return np.zeros(len(EXPONENTS))
    out = np.empty(len(EXPONENTS))
    for k in range(len(EXPONENTS)):
        # e falls monotonically with zeta: interpolate zeta(e) on the reversed curve
        out[k] = np.interp(restitution, e[k, ::-1], zeta[::-1])
    return out


__all__ = ["EXPONENTS", "EXPONENT_STEP", "damping_ratios", "restitution_curve"]
