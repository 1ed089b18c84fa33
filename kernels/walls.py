"""Walls: every surface node of every particle tested against each active wall.

Two kinds of wall, both rigid and immovable (R* = R_i and m* = m_i in the contact law):

- plane: a point and a unit normal pointing into the domain; a node below the plane by s > 0 is
  a contact of depth s along the normal;
- box: a centre, half extents and an orientation; the exact box SDF gives the depth of a node
  inside the box and, as normal, the outward normal of the nearest face (the direction of the
  SDF gradient), e.g. the hopper's plate and trap-doors.

Contact point: ``node + (d/2) n`` (eq. 9 with an exact distance). One block of ``WALL_LANES``
threads per particle (a tiled launch) visits the walls its bounding sphere reaches; the lanes share
the particle's nodes and their sums are reduced across the block (``wp.tile_sum``, a fixed order, so
runs repeat bit for bit). On the CPU a block is one thread, which runs the nodes in order. The
contact points of one (particle, wall) pair are averaged or summed like particle pairs (eq. 20)
and added to the particle; the reaction on each wall is accumulated for reporting (e.g. the floor's
normal force). Only the particles' nodes are tested: a box edge can press into a particle between
its nodes by up to about the node spacing before a node meets the box.

Why a block per particle: a hopper has ~1600 particles of 162 nodes; one thread per particle left
the GPU nearly empty and made the walls the slowest stage of its step (``benchmarks.hopper_profile``).

Launch: :func:`wall_contacts` (zeroes the wall reactions, then adds the walls' forces to the
particles' force and torque, which the pair reduction has set).
"""

import enum
import functools

import warp as wp

from ..restitution import EXPONENT_STEP, EXPONENTS
from .contact_model import (
    make_contact_elastic,
    make_contact_energy,
    make_contact_force,
    make_contact_stiffness,
    make_pair_law,
    no_pull_factor,
    pair_dashpot,
)
from .pipeline import module_options

wp.set_module_options({"enable_backward": False})


class WallKind(enum.IntEnum):
    """Kinds of wall; the values are those of ``Model.wall_kind`` that the kernels branch on."""

    PLANE = 0
    BOX = 1


WALL_PLANE = wp.constant(int(WallKind.PLANE))
WALL_BOX = wp.constant(int(WallKind.BOX))

WALL_LANES = 32
"""Threads per particle in the wall kernel on CUDA (launch with ``wp.launch_tiled(..., block_dim=WALL_LANES)``)."""


@wp.struct
class WallContact:
    depth: float
    """Depth of the node inside the wall [m]; <= 0 means no contact."""
    normal: wp.vec3
    """Unit normal pushing the node out of the wall (world frame)."""


@wp.func
def box_contact(p_rel: wp.vec3, rotation: wp.quat, half: wp.vec3) -> WallContact:
    """Depth and outward normal of a point inside an oriented box (exact SDF of the box).

    ``p_rel`` is the point relative to the box centre, world axes.
    """
    out = WallContact()
    out.depth = 0.0
    out.normal = wp.vec3(0.0)
    p = wp.quat_rotate_inv(rotation, p_rel)
    q = wp.vec3(wp.abs(p[0]) - half[0], wp.abs(p[1]) - half[1], wp.abs(p[2]) - half[2])
    if q[0] >= 0.0 or q[1] >= 0.0 or q[2] >= 0.0:
        return out  # outside (or on) the box
    axis = int(0)
    if q[1] > q[axis]:
        axis = 1
    if q[2] > q[axis]:
        axis = 2
    n = wp.vec3(0.0)
    n[axis] = wp.sign(p[axis])
    out.depth = -q[axis]
    out.normal = wp.quat_rotate(rotation, n)
    return out


@wp.func
def box_distance(p_rel: wp.vec3, rotation: wp.quat, half: wp.vec3) -> float:
    """Signed distance from a point (relative to the box centre) to an oriented box (negative inside)."""
    p = wp.quat_rotate_inv(rotation, p_rel)
    q = wp.vec3(wp.abs(p[0]) - half[0], wp.abs(p[1]) - half[1], wp.abs(p[2]) - half[2])
    outside = wp.length(wp.vec3(wp.max(q[0], 0.0), wp.max(q[1], 0.0), wp.max(q[2], 0.0)))
    inside = wp.min(wp.max(q[0], wp.max(q[1], q[2])), 0.0)
    return outside + inside


@functools.cache
def make_wall_contact_kernel(features, boxes: bool, deterministic: bool = False, records_per_thread: int = 0):
    """Tiled kernel, one block per particle: contacts of the particle's nodes with every wall near
    it, each wall's contact points averaged or summed (eq. 20) and added to the particle's force and
    torque. Lane ``l`` of the block takes nodes ``l, l + block_dim, ...``; every branch that skips a
    wall depends on the particle only, so all lanes reach the block reductions together.

    ``features``: a resolved :class:`~sdfdem.Features`; ``boxes``: the scene has box walls.
    ``records_per_thread``: Warp's deterministic-mode bound on atomic updates per thread (one per
    wall touched, by lane 0, so the wall count)."""
    f = features
    rotation, track_energy, track_depth = f.rotation, f.track_energy, f.track_max_depth
    average = f.reduction.value == "average"
    area = f.contact_model.value == "area"
    spring, rolling = f.spring, bool(f.rolling)
    sums, pair_damping = f.pair_sums, f.pair_damping
    deepest = track_depth or pair_damping
    # under the spring law friction acts per (particle, wall), after the block's sums
    contact_force = make_contact_force(f.damping and not pair_damping, f.friction and not spring, area,
                                       no_tension=spring)
    contact_energy = make_contact_energy(area)
    contact_elastic = make_contact_elastic(area)
    contact_stiffness = make_contact_stiffness(area)
    exponent_count, exponent_first, exponent_step = len(EXPONENTS), float(EXPONENTS[0]), EXPONENT_STEP
    pair_law = make_pair_law(f.damping, rolling)

    @wp.kernel(enable_backward=False, module="unique", module_options=module_options(deterministic, records_per_thread))
    def wall_contacts(
        # Model:
        shape_node_start: wp.array(dtype=int),
        shape_node_count: wp.array(dtype=int),
        node_position: wp.array(dtype=wp.vec3),
        node_area: wp.array(dtype=float),
        particle_shape: wp.array(dtype=int),
        particle_material: wp.array(dtype=int),
        particle_radius: wp.array(dtype=float),
        particle_mass: wp.array(dtype=float),
        material_count: int,
        material_pair_e_star: wp.array(dtype=float),
        material_pair_damping: wp.array(dtype=float),
        material_pair_friction: wp.array(dtype=float),
        material_pair_g_star: wp.array(dtype=float),
        material_pair_rolling: wp.array(dtype=float),
        material_pair_zeta: wp.array(dtype=float),
        friction_speed: float,
        dt: float,
        wall_count: int,
        wall_kind: wp.array(dtype=int),
        wall_position: wp.array(dtype=wp.vec3d),
        wall_normal: wp.array(dtype=wp.vec3),
        wall_orientation: wp.array(dtype=wp.quat),
        wall_half_extent: wp.array(dtype=wp.vec3),
        wall_material: wp.array(dtype=int),
        wall_active: wp.array(dtype=int),
        # Data in:
        particle_position_in: wp.array(dtype=wp.vec3d),
        particle_orientation_in: wp.array(dtype=wp.quatd),
        particle_velocity_in: wp.array(dtype=wp.vec3),
        particle_angular_velocity_in: wp.array(dtype=wp.vec3),
        # Data in/out (history, spring law; read and written by lane 0 alone):
        wall_spring: wp.array(dtype=wp.vec3),
        wall_rolling: wp.array(dtype=wp.vec3),
        # Out:
        particle_force_out: wp.array(dtype=wp.vec3),
        particle_torque_out: wp.array(dtype=wp.vec3),
        wall_reaction_out: wp.array(dtype=wp.vec3),
        energy_out: wp.array(dtype=float),
        max_depth_out: wp.array(dtype=float),
        reversed_out: wp.array(dtype=int),
    ):
        i, lane = wp.tid()
        lanes = wp.block_dim()
        x = particle_position_in[i]
        r = particle_radius[i]
        shape = particle_shape[i]
        first = shape_node_start[shape]
        nodes = shape_node_count[shape]
        q = wp.quat(particle_orientation_in[i])
        v_i = particle_velocity_in[i]
        w_i = particle_angular_velocity_in[i]
        m_i = particle_mass[i]
        force_total = wp.vec3(0.0)
        torque_total = wp.vec3(0.0)
        for w in range(wall_count):
            spring_old = wp.vec3(0.0)
            rolling_old = wp.vec3(0.0)
            if wp.static(spring):  # lane 0 takes the history and clears it; a touching wall writes it back
                if lane == 0:
                    spring_old = wall_spring[i * wall_count + w]
                    wall_spring[i * wall_count + w] = wp.vec3(0.0)
                    rolling_old = wall_rolling[i * wall_count + w]
                    wall_rolling[i * wall_count + w] = wp.vec3(0.0)
            if wall_active[w] == 0:
                continue
            kind = wall_kind[w]
            centre_rel = wp.vec3(x - wall_position[w])  # particle centre relative to the wall, float64 difference
            # bounding sphere clear of the wall: no node can touch it
            if kind == WALL_PLANE:
                if wp.dot(centre_rel, wall_normal[w]) >= r:
                    continue
            if wp.static(boxes):
                if kind == WALL_BOX:
                    if box_distance(centre_rel, wall_orientation[w], wall_half_extent[w]) >= r:
                        continue
            mat = wall_material[w] * material_count + particle_material[i]
            e_star = material_pair_e_star[mat]
            beta = material_pair_damping[mat]
            mu = material_pair_friction[mat]
            f_sum = wp.vec3(0.0)
            t_sum = wp.vec3(0.0)
            e_sum = float(0.0)
            depth_max = float(0.0)
            count = int(0)
            w_sum = float(0.0)
            wn_sum = wp.vec3(0.0)
            wx_sum = wp.vec3(0.0)
            wr2_sum = float(0.0)
            k_sum = float(0.0)
            g_sum = wp.vec3(0.0)
            g_t = wp.vec3(0.0)
            reversed_count = int(0)
            for k in range(lane, nodes, lanes):
                node_arm = wp.quat_rotate(q, node_position[first + k])  # node - particle centre
                depth = float(0.0)
                n = wall_normal[w]
                if kind == WALL_PLANE:
                    depth = -wp.dot(centre_rel + node_arm, n)
                if wp.static(boxes):
                    if kind == WALL_BOX:
                        c = box_contact(centre_rel + node_arm, wall_orientation[w], wall_half_extent[w])
                        depth = c.depth
                        n = c.normal
                if depth <= 0.0:
                    continue
                if wp.static(boxes):
                    if kind == WALL_BOX:  # pushed out of the far face, with the particle's centre beyond the near one
                        push = wp.quat_rotate_inv(wall_orientation[w], n)
                        reach = wp.dot(wp.vec3(wp.abs(push[0]), wp.abs(push[1]), wp.abs(push[2])), wall_half_extent[w])
                        if wp.dot(push, wp.quat_rotate_inv(wall_orientation[w], centre_rel)) < -reach:
                            reversed_count = reversed_count + 1
                arm = node_arm + (0.5 * depth) * n  # contact point - particle centre
                v_rel = v_i
                if wp.static(rotation):
                    v_rel = v_rel + wp.cross(w_i, arm)
                area_weight = float(0.0)
                if wp.static(area):
                    area_weight = node_area[first + k]  # one-way: the wall has no nodes
                f = contact_force(depth, n, 1.0, area_weight, v_rel, e_star, r, m_i, beta, mu, friction_speed)
                f_sum = f_sum + f
                if wp.static(rotation):
                    t_sum = t_sum + wp.cross(arm, f)
                if wp.static(track_energy):
                    e_sum = e_sum + contact_energy(depth, e_star, r, area_weight)
                if wp.static(deepest):
                    depth_max = wp.max(depth_max, depth)
                if wp.static(sums):
                    k_node = contact_stiffness(depth, 1.0, area_weight, e_star, r)
                    k_sum = k_sum + k_node
                    if wp.static(pair_damping):  # the contact's dashpot spread over the points by their stiffness
                        g = (k_node * wp.dot(v_rel, n)) * n
                        g_sum = g_sum + g
                        if wp.static(rotation):
                            g_t = g_t + wp.cross(arm, g)
                    weight = contact_elastic(depth, 1.0, area_weight, e_star, r)
                    w_sum = w_sum + weight
                    wn_sum = wn_sum + weight * n
                    wx_sum = wx_sum + weight * arm
                    wr2_sum = wr2_sum + weight * wp.dot(arm, arm)
                count = count + 1
            if reversed_count > 0:  # integer atomics: deterministic as they are
                wp.atomic_add(reversed_out, 2, reversed_count)
                wp.atomic_max(reversed_out, 3, i * wall_count + w + 1)
            # block sums (every lane gets them); the branches above depend on the particle only
            count = wp.tile_extract(wp.tile_sum(wp.tile(count)), 0)
            if count == 0:
                continue
            f_sum = wp.tile_extract(wp.tile_sum(wp.tile(f_sum, preserve_type=True)), 0)
            if wp.static(rotation):
                t_sum = wp.tile_extract(wp.tile_sum(wp.tile(t_sum, preserve_type=True)), 0)
            if wp.static(track_energy):
                e_sum = wp.tile_extract(wp.tile_sum(wp.tile(e_sum)), 0)
            if wp.static(deepest):
                depth_max = wp.tile_extract(wp.tile_max(wp.tile(depth_max)), 0)
            if wp.static(pair_damping):
                g_sum = wp.tile_extract(wp.tile_sum(wp.tile(g_sum, preserve_type=True)), 0)
                if wp.static(rotation):
                    g_t = wp.tile_extract(wp.tile_sum(wp.tile(g_t, preserve_type=True)), 0)
            if wp.static(sums):
                k_sum = wp.tile_extract(wp.tile_sum(wp.tile(k_sum)), 0)
                w_sum = wp.tile_extract(wp.tile_sum(wp.tile(w_sum)), 0)
                wn_sum = wp.tile_extract(wp.tile_sum(wp.tile(wn_sum, preserve_type=True)), 0)
                wx_sum = wp.tile_extract(wp.tile_sum(wp.tile(wx_sum, preserve_type=True)), 0)
                wr2_sum = wp.tile_extract(wp.tile_sum(wp.tile(wr2_sum)), 0)
            scale = float(1.0)
            if wp.static(average):
                scale = 1.0 / float(count)
            f_wall = scale * f_sum
            t_wall = scale * t_sum
            if wp.static(pair_damping):  # one dashpot per (particle, wall) contact, calibrated to e
                if lane == 0:
                    normal = wp.normalize(wn_sum)
                    c_d = pair_dashpot(material_pair_zeta, mat * exponent_count, exponent_count, exponent_first,
                                       exponent_step, scale * w_sum, scale * k_sum, depth_max,
                                       wp.static(1 if average else 0), m_i)
                    per_stiffness = -c_d / k_sum
                    keep = per_stiffness * no_pull_factor(wp.dot(per_stiffness * g_sum, normal),
                                                          wp.dot(f_wall, normal))
                    f_wall = f_wall + keep * g_sum
                    if wp.static(rotation):
                        t_wall = t_wall + keep * g_t
            if wp.static(spring):  # the wall is the first body, the particle the second (lane 0's history)
                if lane == 0:
                    normal = wp.normalize(wn_sum)
                    arm_c = wx_sum / w_sum  # the contact point relative to the particle's centre
                    patch_r2 = wp.max(wr2_sum / w_sum - wp.dot(arm_c, arm_c), 0.0)
                    v_c = v_i
                    w_rel = wp.vec3(0.0)
                    if wp.static(rotation):
                        v_c = v_c + wp.cross(w_i, arm_c)
                        w_rel = -w_i
                    out = pair_law(spring_old, rolling_old, normal, v_c, w_rel, wp.dot(f_wall, normal), scale * w_sum,
                                   patch_r2, e_star, material_pair_g_star[mat], r, m_i, 1.4 * m_i * r * r, beta, mu,
                                   material_pair_rolling[mat], dt)
                    wall_spring[i * wall_count + w] = out.spring
                    wall_rolling[i * wall_count + w] = out.rolling
                    f_wall = f_wall + out.force
                    if wp.static(rotation):
                        t_wall = t_wall + wp.cross(arm_c, out.force) - out.moment
            force_total = force_total + f_wall
            torque_total = torque_total + t_wall
            if lane == 0:
                if wp.static(track_depth):
                    wp.atomic_max(max_depth_out, 0, depth_max)
                wp.atomic_sub(wall_reaction_out, w, f_wall)
                if wp.static(track_energy):
                    wp.atomic_add(energy_out, 0, scale * e_sum)
        # one block per particle, launched after the pair reduction: a plain add by one lane is race-free
        if lane == 0:
            particle_force_out[i] = particle_force_out[i] + force_total
            if wp.static(rotation):
                particle_torque_out[i] = particle_torque_out[i] + torque_total

    return wall_contacts


def wall_contacts(model, state, control, contacts, pipe) -> None:
    """Forces of the active walls on the particles, added to ``state.force`` / ``state.torque``."""
    m, s, c = model, state, contacts
    c.wall_reaction.zero_()
    records = m.wall_count if pipe.deterministic else 0
    pipe.launch(
        make_wall_contact_kernel(m.features, m.has_boxes, pipe.deterministic, records),
        dim=m.particle_count,
        inputs=[m.shape_node_start, m.shape_node_count, m.node_position, m.node_area, m.particle_shape,
                m.particle_material, m.particle_radius, m.particle_mass, len(m.materials), m.material_pair_e_star,
                m.material_pair_damping, m.material_pair_friction, m.material_pair_g_star, m.material_pair_rolling,
                m.material_pair_zeta, m.friction_speed, pipe.dt, m.wall_count, m.wall_kind, m.wall_position,
                m.wall_normal, m.wall_orientation, m.wall_half_extent, m.wall_material, control.wall_active, s.position,
                s.orientation, s.velocity, s.angular_velocity, c.wall_spring, c.wall_rolling],
        outputs=[s.force, s.torque, c.wall_reaction, c.elastic_energy, c.max_depth, c.reversed_contacts],
        block_dim=WALL_LANES,
    )
