"""Time-step guidance from the physics, and the limits the simulator checks a run against.

- Rayleigh time step of a particle (shear-wave transit): ``pi r sqrt(rho / G) / (0.1631 nu + 0.8766)``
  with r the volume-equivalent radius (the smallest characteristic size for a compact shape);
- Hertz contact time of two particles meeting at speed v:
  ``t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5)``, taken for the scene's stiffest, lightest pair at the
  largest expected impact speed.

A time step is accepted when ``dt <= RAYLEIGH_FRACTION * t_R`` and ``dt <= t_c / STEPS_PER_CONTACT``.
The suggested time step is the smaller of the two limits.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .materials import Material, effective_modulus

#: Largest accepted dt as a fraction of the Rayleigh time step (common guidance: 0.2 to 0.4).
RAYLEIGH_FRACTION = 0.3
#: Fewest time steps a contact at the expected impact speed must last.
STEPS_PER_CONTACT = 10


class TimeStepWarning(UserWarning):
    """The time step exceeds the guidance (raised as an error with ``strict_dt=True``)."""


def rayleigh_time_step(material: Material, radius: float) -> float:
    """Rayleigh time step [s] of a particle of ``radius`` [m] made of ``material``."""
    nu = material.poisson_ratio
    return math.pi * radius * math.sqrt(material.density / material.shear_modulus) / (0.1631 * nu + 0.8766)


def hertz_contact_time(m_star: float, r_star: float, e_star: float, speed: float) -> float:
    """Duration [s] of an elastic Hertz impact at normal ``speed`` [m/s] (effective mass, radius, modulus)."""
    return 2.868 * (m_star**2 / (r_star * e_star**2 * max(speed, 1e-12))) ** 0.2


@dataclass(frozen=True)
class TimeStepReport:
    dt: float
    """The time step checked [s]."""
    rayleigh: float
    """Smallest Rayleigh time step of the particles [s]."""
    contact_time: float
    """Shortest Hertz contact time at the expected impact speed [s]."""
    impact_speed: float
    """The expected impact speed used [m/s]."""
    suggested: float
    """min(RAYLEIGH_FRACTION * rayleigh, contact_time / STEPS_PER_CONTACT) [s]."""

    @property
    def ok(self) -> bool:
        return self.dt <= self.suggested * (1.0 + 1e-9)

    def message(self) -> str:
        return (f"time step dt = {self.dt:.3g} s exceeds the guidance: the Rayleigh time step is {self.rayleigh:.3g} s "
                f"(dt should be <= {RAYLEIGH_FRACTION} of it) and a Hertz contact at {self.impact_speed:.3g} m/s lasts "
                f"{self.contact_time:.3g} s (dt should be <= 1/{STEPS_PER_CONTACT} of it); use dt <= "
                f"{self.suggested:.3g} s, or pass impact_speed= if impacts are slower")


def check_time_step(dt: float, materials: list[Material], particle_material: np.ndarray, volume: np.ndarray,
                    radius: np.ndarray, mass: np.ndarray, wall_materials: list[int], impact_speed: float,
                    strict: bool) -> TimeStepReport:
    """Compare ``dt`` with the Rayleigh and Hertz limits of the scene; warn (or raise if ``strict``)."""
    r_eq = (3.0 * volume / (4.0 * math.pi)) ** (1.0 / 3.0)
    rayleigh = min(rayleigh_time_step(materials[m], r) for m, r in zip(particle_material, r_eq))
    # the shortest contact: lightest, smallest, stiffest particle against its own kind or a wall
    contact = math.inf
    for m in np.unique(particle_material):
        sel = particle_material == m
        k = int(np.argmin(mass[sel] / radius[sel]))
        mi, ri = float(mass[sel][k]), float(radius[sel][k])
        partners = [(materials[m], 0.5 * mi, 0.5 * ri)] + [(materials[w], mi, ri) for w in wall_materials]
        for other, m_star, r_star in partners:
            contact = min(contact, hertz_contact_time(m_star, r_star, effective_modulus(materials[m], other),
                                                      impact_speed))
    report = TimeStepReport(dt=dt, rayleigh=rayleigh, contact_time=contact, impact_speed=impact_speed,
                            suggested=min(RAYLEIGH_FRACTION * rayleigh, contact / STEPS_PER_CONTACT))
    if not report.ok:
        if strict:
            raise InputError(report.message())
        warnings.warn(report.message(), TimeStepWarning, stacklevel=3)
    return report
