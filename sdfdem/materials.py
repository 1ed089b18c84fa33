"""Materials and the contact properties of a pair of materials."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import InputError

#: Densities [kg/m^3] and Young's moduli [Pa] a material may have: outside, the float32 contact
#: arithmetic under- or overflows (and no granular solid lies there).
DENSITY_RANGE = (1.0, 1e5)
MODULUS_RANGE = (1e2, 1e13)


def _finite(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"material {name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise InputError(f"material {name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class Material:
    """Bulk and surface properties of a particle or wall material (SI units).

    Attributes:
        density: mass density [kg/m^3], > 0.
        youngs_modulus: Young's modulus E [Pa], > 0.
        poisson_ratio: Poisson's ratio nu, in (-1, 0.5).
        restitution: coefficient of restitution e of the damping model (eq. 13), in (0, 1];
            1 means no damping.
        friction: Coulomb friction coefficient mu, >= 0.
        rolling_friction: rolling-resistance coefficient mu_r, >= 0 (dimensionless: the largest
            rolling moment is mu_r R* F_n); 0 (the default) means none.
        name: label used in messages.
    """

    density: float
    youngs_modulus: float
    poisson_ratio: float
    restitution: float = 1.0
    friction: float = 0.0
    name: str = "material"
    rolling_friction: float = 0.0

    def __post_init__(self):
        rho = _finite("density", self.density)
        if not DENSITY_RANGE[0] <= rho <= DENSITY_RANGE[1]:
            raise InputError(f"material {self.name!r}: density must lie in [{DENSITY_RANGE[0]:g}, "
                             f"{DENSITY_RANGE[1]:g}] kg/m^3 (aerogels to the densest metals), got {self.density!r}")
        e = _finite("youngs_modulus", self.youngs_modulus)
        if not MODULUS_RANGE[0] <= e <= MODULUS_RANGE[1]:
            raise InputError(f"material {self.name!r}: youngs_modulus must lie in [{MODULUS_RANGE[0]:g}, "
                             f"{MODULUS_RANGE[1]:g}] Pa (soft gels to diamond), got {self.youngs_modulus!r}")
        nu = _finite("poisson_ratio", self.poisson_ratio)
        if not -1.0 < nu < 0.5:
            raise InputError(
                f"material {self.name!r}: poisson_ratio must lie in (-1, 0.5) (0.5 is incompressible, "
                f"where the Hertz modulus diverges), got {self.poisson_ratio!r}"
            )
        eps = _finite("restitution", self.restitution)
        if not 0.0 < eps <= 1.0:
            raise InputError(
                f"material {self.name!r}: restitution must lie in (0, 1] (1 = elastic), got {self.restitution!r}"
            )
        mu = _finite("friction", self.friction)
        if mu < 0.0:
            raise InputError(f"material {self.name!r}: friction must be >= 0, got {self.friction!r}")
        mu_r = _finite("rolling_friction", self.rolling_friction)
        if mu_r < 0.0:
            raise InputError(f"material {self.name!r}: rolling_friction must be >= 0, got {self.rolling_friction!r}")
        for field_name, v in (("density", rho), ("youngs_modulus", e), ("poisson_ratio", nu),
                              ("restitution", eps), ("friction", mu), ("rolling_friction", mu_r)):
            object.__setattr__(self, field_name, v)

    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + nu)) [Pa]."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


def effective_modulus(a: Material, b: Material) -> float:
    """Hertz effective modulus E*, with 1/E* = (1 - nu_a^2)/E_a + (1 - nu_b^2)/E_b [Pa]."""
    return 1.0 / ((1.0 - a.poisson_ratio**2) / a.youngs_modulus + (1.0 - b.poisson_ratio**2) / b.youngs_modulus)


def effective_shear_modulus(a: Material, b: Material) -> float:
    """Mindlin's effective shear modulus G*, with 1/G* = (2 - nu_a)/G_a + (2 - nu_b)/G_b [Pa]."""
    return 1.0 / ((2.0 - a.poisson_ratio) / a.shear_modulus + (2.0 - b.poisson_ratio) / b.shear_modulus)


def damping_ratio(restitution: float) -> float:
    """beta = -ln(e) / sqrt(ln(e)^2 + pi^2) >= 0 of eq. 13 (0 for e = 1)."""
    if restitution >= 1.0:
        return 0.0
    ln_e = math.log(restitution)
    return -ln_e / math.sqrt(ln_e * ln_e + math.pi * math.pi)
