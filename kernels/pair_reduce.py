"""Pair reduction: each pair's accumulated contact forces into the two particles (paper eq. 20),
and under the spring law the pair's tangential force and rolling moment, from its history.

With averaging (the paper's rule, the default) the pair's force and torques are divided by its
number of contact points, so the pair force follows the mean depth of its contacts; with summing
they are added as they are.

Spring law (``Features(friction_model="spring")``): one tangential spring per contacting pair,
attached at the pair's contact point (the contact points weighted by their elastic normal forces)
with the pair's normal (the same weights), its stiffness from the Hertz depth that carries the
pair's elastic force, and the normal dashpot with it (``contact_model.make_pair_law``; the contact
points give only the elastic force under this law). A pair with no contact point this
step forgets its spring. Why per pair: an SDF pair touches at many nodes that enter and leave the
contact as the bodies roll; a spring per node would lose its history at every change, and the pair
is the unit that has one normal and one Coulomb limit.

Launch: :func:`reduce_pairs` (zeroes the particles' force and torque, then adds the pairs).
"""

import functools

import warp as wp

from ..restitution import EXPONENT_STEP, EXPONENTS
from .contact_model import (
    make_pair_law,
    no_pull_factor,
    normal_inverse_mass,
    pair_dashpot,
    pair_normal_stiffness,
    pair_rule,
    pair_scale,
    patch_approach,
    patch_energy,
    patch_factors,
    patch_stiffness,
    spread_share,
)
from .pipeline import module_options

wp.set_module_options({"enable_backward": False})


@functools.cache
def make_pair_reduce_kernel(features, deterministic: bool = False):
    """Pair-reduction kernel for the chosen rule and features (a resolved :class:`~sdfdem.Features`)."""
    rule = pair_rule(features)
    patch = features.patch
    rotation, track_energy = features.rotation, features.track_energy
    spring, rolling = features.spring, bool(features.rolling)
    sums, pair_damping = features.pair_sums, features.pair_damping
    pair_law = make_pair_law(features.damping, rolling)
    exponent_count, exponent_first, exponent_step = len(EXPONENTS), float(EXPONENTS[0]), EXPONENT_STEP

    @wp.kernel(enable_backward=False, module="unique", module_options=module_options(deterministic))
    def pair_reduce(
        # Model:
        slots: int,
        thread_count: int,
        dt: float,
        particle_material: wp.array(dtype=int),
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        particle_inv_inertia: wp.array(dtype=wp.vec3),
        material_count: int,
        material_pair_e_star: wp.array(dtype=float),
        material_pair_g_star: wp.array(dtype=float),
        material_pair_damping: wp.array(dtype=float),
        material_pair_friction: wp.array(dtype=float),
        material_pair_rolling: wp.array(dtype=float),
        material_pair_zeta: wp.array(dtype=float),
        # Data in:
        particle_position_in: wp.array(dtype=wp.vec3d),
        particle_orientation_in: wp.array(dtype=wp.quatd),
        particle_velocity_in: wp.array(dtype=wp.vec3),
        particle_angular_velocity_in: wp.array(dtype=wp.vec3),
        pair_total_in: wp.array(dtype=int),
        pair_slot_in: wp.array(dtype=int),
        partner_in: wp.array(dtype=int),
        pair_force_in: wp.array(dtype=wp.vec3),
        pair_torque_i_in: wp.array(dtype=wp.vec3),
        pair_torque_j_in: wp.array(dtype=wp.vec3),
        pair_contacts_in: wp.array(dtype=int),
        pair_energy_in: wp.array(dtype=float),
        pair_normal_in: wp.array(dtype=wp.vec3),
        pair_elastic_in: wp.array(dtype=float),
        pair_point_in: wp.array(dtype=wp.vec3),
        pair_r2_in: wp.array(dtype=float),
        pair_stiffness_in: wp.array(dtype=float),
        pair_damp_force_in: wp.array(dtype=wp.vec3),
        pair_damp_torque_i_in: wp.array(dtype=wp.vec3),
        pair_damp_torque_j_in: wp.array(dtype=wp.vec3),
        pair_depth_in: wp.array(dtype=float),
        pair_moment_in: wp.array(dtype=float),
        pair_unit_force_in: wp.array(dtype=wp.vec3),
        pair_unit_torque_i_in: wp.array(dtype=wp.vec3),
        pair_unit_torque_j_in: wp.array(dtype=wp.vec3),
        # Data in/out (history):
        pair_spring: wp.array(dtype=wp.vec3),
        pair_rolling: wp.array(dtype=wp.vec3),
        # Out:
        particle_force_out: wp.array(dtype=wp.vec3),
        particle_torque_out: wp.array(dtype=wp.vec3),
        energy_out: wp.array(dtype=float),
    ):
        tid = wp.tid()
        for q in range(tid, pair_total_in[0], thread_count):
            p = pair_slot_in[q]
            i = p // slots
            count = pair_contacts_in[p]
            if count == 0:
                if wp.static(spring):  # apart: the pair forgets its springs
                    pair_spring[p] = wp.vec3(0.0)
                    pair_rolling[p] = wp.vec3(0.0)
                continue
            j = partner_in[p]
            mat = particle_material[i] * material_count + particle_material[j]
            e_star = material_pair_e_star[mat]
            k_points = float(0.0)
            if wp.static(sums):
                k_points = pair_stiffness_in[p]
            scale = pair_scale(wp.static(rule), count, k_points, e_star)
            f = scale * pair_force_in[p]
            t_i = scale * pair_torque_i_in[p]
            t_j = scale * pair_torque_j_in[p]
            if wp.static(patch):  # the gradient of the overlap energy c E* T / sqrt(Q)
                ab = patch_factors(pair_moment_in[p], pair_energy_in[p], e_star)
                f = ab[0] * pair_force_in[p] + ab[1] * pair_unit_force_in[p]
                t_i = ab[0] * pair_torque_i_in[p] + ab[1] * pair_unit_torque_i_in[p]
                t_j = ab[0] * pair_torque_j_in[p] + ab[1] * pair_unit_torque_j_in[p]
            w_sum = float(0.0)
            normal = wp.vec3(0.0)
            arm_i = wp.vec3(0.0)
            arm_j = wp.vec3(0.0)
            v_rel = wp.vec3(0.0)
            w_rel = wp.vec3(0.0)
            m_i = particle_mass[i]
            m_j = particle_mass[j]
            f_el = float(0.0)  # the pair's elastic normal force [N] and its points' stiffness sum as the laws read them
            k_el = float(0.0)
            approach = pair_depth_in[p]  # the pair's approach along its normal [m] (patch_approach)
            if wp.static(sums):
                w_sum = pair_elastic_in[p]
                normal = wp.normalize(pair_normal_in[p])
                f_el = scale * w_sum
                k_el = scale * k_points
                arm_i = pair_point_in[p] / w_sum  # the pair's contact point relative to i's centre
                arm_j = arm_i - wp.vec3(particle_position_in[j] - particle_position_in[i])
                v_rel = particle_velocity_in[j] - particle_velocity_in[i]
                if wp.static(rotation):
                    w_i = particle_angular_velocity_in[i]
                    w_j = particle_angular_velocity_in[j]
                    v_rel = v_rel + wp.cross(w_j, arm_j) - wp.cross(w_i, arm_i)
                    w_rel = w_i - w_j
                if wp.static(patch):  # its stiffness reads the exponent from the overlap energy (patch_stiffness)
                    f_el = wp.max(wp.dot(f, normal), 0.0)
                    approach = patch_approach(f_el, pair_moment_in[p], w_sum, ab, pair_depth_in[p])
                    k_el = patch_stiffness(f_el, patch_energy(pair_moment_in[p], pair_energy_in[p], e_star), approach)
            if wp.static(pair_damping):  # the pair's dashpot, calibrated to e, spread over its points
                m_eff = m_i * m_j / (m_i + m_j)
                if wp.static(rotation and patch):  # the patch model: the contact point's effective mass
                    m_eff = 1.0 / (
                        normal_inverse_mass(1.0 / m_i, particle_inv_inertia[i], wp.quat(particle_orientation_in[i]),
                                            arm_i, normal)
                        + normal_inverse_mass(1.0 / m_j, particle_inv_inertia[j], wp.quat(particle_orientation_in[j]),
                                              arm_j, normal))
                c_d = pair_dashpot(material_pair_zeta, mat * exponent_count, exponent_count, exponent_first,
                                   exponent_step, f_el, k_el, approach, wp.static(rule), m_eff)
                per_stiffness = -c_d / pair_stiffness_in[p]
                f_d = per_stiffness * pair_damp_force_in[p]
                t_di = per_stiffness * pair_damp_torque_i_in[p]
                t_dj = per_stiffness * pair_damp_torque_j_in[p]
                if wp.static(patch):  # on a curved patch a share acts at the contact point instead
                    share = spread_share(w_sum, k_points, pair_depth_in[p])
                    f_c = (-c_d * (1.0 - share) * wp.dot(v_rel, normal)) * normal
                    f_d = share * f_d + f_c
                    t_di = share * t_di - wp.cross(arm_i, f_c)
                    t_dj = share * t_dj + wp.cross(arm_j, f_c)
                keep = no_pull_factor(wp.dot(f_d, normal), wp.dot(f, normal))
                f = f + keep * f_d
                if wp.static(rotation):
                    t_i = t_i + keep * t_di
                    t_j = t_j + keep * t_dj
            if wp.static(spring):
                patch_r2 = wp.max(pair_r2_in[p] / w_sum - wp.dot(arm_i, arm_i), 0.0)
                r_i = particle_radius[i]
                r_j = particle_radius[j]
                # rolling inertia: the two bodies about their contact points, as spheres of the bounding radii
                i_i = 1.4 * m_i * r_i * r_i
                i_j = 1.4 * m_j * r_j * r_j
                r_star = r_i * r_j / (r_i + r_j)
                k_n = pair_normal_stiffness(wp.static(rule), f_el, k_el, approach, e_star, r_star)
                out = pair_law(pair_spring[p], pair_rolling[p], normal, v_rel, w_rel, wp.dot(f, normal),
                               f_el, k_n, patch_r2, e_star, material_pair_g_star[mat], r_star,
                               m_i * m_j / (m_i + m_j), i_i * i_j / (i_i + i_j),
                               material_pair_damping[mat], material_pair_friction[mat], material_pair_rolling[mat],
                               dt)
                pair_spring[p] = out.spring
                pair_rolling[p] = out.rolling
                f = f + out.force
                if wp.static(rotation):
                    t_i = t_i - wp.cross(arm_i, out.force) + out.moment
                    t_j = t_j + wp.cross(arm_j, out.force) - out.moment
            wp.atomic_add(particle_force_out, j, f)
            wp.atomic_sub(particle_force_out, i, f)
            if wp.static(rotation):
                wp.atomic_add(particle_torque_out, i, t_i)
                wp.atomic_add(particle_torque_out, j, t_j)
            if wp.static(track_energy):
                if wp.static(patch):
                    wp.atomic_add(energy_out, 0, patch_energy(pair_moment_in[p], pair_energy_in[p], e_star))
                else:
                    wp.atomic_add(energy_out, 0, scale * pair_energy_in[p])

    return pair_reduce


def reduce_pairs(model, state, contacts, pipe) -> None:
    """Particle contact force and torque from the pair sums (walls add theirs after)."""
    m, s, c = model, state, contacts
    s.force.zero_()
    s.torque.zero_()
    if m.features.track_energy:
        c.elastic_energy.zero_()
    pipe.launch(
        make_pair_reduce_kernel(m.features, pipe.deterministic),
        dim=pipe.reduce_threads,
        inputs=[c.neighbors_per_particle, pipe.reduce_threads, pipe.dt, m.particle_material, m.particle_radius,
                m.particle_mass, m.particle_inv_inertia, len(m.materials), m.material_pair_e_star,
                m.material_pair_g_star, m.material_pair_damping, m.material_pair_friction, m.material_pair_rolling,
                m.material_pair_zeta, s.position, s.orientation, s.velocity, s.angular_velocity, c.pair_total,
                c.pair_slot, c.partner, c.pair_force, c.pair_torque_i, c.pair_torque_j, c.pair_contacts,
                c.pair_energy, c.pair_normal, c.pair_elastic, c.pair_point, c.pair_r2, c.pair_stiffness,
                c.pair_damp_force, c.pair_damp_torque_i, c.pair_damp_torque_j, c.pair_depth, c.pair_moment,
                c.pair_unit_force, c.pair_unit_torque_i, c.pair_unit_torque_j, c.pair_spring, c.pair_rolling],
        outputs=[s.force, s.torque, c.elastic_energy],
    )
