"""Independent float64 references for the tests (numpy only; nothing here calls sdfdem)."""

from __future__ import annotations

import numpy as np


def polyhedron_mass_properties(vertices: np.ndarray, faces: np.ndarray):
    """Exact volume, centre of mass and inertia tensor (about the centre, unit density) of a closed,
    outward-wound triangle mesh, by signed tetrahedra from the origin.

    For a tetrahedron (0, a, b, c) of signed volume V = det[a b c] / 6, the second moments are
    integral x_i x_j dV = V/20 (sum_k p_ki p_kj + (sum_k p_ki)(sum_k p_kj)) over its vertices p_k
    (the origin contributes nothing).
    """
    v = np.asarray(vertices, dtype=np.float64)
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    volume = vol.sum()
    centroid = (vol[:, None] * (a + b + c) / 4.0).sum(0) / volume
    s = a + b + c
    second = np.zeros((3, 3))
    for p in (a, b, c):
        second += np.einsum("n,ni,nj->ij", vol / 20.0, p, p)
    second += np.einsum("n,ni,nj->ij", vol / 20.0, s, s)
    second -= volume * np.outer(centroid, centroid)  # move to the centre of mass
    inertia = np.trace(second) * np.eye(3) - second
    return volume, centroid, inertia


def point_triangle_distance(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Distance from each point (n, 3) to each triangle (m, 3, 3); returns (n, m). Ericson's method."""
    p = points[:, None, :]
    a, b, c = tri[None, :, 0], tri[None, :, 1], tri[None, :, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.sum(ab * ap, -1), np.sum(ac * ap, -1)
    bp = p - b
    d3, d4 = np.sum(ab * bp, -1), np.sum(ac * bp, -1)
    cp = p - c
    d5, d6 = np.sum(ab * cp, -1), np.sum(ac * cp, -1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
        closest = a + ab * v[..., None] + ac * w[..., None]  # interior
        # edges
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    closest = np.where(((vc <= 0) & (d1 >= 0) & (d3 <= 0))[..., None], a + ab * t_ab[..., None], closest)
    closest = np.where(((vb <= 0) & (d2 >= 0) & (d6 <= 0))[..., None], a + ac * t_ac[..., None], closest)
    closest = np.where(((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0))[..., None], b + (c - b) * t_bc[..., None],
                       closest)
    # vertices
    closest = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, closest)
    closest = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, closest)
    closest = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, closest)
    return np.linalg.norm(p - closest, axis=-1)


def winding_number(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Generalised winding number (solid angle / 4 pi) of a closed mesh at each point: 1 inside, 0 out."""
    tri = vertices[faces]
    a = tri[None, :, 0] - points[:, None]
    b = tri[None, :, 1] - points[:, None]
    c = tri[None, :, 2] - points[:, None]
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    num = np.einsum("nmi,nmi->nm", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("nmi,nmi->nm", a, b) * lc + np.einsum("nmi,nmi->nm", b, c) * la \
        + np.einsum("nmi,nmi->nm", c, a) * lb
    return (2.0 * np.arctan2(num, den)).sum(1) / (4.0 * np.pi)


def exact_sdf(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, chunk: int = 512) -> np.ndarray:
    """Signed distance (negative inside) from points to a closed mesh, float64."""
    out = np.empty(len(points))
    tri = vertices[faces]
    for k in range(0, len(points), chunk):
        p = points[k:k + chunk]
        dist = point_triangle_distance(p, tri).min(1)
        inside = winding_number(p, vertices, faces) > 0.5
        out[k:k + chunk] = np.where(inside, -dist, dist)
    return out


def trilinear(values: np.ndarray, origin: np.ndarray, dx: float, points: np.ndarray):
    """The paper's eqs. (5)-(8) in float64: value and gradient of the trilinear interpolant."""
    u = (points - origin) / dx
    i = np.floor(u).astype(int)
    f = u - i
    x, y, z = f[:, 0], f[:, 1], f[:, 2]
    ix, iy, iz = i[:, 0], i[:, 1], i[:, 2]
    d = {(a, b, c): values[ix + a, iy + b, iz + c] for a in (0, 1) for b in (0, 1) for c in (0, 1)}
    a0 = d[0, 0, 0]
    a1 = d[1, 0, 0] - d[0, 0, 0]
    a2 = d[0, 1, 0] - d[0, 0, 0]
    a3 = d[0, 0, 1] - d[0, 0, 0]
    a4 = d[0, 0, 0] - d[1, 0, 0] - d[0, 1, 0] + d[1, 1, 0]
    a5 = d[0, 0, 0] - d[0, 1, 0] - d[0, 0, 1] + d[0, 1, 1]
    a6 = d[0, 0, 0] - d[1, 0, 0] - d[0, 0, 1] + d[1, 0, 1]
    a7 = -d[0, 0, 0] + d[1, 0, 0] + d[0, 1, 0] + d[0, 0, 1] - d[1, 1, 0] - d[0, 1, 1] - d[1, 0, 1] + d[1, 1, 1]
    value = a0 + a1 * x + a2 * y + a3 * z + a4 * x * y + a5 * y * z + a6 * x * z + a7 * x * y * z
    grad = np.stack([a1 + a4 * y + a6 * z + a7 * y * z, a2 + a4 * x + a5 * z + a7 * x * z,
                     a3 + a5 * y + a6 * x + a7 * x * y], -1) / dx
    return value, grad


def hertz_damped_restitution(beta: float, steps: int = 200000) -> float:
    """Restitution of the 1-D model m x'' = -k x^1.5 - beta sqrt(5 m k_n(x)) x' with
    k_n(x) = k sqrt(x) (units scaled out: m = k = v0 = 1), by RK4 until the contact ends.

    With this damping law the restitution does not depend on impact speed or stiffness, so one
    dimensionless integration gives it for all.
    """
    def accel(x, v):
        if x <= 0.0:
            return 0.0
        kn = np.sqrt(x)
        return -kn * x - beta * np.sqrt(5.0 * kn) * v

    x, v = 0.0, 1.0
    t_contact = 2.94 * 1.0  # generous bound on the dimensionless contact time
    h = 4.0 * t_contact / steps
    for _ in range(steps):
        k1x, k1v = v, accel(x, v)
        k2x, k2v = v + 0.5 * h * k1v, accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
        k3x, k3v = v + 0.5 * h * k2v, accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
        k4x, k4v = v + h * k3v, accel(x + h * k3x, v + h * k3v)
        x_new = x + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v_new = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if x_new < 0.0 and v_new < 0.0:  # left the contact: interpolate the exit speed
            return -v_new if x == x_new else -(v + (v_new - v) * x / (x - x_new))
        x, v = x_new, v_new
    raise RuntimeError("contact did not end within the integration window")
