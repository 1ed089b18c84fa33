"""Plane walls: every surface node of every particle tested against each active plane.

A plane is a point and a unit normal pointing into the domain; a node below the plane by s > 0
is a contact of depth s with normal n, contact point ``node + (s/2) n`` (as eq. 9 with an exact
distance). The wall is rigid and immovable: R* = R_i and m* = m_i. Contact points of one
(particle, plane) pair are accumulated and then averaged or summed like particle pairs (eq. 20);
the reaction on each plane is accumulated for reporting (e.g. the floor's normal force).
"""

import functools

import warp as wp

from .contact_model import hertz_energy, make_contact_force

wp.set_module_options({"enable_backward": False})


@functools.lru_cache(maxsize=None)
def make_plane_contact_kernel(damping: bool, friction: bool, rotation: bool, track_energy: bool, track_depth: bool):
    """Kernel over (particle, node): accumulate plane contacts into per-(particle, plane) sums."""
    contact_force = make_contact_force(damping, friction)

    @wp.kernel(enable_backward=False, module="unique", module_options={"enable_backward": False})
    def plane_contacts(
        # Model:
        shape_node_start: wp.array(dtype=int),
        shape_node_count: wp.array(dtype=int),
        node_position: wp.array(dtype=wp.vec3),
        particle_shape: wp.array(dtype=int),
        particle_material: wp.array(dtype=int),
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        material_count: int,
        material_pair_e_star: wp.array(dtype=float),
        material_pair_damping: wp.array(dtype=float),
        material_pair_friction: wp.array(dtype=float),
        friction_speed: float,
        max_nodes: int,
        plane_count: int,
        plane_point: wp.array(dtype=wp.vec3),
        plane_normal: wp.array(dtype=wp.vec3),
        plane_material: wp.array(dtype=int),
        plane_active: wp.array(dtype=int),
        # Data in:
        particle_position_in: wp.array(dtype=wp.vec3),
        particle_orientation_in: wp.array(dtype=wp.quat),
        particle_velocity_in: wp.array(dtype=wp.vec3),
        particle_angular_velocity_in: wp.array(dtype=wp.vec3),
        # Out:
        wall_force_out: wp.array(dtype=wp.vec3),
        wall_torque_out: wp.array(dtype=wp.vec3),
        wall_contacts_out: wp.array(dtype=int),
        wall_energy_out: wp.array(dtype=float),
        max_depth_out: wp.array(dtype=float),
    ):
        tid = wp.tid()
        i = tid // max_nodes
        node = tid % max_nodes
        shape = particle_shape[i]
        if node >= shape_node_count[shape]:
            return
        x = particle_position_in[i]
        r = particle_radius[i]
        node_world = wp.vec3(0.0)
        have_node = int(0)
        for w in range(plane_count):
            if plane_active[w] == 0:
                continue
            n = plane_normal[w]
            if wp.dot(x - plane_point[w], n) >= r:
                continue  # bounding sphere clear of the plane
            if have_node == 0:
                node_world = x + wp.quat_rotate(particle_orientation_in[i], node_position[shape_node_start[shape] + node])
                have_node = 1
            height = wp.dot(node_world - plane_point[w], n)
            if height >= 0.0:
                continue
            depth = -height
            contact = node_world + (0.5 * depth) * n
            v_rel = particle_velocity_in[i]
            if wp.static(rotation):
                v_rel = v_rel + wp.cross(particle_angular_velocity_in[i], contact - x)
            mat = plane_material[w] * material_count + particle_material[i]
            e_star = material_pair_e_star[mat]
            f = contact_force(
                depth,
                n,
                1.0,
                v_rel,
                e_star,
                r,
                particle_mass[i],
                material_pair_damping[mat],
                material_pair_friction[mat],
                friction_speed,
            )
            slot = i * plane_count + w
            wp.atomic_add(wall_force_out, slot, f)
            if wp.static(rotation):
                wp.atomic_add(wall_torque_out, slot, wp.cross(contact - x, f))
            wp.atomic_add(wall_contacts_out, slot, 1)
            if wp.static(track_energy):
                wp.atomic_add(wall_energy_out, slot, hertz_energy(depth, e_star, r))
            if wp.static(track_depth):
                wp.atomic_max(max_depth_out, 0, depth)

    return plane_contacts


@functools.lru_cache(maxsize=None)
def make_plane_reduce_kernel(average: bool, rotation: bool, track_energy: bool):
    """Kernel over particles: fold the (particle, plane) sums into the particle, reset them."""

    @wp.kernel(enable_backward=False, module="unique", module_options={"enable_backward": False})
    def plane_reduce(
        # Model:
        plane_count: int,
        # Data in/out (reset after reading):
        wall_force: wp.array(dtype=wp.vec3),
        wall_torque: wp.array(dtype=wp.vec3),
        wall_contacts: wp.array(dtype=int),
        wall_energy: wp.array(dtype=float),
        # Out:
        particle_force_out: wp.array(dtype=wp.vec3),
        particle_torque_out: wp.array(dtype=wp.vec3),
        plane_reaction_out: wp.array(dtype=wp.vec3),
        energy_out: wp.array(dtype=float),
    ):
        i = wp.tid()
        for w in range(plane_count):
            slot = i * plane_count + w
            count = wall_contacts[slot]
            if count == 0:
                continue
            scale = float(1.0)
            if wp.static(average):
                scale = 1.0 / float(count)
            f = scale * wall_force[slot]
            particle_force_out[i] = particle_force_out[i] + f
            wp.atomic_sub(plane_reaction_out, w, f)
            wall_force[slot] = wp.vec3(0.0)
            wall_contacts[slot] = 0
            if wp.static(rotation):
                particle_torque_out[i] = particle_torque_out[i] + scale * wall_torque[slot]
                wall_torque[slot] = wp.vec3(0.0)
            if wp.static(track_energy):
                wp.atomic_add(energy_out, 0, scale * wall_energy[slot])
                wall_energy[slot] = 0.0

    return plane_reduce
