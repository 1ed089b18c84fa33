"""The Simulator: runs the step (paper fig. 4) on a device and hands results back as numpy.

One step::

    integrate_begin   half kick with last forces, drift (positions, orientations)
    broad phase       hash grid on centres -> candidate pairs (bounding spheres overlap)
    narrow phase      nodes of each body in the other's SDF -> contact forces into pair sums
    walls             nodes against planes and boxes -> per (particle, wall) sums  [only with walls]
    reduce            pair / wall sums averaged (eq. 20) or summed -> particle force, torque
    integrate_end     half kick with the new forces

On CUDA (and, with Warp's CPU graphs, on the CPU) the step is captured once as a graph and
replayed. Host copies happen only when results are read or every ``check_interval`` steps, when
the pair counter is checked for overflow.
"""

from __future__ import annotations

import numpy as np
import warp as wp

import warnings

from .errors import CapacityError, SimulationError
from .features import ContactModel, ContactReduction, NormalForce
from .kernels.broad_phase import DETERMINISTIC_PAIRS_PER_THREAD, find_pairs_kernel
from .kernels.health import HEALTH_INTS, fastest_kernel, health_kernel
from .kernels.integrate import make_integrate_kernels
from .kernels.narrow_phase import make_narrow_phase_kernel
from .kernels.pair_reduce import make_pair_reduce_kernel
from .kernels.walls import WALL_LANES, make_wall_contact_kernel
from .model import Contacts, Model, State
from .stability import TUNNELLING_FRACTION, contact_band


#: Surface nodes per narrow-phase work item on CUDA (see make_narrow_phase_kernel).
NODES_PER_ITEM_CUDA = 8


class TunnellingWarning(UserWarning):
    """A particle moves more per step than the contact band allows (it may pass through a wall or body)."""


#: Kinetic energy above this multiple of the scene's energy budget stops the run.
RUNAWAY_FACTOR = 10.0


def _grid_dim(n: int) -> int:
    """Hash-grid buckets per axis: about 2 cbrt(N), within [8, 128]."""
    return int(min(128, max(8, 2 * round(n ** (1.0 / 3.0)))))


class Simulator:
    """A built scene on a device. Create it with :meth:`SceneBuilder.build`."""

    def __init__(self, model: Model, state: State, contacts: Contacts, *, dt: float, use_graph: bool | None,
                 check_interval: int):
        self.model = model
        self.state = state
        self.contacts = contacts
        self.dt = float(dt)
        self.device = model.device
        self.check_interval = int(check_interval)
        self.step_count = 0
        self.use_graph = True if use_graph is None else bool(use_graph)
        f = model.features
        self._integrate_begin, self._integrate_end = make_integrate_kernels(f.gravity, f.rotation)
        # Warp's deterministic atomics (CUDA) bound the atomic updates per thread: one work item per
        # thread then, a whole body's nodes per item (set by sdfdem.runner.set_deterministic)
        self.deterministic = self.device.is_cuda and hasattr(wp, "DeterministicMode") and (
            wp.config.deterministic != wp.DeterministicMode.NOT_GUARANTEED)
        # nodes per narrow-phase work item: all of a body's nodes on the CPU (one thread runs
        # everything there), a few on CUDA so that one pair spreads over many threads
        self._nodes_per_item = model.max_nodes if self.device.is_cpu or self.deterministic else min(
            model.max_nodes, NODES_PER_ITEM_CUDA)
        self._chunks = -(-model.max_nodes // self._nodes_per_item)
        area = f.contact_model is ContactModel.AREA
        self._narrow = make_narrow_phase_kernel(
            f.damping, f.friction, f.rotation, f.normal_force == NormalForce.POTENTIAL, f.track_energy,
            f.track_max_depth, self._nodes_per_item, area, f.sampler.value
        )
        average = f.reduction == ContactReduction.AVERAGE
        self._reduce = make_pair_reduce_kernel(average, f.rotation, f.track_energy)
        if f.walls:
            self._wall_contacts = make_wall_contact_kernel(
                f.damping, f.friction, f.rotation, model.has_boxes, average, f.track_energy, f.track_max_depth, area,
                model.wall_count if self.deterministic else 0,
            )
        self._grid_cell = 2.0 * model.max_radius
        dim = _grid_dim(model.particle_count)
        self._grid = wp.HashGrid(dim, dim, dim, device=self.device, dtype=wp.float64)
        self._grid.reserve(model.particle_count)
        # threads that stride over the (pair, direction, node) work items: one on the CPU (kernels
        # run serially there), enough to fill the GPU on CUDA
        self._threads = 1 if self.device.is_cpu else int(self.device.sm_count) * 2048
        self._narrow_threads = self._reduce_threads = self._threads
        if self.deterministic:  # every thread at most one item
            self._narrow_threads = contacts.pair_capacity * 2 * self._chunks
            self._reduce_threads = contacts.pair_capacity
        self._graph = None
        self._launched = None
        self._kernels_per_step = []
        self._checkpoint = state.clone()
        self._checkpoint_step = 0
        self._compute_forces()  # forces of the initial configuration, for the first half kick
        self._init_health()
        self._check("initial configuration")
        self._save_checkpoint()

    # ------------------------------------------------------------------ the step
    def _compute_forces(self) -> None:
        m, s, c, f = self.model, self.state, self.contacts, self.model.features
        dev = self.device
        c.pair_count.zero_()
        c.pair_most_per_particle.zero_()
        if f.track_energy:
            c.elastic_energy.zero_()
        self._grid.build(s.position, self._grid_cell)
        if self._launched is not None:
            self._launched.append("hash_grid_build")
        self._launch(
            find_pairs_kernel,
            dim=m.particle_count,
            inputs=[self._grid.id, m.particle_radius, wp.float64(self._grid_cell), c.pair_capacity, s.position],
            outputs=[c.pair_count, c.pair_most_per_particle, c.pairs, c.pair_force, c.pair_torque_i, c.pair_torque_j, c.pair_contacts,
                     c.pair_energy],
        )
        self._launch(
            self._narrow,
            dim=self._narrow_threads,
            inputs=[m.sdf_values, m.shape_sdf_offset, m.shape_sdf_dims, m.shape_sdf_origin, m.shape_sdf_dx,
                    m.shape_sdf_volume, m.shape_sdf_texture, m.shape_node_start, m.shape_node_count, m.node_position,
                    m.node_area, m.particle_shape,
                    m.particle_material, m.particle_radius, m.particle_mass, len(m.materials), m.material_pair_e_star,
                    m.material_pair_damping, m.material_pair_friction, m.friction_speed, self._chunks,
                    c.pair_capacity, self._narrow_threads, s.position, s.orientation, s.velocity, s.angular_velocity,
                    c.pair_count, c.pairs],
            outputs=[c.pair_force, c.pair_torque_i, c.pair_torque_j, c.pair_contacts, c.pair_energy, c.max_depth],
        )
        self._launch(
            self._reduce,
            dim=self._reduce_threads,
            inputs=[c.pair_capacity, self._reduce_threads, c.pair_count, c.pairs, c.pair_force, c.pair_torque_i,
                    c.pair_torque_j, c.pair_contacts, c.pair_energy],
            outputs=[s.force, s.torque, c.elastic_energy],
        )
        if f.walls:
            c.wall_reaction.zero_()
            self._launch(
                self._wall_contacts,
                dim=m.particle_count,
                inputs=[m.shape_node_start, m.shape_node_count, m.node_position, m.node_area, m.particle_shape,
                        m.particle_material, m.particle_radius, m.particle_mass, len(m.materials),
                        m.material_pair_e_star, m.material_pair_damping, m.material_pair_friction, m.friction_speed,
                        m.wall_count, m.wall_kind, m.wall_position, m.wall_normal, m.wall_orientation,
                        m.wall_half_extent, m.wall_material, m.wall_active, s.position, s.orientation, s.velocity,
                        s.angular_velocity],
                outputs=[s.force, s.torque, c.wall_reaction, c.elastic_energy, c.max_depth],
                block_dim=WALL_LANES,
            )

    def _launch_step(self) -> None:
        m, s = self.model, self.state
        g = wp.vec3(*m.gravity.astype(np.float32))
        self._launch(
            self._integrate_begin,
            dim=m.particle_count,
            inputs=[self.dt, g, m.particle_inv_mass, m.particle_inv_inertia, s.position, s.orientation, s.velocity,
                    s.angular_momentum, s.angular_velocity, s.force, s.torque],
        )
        self._compute_forces()
        self._launch(
            self._integrate_end,
            dim=m.particle_count,
            inputs=[self.dt, g, m.particle_inv_mass, m.particle_inv_inertia, s.orientation, s.velocity,
                    s.angular_momentum, s.angular_velocity, s.force, s.torque],
        )

    def _launch(self, kernel, dim: int, inputs, outputs=(), block_dim: int = 0) -> None:
        """Launch on the simulator's device; ``block_dim`` > 0: a tiled launch of ``dim`` blocks."""
        if self._launched is not None:
            self._launched.append(kernel.key.split("__")[-1])
        if block_dim:
            wp.launch_tiled(kernel, dim=[dim], inputs=inputs, outputs=outputs, device=self.device, block_dim=block_dim)
        else:
            wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=self.device)

    @property
    def kernels_per_step(self) -> list[str]:
        """Names of the kernels one step launches, in order (recorded on the first step)."""
        return list(self._kernels_per_step)

    def _run_steps(self, n: int) -> None:
        if not self._kernels_per_step and n > 0:
            self._launched = []
            self._launch_step()  # first step eagerly: compiles and loads every kernel before capture
            self._kernels_per_step, self._launched = self._launched, None
            n -= 1
        if not self.use_graph:
            for _ in range(n):
                self._launch_step()
            return
        if self._graph is None and n > 0:
            with wp.ScopedCapture(device=self.device) as capture:  # records only; nothing runs yet
                self._launch_step()
            self._graph = capture.graph
        for _ in range(n):
            wp.capture_launch(self._graph)

    def step(self, steps: int = 1) -> None:
        """Advance ``steps`` time steps, checking buffers every ``check_interval`` steps.

        Raises:
            CapacityError: the pair buffer overflowed; the state is rolled back to the last
                checked step (``step_count`` says which) and the message names the capacity to set.
        """
        steps = int(steps)
        if steps < 0:
            raise ValueError(f"steps must be >= 0, got {steps}")
        while steps > 0:
            chunk = min(steps, self.check_interval - (self.step_count % self.check_interval))
            self._run_steps(chunk)
            self.step_count += chunk
            steps -= chunk
            if self.step_count % self.check_interval == 0 or steps == 0:
                self._check(f"steps {self._checkpoint_step + 1}..{self.step_count}")
                self._save_checkpoint()

    # ------------------------------------------------------------------ checks
    def _init_health(self) -> None:
        m, dev = self.model, self.device
        x = self.state.position.numpy()
        pts = [x] + [m.wall_position.numpy()[: m.wall_count]] if m.wall_count else [x]
        lo, hi = np.min(np.vstack(pts), 0), np.max(np.vstack(pts), 0)
        margin = max(float(np.max(hi - lo)), 20.0 * m.max_radius)
        self.domain = (lo - margin, hi + margin)
        """Box [m] the particles must stay in (the scene's extent, grown by its size on every side)."""
        self._health_ints = wp.zeros(HEALTH_INTS, dtype=int, device=dev)
        self._health_speed = wp.zeros(1, dtype=float, device=dev)
        self._health_kinetic = wp.zeros(1, dtype=float, device=dev)
        self._health_reset = wp.array(np.array([0, m.particle_count, 0, m.particle_count, m.particle_count],
                                                dtype=np.int32), dtype=int, device=dev)
        # energy budget: the kinetic energy now, a fall across the domain under gravity, and the work
        # the initial contact forces could do over one radius (initial overlaps store energy)
        v = self.state.velocity.numpy().astype(np.float64)
        ke0 = 0.5 * float(np.sum(m.mass_host * np.sum(v * v, axis=1)))
        ke0 += 0.5 * float(np.sum(self.state.angular_velocity.numpy() * self.state.angular_momentum.numpy()))
        fall = float(np.sum(m.mass_host)) * float(np.linalg.norm(m.gravity)) * float(np.max(self.domain[1] -
                                                                                            self.domain[0]))
        f0 = np.linalg.norm(self.state.force.numpy().astype(np.float64), axis=1)
        self.energy_budget = ke0 + fall + float(np.sum(f0 * m.particle_radius.numpy()))
        # contact band: how far a node may travel in one step before it could skip a contact
        self.contact_band = min(contact_band(shape) for shape in m.shapes)
        self._tunnelling_warned = False

    def health(self) -> dict:
        """Check the state now (non-finite values, domain, speeds, energy); returns the figures."""
        m = self.model
        wp.copy(self._health_ints, self._health_reset)
        self._health_speed.zero_()
        self._health_kinetic.zero_()
        lo, hi = (wp.vec3d(*map(float, b)) for b in self.domain)
        s = self.state
        wp.launch(health_kernel, dim=m.particle_count,
                  inputs=[m.particle_mass, lo, hi, s.position, s.velocity, s.angular_momentum, s.angular_velocity],
                  outputs=[self._health_ints, self._health_speed, self._health_kinetic], device=self.device)
        wp.launch(fastest_kernel, dim=m.particle_count, inputs=[self._health_speed, s.velocity],
                  outputs=[self._health_ints], device=self.device)
        ints = self._health_ints.numpy()
        return {"nonfinite": int(ints[0]), "first_nonfinite": int(ints[1]), "outside": int(ints[2]),
                "first_outside": int(ints[3]), "fastest": int(ints[4]), "max_speed": float(self._health_speed.numpy()[0]),
                "kinetic": float(self._health_kinetic.numpy()[0])}

    def _fail(self, message: str) -> None:
        bad_step = self.step_count
        self.state.copy_from(self._checkpoint)
        self.step_count = self._checkpoint_step
        raise SimulationError(f"{message} (detected at step {bad_step}; the state was rolled back to step "
                              f"{self.step_count}, the last one checked good)")

    def _save_checkpoint(self) -> None:
        self._checkpoint.copy_from(self.state)
        self._checkpoint_step = self.step_count

    def _check(self, where: str) -> None:
        h = self.health()
        if h["nonfinite"]:
            k = h["first_nonfinite"]
            self._fail(f"non-finite state in {where}: {h['nonfinite']} particle(s), first particle {k}; likely a time "
                       f"step too large for the stiffness (dt = {self.dt:.3g} s) or a deep initial overlap")
        if h["outside"]:
            k = h["first_outside"]
            self._fail(f"{h['outside']} particle(s) left the domain {self.domain[0].round(4).tolist()} .. "
                       f"{self.domain[1].round(4).tolist()} m in {where}, first particle {k}; likely a missing wall, "
                       "a particle tunnelling through one, or an explosion of the contact forces")
        if h["kinetic"] > RUNAWAY_FACTOR * self.energy_budget:
            self._fail(f"runaway kinetic energy in {where}: {h['kinetic']:.3g} J against a budget of "
                       f"{self.energy_budget:.3g} J (initial kinetic energy plus a fall across the domain); fastest "
                       f"particle {h['fastest']} at {h['max_speed']:.3g} m/s; likely dt = {self.dt:.3g} s is too large")
        travel = h["max_speed"] * self.dt
        if travel > TUNNELLING_FRACTION * self.contact_band and not self._tunnelling_warned:
            self._tunnelling_warned = True
            warnings.warn(
                f"particle {h['fastest']} moves {travel:.3g} m per step at {h['max_speed']:.3g} m/s, more than "
                f"{TUNNELLING_FRACTION} of the contact band {self.contact_band:.3g} m (node spacing / SDF margin): it may "
                f"pass through a wall or another body; use dt <= "
                f"{TUNNELLING_FRACTION * self.contact_band / h['max_speed']:.3g} s", TunnellingWarning, stacklevel=3)
        found = int(self.contacts.pair_count.numpy()[0])
        if self.deterministic:
            most = int(self.contacts.pair_most_per_particle.numpy()[0])
            if most > DETERMINISTIC_PAIRS_PER_THREAD:
                self.state.copy_from(self._checkpoint)
                self.step_count = self._checkpoint_step
                raise CapacityError(
                    f"deterministic mode: a particle had {most} candidate pairs in {where}, more than the "
                    f"{DETERMINISTIC_PAIRS_PER_THREAD} Warp's deterministic atomics record per thread; raise "
                    "sdfdem.kernels.broad_phase.DETERMINISTIC_PAIRS_PER_THREAD before building, or run without "
                    f"deterministic mode (state rolled back to step {self.step_count})")
        if found > self.contacts.pair_capacity:
            self.state.copy_from(self._checkpoint)
            bad_step = self.step_count
            self.step_count = self._checkpoint_step
            raise CapacityError(
                f"pair buffer overflow in {where}: {found} candidate pairs needed, capacity is "
                f"{self.contacts.pair_capacity}; build with pair_capacity >= {int(found * 1.25) + 1} "
                f"(the state was rolled back from step {bad_step} to step {self.step_count}, "
                "the last step checked without overflow)"
            )

    # ------------------------------------------------------------------ results
    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return self.step_count * self.dt

    def positions(self) -> np.ndarray:
        """Centre-of-mass positions [m], float64, shape (N, 3)."""
        return self.state.position.numpy().astype(np.float64)

    def orientations(self) -> np.ndarray:
        """Body-to-world unit quaternions (x, y, z, w), float64, shape (N, 4)."""
        return self.state.orientation.numpy().astype(np.float64)

    def velocities(self) -> np.ndarray:
        """Centre-of-mass velocities [m/s], float64, shape (N, 3)."""
        return self.state.velocity.numpy().astype(np.float64)

    def angular_velocities(self) -> np.ndarray:
        """Angular velocities in the world frame [rad/s], float64, shape (N, 3)."""
        return self.state.angular_velocity.numpy().astype(np.float64)

    def angular_momenta(self) -> np.ndarray:
        """Angular momenta about each centre, world frame [kg m^2/s], float64, shape (N, 3)."""
        return self.state.angular_momentum.numpy().astype(np.float64)

    def forces(self) -> np.ndarray:
        """Contact forces at the current positions [N], float64, shape (N, 3) (gravity excluded)."""
        return self.state.force.numpy().astype(np.float64)

    def torques(self) -> np.ndarray:
        """Contact torques about the centres, world frame [N m], float64, shape (N, 3)."""
        return self.state.torque.numpy().astype(np.float64)

    def masses(self) -> np.ndarray:
        """Particle masses [kg], float64, shape (N,)."""
        return self.model.mass_host.copy()

    def wall_reactions(self) -> np.ndarray:
        """Force of the particles on each wall at the current positions [N], shape (W, 3)."""
        if not self.model.features.walls:
            return np.zeros((0, 3))
        return self.contacts.wall_reaction.numpy().astype(np.float64)[: self.model.wall_count]

    def wall_id(self, name: str) -> int:
        """The id of the wall called ``name``."""
        try:
            return self.model.wall_names.index(name)
        except ValueError:
            raise ValueError(f"no wall named {name!r}; walls are {self.model.wall_names}") from None

    def set_wall_active(self, wall, active: bool) -> None:
        """Switch a wall (id or name) on or off (a gate); takes effect from the next step."""
        w = self.wall_id(wall) if isinstance(wall, str) else int(wall)
        if not 0 <= w < self.model.wall_count:
            raise ValueError(f"wall {wall!r} does not exist; walls are 0..{self.model.wall_count - 1}")
        a = self.model.wall_active.numpy()
        a[w] = 1 if active else 0
        self.model.wall_active.assign(a)

    def wall_active(self) -> np.ndarray:
        """Which walls take part (bool, shape (W,))."""
        return self.model.wall_active.numpy()[: self.model.wall_count].astype(bool)

    def pair_count(self) -> int:
        """Candidate pairs (bounding spheres overlapping) at the current positions."""
        return int(self.contacts.pair_count.numpy()[0])

    def contact_count(self) -> int:
        """Particle-particle contact points (nodes inside another body) at the current positions."""
        n = min(self.pair_count(), self.contacts.pair_capacity)
        return int(self.contacts.pair_contacts.numpy()[:n].sum())

    def max_depth(self) -> float:
        """Largest contact depth since the last :meth:`reset_max_depth` [m] (``track_max_depth``)."""
        if not self.model.features.track_max_depth:
            raise SimulationError("max_depth() needs Features(track_max_depth=True) at build")
        return float(self.contacts.max_depth.numpy()[0])

    def reset_max_depth(self) -> None:
        self.contacts.max_depth.zero_()

    def energies(self) -> dict:
        """Energies of the current state [J].

        Keys: ``translational`` (1/2 m v^2), ``rotational`` (1/2 omega . L), ``kinetic`` (their
        sum), ``gravitational`` (-m g . x, zero at the origin), ``elastic`` (Hertz energy of all
        contacts, with the pair rule applied; None unless ``track_energy``), ``total`` (the sum of
        all that are defined).
        """
        mass = self.model.mass_host
        v = self.velocities()
        trans = 0.5 * float(np.sum(mass * np.sum(v * v, axis=1)))
        rot = 0.5 * float(np.sum(self.angular_velocities() * self.angular_momenta()))
        grav = -float(np.sum(mass * (self.positions() @ self.model.gravity)))
        elastic = float(self.contacts.elastic_energy.numpy()[0]) if self.model.features.track_energy else None
        total = trans + rot + grav + (elastic or 0.0)
        return {"translational": trans, "rotational": rot, "kinetic": trans + rot, "gravitational": grav,
                "elastic": elastic, "total": total}

    def summary(self) -> dict:
        """Facts about the run for logs and JSON: device, counts, step, time, features."""
        return {
            "device": self.device.alias,
            "device_name": self.device.name,
            "particles": self.model.particle_count,
            "shapes": [s.name for s in self.model.shapes],
            "walls": self.model.wall_names,
            "dt": self.dt,
            "steps": self.step_count,
            "time": self.time,
            "graph": self.use_graph,
            "pair_capacity": self.contacts.pair_capacity,
            "features": self.model.features.as_dict(),
            "warp": wp.config.version,
        }
