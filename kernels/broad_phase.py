"""Broad phase: candidate pairs whose bounding spheres overlap (paper §1.2, eq. 4).

The hash grid (Warp ``HashGrid`` in float64, cell width 2 max R) is rebuilt from the particle
centres every step; one thread per particle visits its neighbours and appends each pair (i, j), i < j, with
|x_i - x_j| < R_i + R_j, to a fixed-capacity buffer. The counter keeps counting past the capacity
so that the overflow is visible (and reported by the simulator) instead of silently dropped. The
most pairs one particle appended is kept too: Warp's deterministic mode records each thread's slot
requests in a buffer of a fixed size per thread (``DETERMINISTIC_PAIRS_PER_THREAD``), and the
simulator refuses a step that needed more.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

DETERMINISTIC_PAIRS_PER_THREAD = 64
"""Pairs one particle may append per step in deterministic mode (Warp's per-thread record bound)."""


@wp.kernel
def find_pairs_kernel(
    # Model:
    grid: wp.uint64,
    particle_radius: wp.array(dtype=float),
    query_radius: wp.float64,
    pair_capacity: int,
    # Data in:
    particle_position_in: wp.array(dtype=wp.vec3d),
    # Out:
    pair_count_out: wp.array(dtype=int),
    pair_most_out: wp.array(dtype=int),
    pairs_out: wp.array(dtype=wp.vec2i),
    pair_force_out: wp.array(dtype=wp.vec3),
    pair_torque_i_out: wp.array(dtype=wp.vec3),
    pair_torque_j_out: wp.array(dtype=wp.vec3),
    pair_contacts_out: wp.array(dtype=int),
    pair_energy_out: wp.array(dtype=float),
):
    """Append overlapping bounding-sphere pairs; zero each new pair's accumulators."""
    tid = wp.tid()
    i = wp.hash_grid_point_id(grid, tid)
    if i < 0:
        i = tid
    x = particle_position_in[i]
    r = particle_radius[i]
    query = wp.hash_grid_query(grid, x, query_radius)
    j = int(0)
    appended = int(0)
    while wp.hash_grid_query_next(query, j):
        if j > i:
            if wp.length(wp.vec3(particle_position_in[j] - x)) < r + particle_radius[j]:
                appended += 1
                slot = wp.atomic_add(pair_count_out, 0, 1)
                if slot < pair_capacity:
                    pairs_out[slot] = wp.vec2i(i, j)
                    pair_force_out[slot] = wp.vec3(0.0)
                    pair_torque_i_out[slot] = wp.vec3(0.0)
                    pair_torque_j_out[slot] = wp.vec3(0.0)
                    pair_contacts_out[slot] = 0
                    pair_energy_out[slot] = 0.0
    if appended > 0:
        wp.atomic_max(pair_most_out, 0, appended)
