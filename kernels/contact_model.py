"""Contact force law at one contact point (paper eqs. 10-17, with eq. 11 corrected).

Normal: Hertz, ``F_el = (4/3) E* sqrt(R* d) d`` (i.e. ``k_n = (4/3) E* sqrt(R* d)``), plus viscous
damping ``-C_n v_n`` with ``C_n = beta sqrt(5 m* k_n)`` and ``beta = -ln(e) / sqrt(ln(e)^2 + pi^2)``
(eq. 13; zero for e = 1). Tangential: regularised Coulomb friction (eq. 17) of magnitude
``mu max(F_n, 0)`` opposing the sliding velocity, scaled by ``(v_t / v_eps)(2 - v_t / v_eps)`` below
``v_eps``. Each physics term is compiled only when the scene uses it (``wp.static`` switches).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

_CACHE = {}


def make_contact_force(damping: bool, friction: bool, area: bool = False):
    """Return a ``@wp.func`` computing the force on the node body at one contact point.

    With ``area`` the elastic term is the local pressure ``E* sqrt(d) / (pi sqrt(R*))`` times the
    node's area weight (passed as ``area_weight``), and the damping a dashpot of the node's own
    stiffness ``d F_el / d d`` (its restitution is not calibrated to e).

    The returned function has signature
    ``(depth, normal, elastic_scale, area_weight, v_rel, e_star, r_star, m_star, beta, mu, v_eps) -> wp.vec3``
    where ``normal`` is the unit normal from the SDF body A to the node body B (outward of A),
    ``elastic_scale`` multiplies the Hertz term (|grad SDF| for the potential-consistent normal
    force, 1 for the paper's), ``v_rel = v_B - v_A`` at the contact point, and the result is the
    force [N] on B (A receives its negative).
    """
    key = (bool(damping), bool(friction), bool(area))
    if key in _CACHE:
        return _CACHE[key]

    @wp.func
    def contact_force(
        depth: float,
        normal: wp.vec3,
        elastic_scale: float,
        area_weight: float,
        v_rel: wp.vec3,
        e_star: float,
        r_star: float,
        m_star: float,
        beta: float,
        mu: float,
        v_eps: float,
    ) -> wp.vec3:
        v_n = wp.dot(v_rel, normal)
        if wp.static(area):
            f_n = elastic_scale * area_weight * e_star * wp.sqrt(depth / r_star) / wp.pi
            if wp.static(damping):
                k_node = 0.5 * area_weight * e_star / (wp.pi * wp.sqrt(r_star * depth))
                f_n = f_n - beta * wp.sqrt(5.0 * m_star * k_node) * v_n
        else:
            k_n = (4.0 / 3.0) * e_star * wp.sqrt(r_star * depth)
            f_n = elastic_scale * k_n * depth
            if wp.static(damping):
                f_n = f_n - beta * wp.sqrt(5.0 * m_star * k_n) * v_n
        force = f_n * normal
        if wp.static(friction):
            v_t = v_rel - v_n * normal
            speed = wp.length(v_t)
            f_c = mu * wp.max(f_n, 0.0)
            if speed >= v_eps:
                force = force - (f_c / speed) * v_t
            elif speed > 0.0:
                force = force - (f_c / v_eps) * (2.0 - speed / v_eps) * v_t
        return force

    _CACHE[key] = contact_force
    return contact_force


@wp.func
def hertz_energy(depth: float, e_star: float, r_star: float) -> float:
    """Elastic energy stored at one Hertz contact point, (8/15) E* sqrt(R*) d^(5/2) [J]."""
    return (8.0 / 15.0) * e_star * wp.sqrt(r_star) * depth * depth * wp.sqrt(depth)


@wp.func
def pressure_energy(depth: float, e_star: float, r_star: float, area_weight: float) -> float:
    """Elastic energy of a node of the area model, A (2/3) E* d^(3/2) / (pi sqrt(R*)) [J]."""
    return area_weight * (2.0 / 3.0) * e_star * depth * wp.sqrt(depth / r_star) / wp.pi


_ENERGY_CACHE = {}


def make_contact_energy(area: bool):
    """``@wp.func (depth, e_star, r_star, area_weight) -> float``: the elastic energy of one contact
    point for the chosen contact model (Hertz per node, or the area model's pressure)."""
    if area in _ENERGY_CACHE:
        return _ENERGY_CACHE[area]

    @wp.func
    def contact_energy(depth: float, e_star: float, r_star: float, area_weight: float) -> float:
        if wp.static(area):
            return pressure_energy(depth, e_star, r_star, area_weight)
        return hertz_energy(depth, e_star, r_star)

    _ENERGY_CACHE[area] = contact_energy
    return contact_energy
