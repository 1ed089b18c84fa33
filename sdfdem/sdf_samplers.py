"""The SDF samplers' device objects (``wp.Volume``, ``wp.Texture3D``) and a host-side sampling helper.

All three samplers (``Features.sampler``: dense, volume, texture) read the same grid of node values,
``values[ix, iy, iz]`` at ``origin + dx * (ix, iy, iz)``; they differ in how they interpolate.
"""

from __future__ import annotations

import numpy as np
import warp as wp


def make_volume(values: np.ndarray, origin, dx: float, device) -> wp.Volume:
    """A dense-filled NanoVDB volume whose voxel (i, j, k) holds ``values[i, j, k]``."""
    return wp.Volume.load_from_numpy(np.ascontiguousarray(values, dtype=np.float32),
                                     min_world=tuple(float(c) for c in origin), voxel_size=float(dx),
                                     bg_value=float(np.max(values)), device=device)


def make_texture(values: np.ndarray, device) -> wp.Texture3D:
    """A linearly filtered, clamped 3D texture in unnormalised coordinates (texel (i, j, k) centred
    at (i, j, k) + 0.5) holding ``values[i, j, k]``."""
    return wp.Texture3D(np.ascontiguousarray(np.transpose(values, (2, 1, 0)), dtype=np.float32),
                        filter_mode=wp.TextureFilterMode.LINEAR, address_mode=wp.TextureAddressMode.CLAMP,
                        normalized_coords=False, device=device)


def sample_grid(values: np.ndarray, origin, dx: float, points: np.ndarray, sampler: str = "dense", device="cpu"):
    """Sample a grid at body-frame points with one sampler; returns (inside [N] int, value [N] m,
    gradient [N, 3]) as numpy (float64)."""
    from .kernels.sdf import make_sample_kernel

    nx, ny, nz = values.shape
    flat = wp.array(np.asarray(values, dtype=np.float32).ravel(order="F"), dtype=float, device=device)
    vol = make_volume(values, origin, dx, device) if sampler == "volume" else None
    tex = make_texture(values, device) if sampler == "texture" else None
    volumes = wp.array([vol.id if vol else 0], dtype=wp.uint64, device=device)
    textures = wp.array([tex], dtype=wp.Texture3D, device=device) if tex else wp.empty(0, dtype=wp.Texture3D,
                                                                                       device=device)
    n = len(points)
    pts = wp.array(np.asarray(points, dtype=np.float32), dtype=wp.vec3, device=device)
    inside = wp.zeros(n, dtype=int, device=device)
    val = wp.zeros(n, dtype=float, device=device)
    grad = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(make_sample_kernel(sampler), dim=n,
              inputs=[flat, 0, volumes, textures, 0, wp.vec3i(nx, ny, nz), wp.vec3(*np.asarray(origin, np.float32)),
                      float(dx), pts], outputs=[inside, val, grad], device=device)
    return inside.numpy(), val.numpy().astype(np.float64), grad.numpy().astype(np.float64)


__all__ = ["make_texture", "make_volume", "sample_grid"]
