"""The lifted-box heap: a small angle-of-repose test, cheap enough to calibrate a material on a CPU.

A column of particles (``--column-width`` wide, filled to ``--fill-height``) stands in a slot between
two planes ``--slot`` apart (y), on a plate ``--plate-width`` wide (x); the column's two side walls
(planes at x = +-column_width/2) hold it for ``--settle`` s and are then removed at once. The column
collapses into a heap on the plate; what runs off the plate's edges falls into an outlet below it
and leaves the scene. Once the heap is at rest (at most 2 % of its particles faster than 1 cm/s and
none leaving the plate, for 0.05 s), or ``--collapse`` s after the release at the latest, the heap's
angle is measured as the hopper measures its
stagnant pile (``sdfdem.scenes.hopper.analysis``): the upper contour of the particles' surface
vertices projected on the x-z plane, a line fitted to each flank between one particle size above
the plate and 90 % of the crest's height, the repose angle the arctangent of its slope. The flank
fit follows the surface grains and is rough on a heap only a few grains high, or one that kept a flat
top; the heap's cross-section A (the area under its contour, above the first grain layer, where the
flank fit also starts) gives a steadier figure, the angle of the triangle of the same area on the
plate's width L, ``atan(4 A / L^2)``, which is the flank angle of a triangular heap whose toes reach
the plate's edges (the fixed-base heap this test makes whenever material runs off both edges).

It is the lifted-cylinder test of the DEM literature in a quasi-two-dimensional box (the heap of
Zhou et al. 2001, Phys. Rev. E 64, 021301, formed in a slot whose thickness changes the angle),
with the gate removed at once instead of lifted at a speed. The angle it reports belongs to this
procedure: calibrate against an angle measured the same way (same slot, same plate, same fill).

Reported: ``triangle_angle_deg``, ``angle_deg`` (mean of the two flank fits), ``left_angle_deg`` /
``right_angle_deg``,
``on_plate`` (particles on the plate at the end), ``taken_out``, ``max_speed_end`` (the fastest
particle on the plate) and ``moving_fraction_end`` (the share faster than 1 cm/s), with ``at_rest``
(at most 2 % moving), which say whether the heap had come to rest when it was measured, and
``measured_after_release_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdfdem.app.scene import Scene, option
from sdfdem.errors import InputError
from sdfdem.open_system import Box
from sdfdem.scenes.beads import BeadOptions, bead_features, bead_material, bead_shape
from sdfdem.scenes.hopper.analysis import pile_flanks, resting_mask, upper_contour, world_vertices
from sdfdem.transforms import random_quaternion

G = 9.81
#: A heap counts as at rest when at most REST_FRACTION of its particles move faster than REST_SPEED
#: [m/s] (a grain or two still rolling off a flank's toe does not make the heap move).
REST_SPEED = 0.01
REST_FRACTION = 0.02
#: ... and has stayed so, with no particle leaving the plate, for this long [s] (the run then ends).
REST_WINDOW = 0.05


@dataclass(frozen=True)
class PileOptions(BeadOptions):
    """Options of ``sdfdem run pile`` (SI units)."""

    column_width: float = option(0.04, "width of the column before the gate is removed [m]", low=0.0, low_open=True)
    fill_height: float = option(0.1, "height the column is filled to [m]", low=0.0, low_open=True)
    slot: float = option(0.015, "distance between the slot's front and back walls [m]", low=0.0, low_open=True)
    plate_width: float = option(0.08, "width of the plate the heap stands on [m]", low=0.0, low_open=True)
    plate_thickness: float = option(0.004, "thickness of the plate [m]", low=0.0, low_open=True)
    settle: float = option(0.25, "time the column settles behind its gate [s]", low=0.0, low_open=True)
    collapse: float = option(2.0, "longest time from removing the gate to measuring the heap [s]; the run ends "
                             "sooner once the heap is at rest", low=0.0, low_open=True)


class PileScene(Scene):
    name = "pile"
    help = "a column released on a plate: the angle of repose of the heap it leaves (a calibration test)"
    Options = PileOptions

    def make_builder(self):
        from sdfdem.builder import SceneBuilder

        o = self.options
        shape, material = bead_shape(o), bead_material(o)
        r = shape.bounding_radius
        if o.slot < 2.2 * r or o.column_width < 4.4 * r:
            raise InputError(f"particles of bounding radius {r:.4g} m need --slot of at least {2.2 * r:.4g} m and "
                             f"--column-width of at least {4.4 * r:.4g} m (got {o.slot} and {o.column_width})")
        if o.plate_width < o.column_width:
            raise InputError(f"--plate-width {o.plate_width} m is narrower than the column ({o.column_width} m); "
                             "the heap needs a plate at least as wide as the column")
        h = 2.1 * r  # a loose cubic lattice, lowest layer just above the plate
        xs = _centred(0.5 * o.column_width - 1.05 * r, h)
        ys = _centred(0.5 * o.slot - 1.05 * r, h)
        zs = np.arange(r + 1e-4, o.fill_height - r + 1e-12, h)
        if len(zs) == 0:
            raise InputError(f"no particle fits below --fill-height {o.fill_height} m; raise it above {2 * r:.4g} m")
        lattice = np.array([(x, y, z) for z in zs for y in ys for x in xs])
        rng = np.random.default_rng(o.seed)
        positions = lattice + rng.uniform(-0.02 * r, 0.02 * r, lattice.shape)
        b = SceneBuilder(gravity=(0.0, 0.0, -G))
        b.add_particles(shape, material, positions, orientations=random_quaternion(rng, len(positions)))
        half = 0.5 * o.column_width
        b.add_plane((-half, 0.0, 0.0), (1.0, 0.0, 0.0), material, name="gate_left")
        b.add_plane((half, 0.0, 0.0), (-1.0, 0.0, 0.0), material, name="gate_right")
        b.add_plane((0.0, -0.5 * o.slot, 0.0), (0.0, 1.0, 0.0), material, name="front")
        b.add_plane((0.0, 0.5 * o.slot, 0.0), (0.0, -1.0, 0.0), material, name="back")
        b.add_box((0.0, 0.0, -0.5 * o.plate_thickness), (o.plate_width, o.slot + 8.0 * r, o.plate_thickness),
                  material, name="plate")
        below = o.plate_thickness + 4.0 * r  # what ran off the plate leaves the scene under it
        b.add_outlet(Box((0.0, 0.0, -below - 0.5), (o.plate_width + 2.0, o.slot + 2.0, 1.0)), name="below")
        self._shape = shape
        return b, {"dt": o.dt, "features": bead_features(o), "neighbors_per_particle": 32}

    def after_build(self, sim):
        self._series = {"t": [], "kinetic": [], "on_plate": [], "moving": []}
        self._gates = [sim.wall_id("gate_left"), sim.wall_id("gate_right")]
        self._open = False

    def default_steps(self, sim):
        return int(math.ceil((self.options.settle + self.options.collapse) / self.options.dt))

    def sample_interval(self, sim):
        return max(1, int(round(self.options.sample_every / sim.dt)))

    def before_chunk(self, sim):
        if not self._open and sim.time >= self.options.settle - 0.5 * sim.dt:
            for gate in self._gates:
                sim.set_wall_active(gate, False)
            self._open = True

    def sample(self, sim):
        here = sim.active()
        x = sim.positions()
        on = here & (x[:, 2] > 0.0) & (np.abs(x[:, 0]) < 0.5 * self.options.plate_width + self._shape.bounding_radius)
        s = self._series
        s["t"].append(sim.time)
        s["kinetic"].append(sim.energies()["kinetic"])
        s["on_plate"].append(int(np.count_nonzero(on)))
        speeds = np.linalg.norm(sim.velocities()[on], axis=1)
        s["moving"].append(float(np.mean(speeds > REST_SPEED)) if on.any() else 0.0)

    def finished(self, sim):
        """At rest: REST_WINDOW s after the gates opened, at most REST_FRACTION of the plate's particles
        faster than REST_SPEED, and none has left the plate, over the last REST_WINDOW s."""
        s = self._series
        t = np.asarray(s["t"])
        if not self._open or len(t) == 0 or t[-1] < self.options.settle + REST_WINDOW:
            return False
        recent = t >= t[-1] - REST_WINDOW
        counts = np.asarray(s["on_plate"])[recent]
        return bool(np.all(np.asarray(s["moving"])[recent] <= REST_FRACTION) and counts.min() == counts.max())

    def finish(self, sim):
        o = self.options
        here = sim.active()
        x, q, v = sim.positions()[here], sim.orientations()[here], sim.velocities()[here]
        r = self._shape.bounding_radius
        heap = heap_angles(x, q, self._shape.vertices, r, o.plate_width)
        cx, cz = heap.pop("_contour")
        on_plate = heap.pop("_on_plate")
        out = {"particles_initial": int(sim.model.particle_count), "in_scene_end": int(here.sum()),
               "taken_out": int(sim.outlet_counts()["below"]["count"]),
               "kinetic_energy_end": float(sim.energies()["kinetic"]),
               "max_speed_end": float(np.linalg.norm(v[on_plate], axis=1).max()) if on_plate.any() else 0.0}
        speeds = np.linalg.norm(v[on_plate], axis=1)
        out["moving_fraction_end"] = float(np.mean(speeds > REST_SPEED)) if on_plate.any() else 0.0
        out["at_rest"] = out["moving_fraction_end"] <= REST_FRACTION
        out["measured_after_release_s"] = float(sim.time - o.settle)
        out.update(heap)
        out["_arrays"] = {f"series_{k}": np.asarray(val, dtype=float) for k, val in self._series.items()}
        out["_arrays"].update(contour_x=cx, contour_z=cz)
        return out

    def state_dict(self):
        return {"open": self._open}, {f"series_{k}": np.asarray(v, dtype=float) for k, v in self._series.items()}

    def load_state_dict(self, state, arrays):
        self._open = bool(state["open"])
        self._series = {k: list(arrays[f"series_{k}"]) for k in self._series}

    @classmethod
    def plot(cls, metrics, path):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        a = metrics.get("_arrays", {})
        if "contour_x" not in a:
            return
        fig, ax = plt.subplots(figsize=(6, 3))
        ax.plot(a["contour_x"], a["contour_z"], ".", ms=2, label="upper contour")
        for side in ("left", "right"):
            fit = metrics.get(f"{side}_fit")
            if fit:
                xx = np.asarray(fit["x_range"])
                ax.plot(xx, fit["slope"] * xx + fit["intercept"], "-", label=f"{side} {fit['angle']:.1f} deg")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m]")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)


def _centred(reach: float, spacing: float) -> np.ndarray:
    """Lattice coordinates within +-reach, symmetric about 0, ``spacing`` apart."""
    n = int(math.floor(2.0 * reach / spacing + 1e-9))
    return spacing * (np.arange(n + 1) - 0.5 * n)


def heap_angles(x: np.ndarray, q: np.ndarray, vertices: np.ndarray, radius: float, plate_width: float) -> dict:
    """The heap's flank angles on the plate (top at z = 0, centred on x = 0) from the particles' centres
    ``x`` [m] (n, 3), orientations ``q`` (x, y, z, w) (n, 4) and the shape's body-frame mesh ``vertices``
    [m] (v, 3); ``radius`` is the shape's bounding radius [m]."""
    piled = resting_mask(x, radius, [0.0])
    on_plate = piled & (x[:, 2] > 0.0) & (np.abs(x[:, 0]) < 0.5 * plate_width + radius)
    size = 2.0 * radius
    points = world_vertices(x[on_plate], q[on_plate], [vertices], np.zeros(int(on_plate.sum()), dtype=np.int64))
    cx, cz = upper_contour(points[:, [0, 2]], -0.5 * plate_width, 0.5 * plate_width, size / 8.0)
    flanks = pile_flanks(cx, cz, 0.0, size=size)
    angles = [f["angle"] for f in (flanks["left"], flanks["right"]) if f is not None]
    # the triangle on the plate with the contour's cross-section A above the first grain layer (the
    # toes stand one grain high at the plate's edges): (L/2)^2 tan(theta) = A
    seen = np.isfinite(cz)  # a bin no vertex fell in takes its height from its neighbours
    bins = -0.5 * plate_width + (np.arange(len(cz)) + 0.5) * size / 8.0
    heights = np.where(seen, cz, np.interp(bins, cx[seen], cz[seen]) if seen.any() else 0.0)
    area = float(np.sum(np.clip(heights - size, 0.0, None)) * size / 8.0)
    return {"on_plate": int(on_plate.sum()), "crest_height": flanks["crest_z"], "section_area": area,
            "triangle_angle_deg": float(np.degrees(np.arctan(area / (0.5 * plate_width) ** 2))),
            "left_angle_deg": None if flanks["left"] is None else flanks["left"]["angle"],
            "right_angle_deg": None if flanks["right"] is None else flanks["right"]["angle"],
            "angle_deg": float(np.mean(angles)) if angles else None,
            "left_fit": flanks["left"], "right_fit": flanks["right"],
            "_contour": (cx, cz), "_on_plate": on_plate}


SCENE = PileScene
