"""Step times of fixed workloads with whichever sdfdem is importable: compare two versions on one machine.

    python -m benchmarks.step_compare --label new --out new.json [--device cuda] [--friction-model spring]
    PYTHONPATH=OLD_TREE python -m benchmarks.step_compare --label old --out old.json

Workloads: the paper's full-size hopper (both samples, doors shut, after ``--settle`` steps) and
dense packs of spheres and ellipsoids (``benchmarks.workloads.granular_pack``) at the ``--sizes``
given; each timed over graph replays through ``Simulator.step`` after a warm-up, with device
synchronisation. ``--deterministic`` builds with Warp's deterministic atomics. An older sdfdem that
lacks an option (``friction_model``, ``deterministic``) is run without it and the JSON says so.
"""

from __future__ import annotations

import argparse
import inspect
import json
import time

import warp as wp

import sdfdem
from sdfdem.devices import quiet_warp, resolve_device


def _features(friction_model):
    """The features of the packs: the paper's contact rule (the one every tree has, so old and new trees time the
    same contact work; the patch model's cost: ``benchmarks.contact_model_cost``), with ``friction_model``."""
    if not hasattr(sdfdem, "Features"):
        return None if friction_model is None else "unsupported"
    params = inspect.signature(sdfdem.Features).parameters
    chosen = {"contact_model": "node"} if "contact_model" in params else {}
    if friction_model is not None:
        if "friction_model" not in params:
            return "unsupported"
        chosen["friction_model"] = friction_model
    return sdfdem.Features(**chosen) if chosen else None


def _build_kwargs(sim_builder, features, deterministic) -> dict:
    params = inspect.signature(sim_builder.build).parameters
    kwargs = {}
    if features not in (None, "unsupported"):
        kwargs["features"] = features
    if deterministic and "deterministic" in params:
        kwargs["deterministic"] = True
    return kwargs


def time_sim(sim, settle: int, steps: int) -> dict:
    dev = sim.device
    sim.step(settle)
    wp.synchronize_device(dev)
    t0 = time.perf_counter()
    sim.step(steps)
    wp.synchronize_device(dev)
    step_s = (time.perf_counter() - t0) / steps
    n = sim.model.particle_count
    out = {"particles": n, "steps": steps, "step_s": step_s, "particle_steps_per_s": n / step_s,
           "contacts": sim.contact_count(), "features": sim.model.features.as_dict()}
    if hasattr(sim, "pair_list_rebuilds"):
        out["pair_list_rebuilds"] = sim.pair_list_rebuilds
    return out


def hopper(sample: str, dev, friction_model, deterministic, settle, steps) -> dict:
    from sdfdem.app.scene import option_defaults
    from sdfdem.scenes import get_scene

    scene = get_scene("hopper")
    fields = {f for f in inspect.signature(scene.Options).parameters}
    options = {"sample": sample}
    if friction_model and "friction" in fields:
        options["friction"] = friction_model
    run = scene(option_defaults(scene, **options))
    kwargs = {"deterministic": True} if deterministic and "deterministic" in inspect.signature(run.build).parameters \
        else {}
    return time_sim(run.build(dev, **kwargs), settle, steps)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default=None)
    p.add_argument("--label", default="this tree")
    p.add_argument("--out", default=None)
    p.add_argument("--sizes", default="100000,1000000", help="pack sizes, comma-separated ('' for none)")
    p.add_argument("--kinds", default="sphere,ellipsoid")
    p.add_argument("--friction-model", default=None, choices=["spring", "regularised"])
    p.add_argument("--deterministic", action="store_true")
    p.add_argument("--settle", type=int, default=400)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--hopper-settle", type=int, default=4000)
    p.add_argument("--hopper-steps", type=int, default=2000)
    p.add_argument("--no-hopper", action="store_true")
    args = p.parse_args(argv)
    quiet_warp()
    from benchmarks.workloads import granular_pack

    dev = resolve_device(args.device)
    features = _features(args.friction_model)
    result = {"label": args.label, "sdfdem": sdfdem.__file__, "device_name": dev.name, "warp": wp.config.version,
              "friction_model": args.friction_model, "friction_model_supported": features != "unsupported",
              "deterministic": args.deterministic, "workloads": {}}
    if not args.no_hopper:
        for sample in ("spheres", "ellipsoids"):
            r = hopper(sample, dev, args.friction_model, args.deterministic, args.hopper_settle, args.hopper_steps)
            result["workloads"][f"hopper_{sample}"] = r
            print(f"{args.label}: hopper {sample}: {r['step_s'] * 1e3:.4f} ms/step", flush=True)
    for kind in filter(None, args.kinds.split(",")):
        for n in (int(float(s)) for s in filter(None, args.sizes.split(","))):
            b = granular_pack(n, kind, spacing=1.001, jitter=0.0)
            sim = b.build(dev, dt=5e-5, **_build_kwargs(b, features, args.deterministic))
            r = time_sim(sim, args.settle, args.steps)
            result["workloads"][f"pack_{kind}_{n}"] = r
            print(f"{args.label}: pack {kind} N={n}: {r['step_s'] * 1e3:.3f} ms/step "
                  f"({r['particle_steps_per_s']:.3g} particle-steps/s)", flush=True)
            del sim
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    return result


if __name__ == "__main__":
    main()
