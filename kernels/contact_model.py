"""Contact force law at one contact point (paper eqs. 10-17, with eq. 11 corrected).

Normal: Hertz, ``F_el = (4/3) E* sqrt(R* d) d`` (i.e. ``k_n = (4/3) E* sqrt(R* d)``), plus viscous
damping ``-C_n v_n`` with ``C_n = beta sqrt(5 m* k_n)`` and ``beta = -ln(e) / sqrt(ln(e)^2 + pi^2)``
(eq. 13; zero for e = 1). Tangential, one of two laws (``Features.friction_model``):

- regularised Coulomb friction (eq. 17) at every contact point, of magnitude ``mu max(F_n, 0)``
  opposing the sliding velocity, scaled by ``(v_t / v_eps)(2 - v_t / v_eps)`` below ``v_eps``
  (:func:`make_contact_force`);
- the spring law, once per contacting pair (:func:`make_pair_law`): a tangential spring with a
  Coulomb cap and, optionally, a rolling-resistance moment, both kept from step to step. Its normal,
  contact point and Hertz depth are the pair's, from its contact points weighted by their elastic
  normal forces; the normal force (with its per-point dashpots) stays the contact points'.

Each physics term is compiled only when the scene uses it (``wp.static`` switches).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

_CACHE = {}


#: The patch model's overlap energy ``U = c E* T / sqrt(Q)``, from the moments Q = sum a_k d_k^2 / 2 and
#: T = sum a_k d_k^3 / 3 of its contact points' depths d_k over their areas a_k. A paraboloidal contact of
#: depth d (radii R_1, R_2, R = sqrt(R_1 R_2)) has Q = pi R d^3 / 3 and T = pi R d^4 / 6, so U is Hertz's
#: (8/15) E* sqrt(R) d^(5/2) for c = (8/15) 6 / sqrt(3 pi).
PATCH_C = wp.constant((8.0 / 15.0) * 6.0 / (3.0 * 3.141592653589793) ** 0.5)
#: A flat face of area A pressed by d (Q = A d^2 / 2, T = A d^3 / 3) is then a spring ``PATCH_FLAT E* sqrt(A)``,
#: 2 sqrt(2) c / 3 = 0.983: 13 % below the rigid flat punch's 2 / sqrt(pi) (Johnson 1985, 5.2).
PATCH_FLAT = wp.constant((8.0 / 15.0) * 6.0 / (3.0 * 3.141592653589793) ** 0.5 * 2.0 * 2.0**0.5 / 3.0)

MODELS = ("node", "area", "patch")


def _model(model) -> str:
    value = getattr(model, "value", model)
    if value not in MODELS:
        raise ValueError(f"contact model must be one of {MODELS}, got {model!r}")
    return value


def make_contact_force(damping: bool, friction: bool, model: str = "node", no_tension: bool = False):
    """Return a ``@wp.func`` computing the force on the node body at one contact point.

    With ``no_tension`` the normal force is never negative (the dashpot does not pull a separating
    contact point back; the spring law's scenes), otherwise it is eq. 13-15 as the paper writes them.

    ``model``: ``"node"`` (Hertz of the bounding radii at every point), ``"area"`` (the local pressure
    ``E* sqrt(d) / (pi sqrt(R*))`` times the node's area weight ``area_weight``, with a dashpot of the
    node's own stiffness ``d F_el / d d``, not calibrated to e) or ``"patch"`` (``area_weight * d``, which the
    narrow phase and the walls replace by the rates of the contact's overlap moments, :func:`patch_cell`,
    whose pair sums :func:`patch_factors` combines; its damping is the pair dashpot's, so ``damping`` must be
    False with it).

    The returned function has signature
    ``(depth, normal, elastic_scale, area_weight, v_rel, e_star, r_star, m_star, beta, mu, v_eps) -> wp.vec3``
    where ``normal`` is the unit normal from the SDF body A to the node body B (outward of A),
    ``elastic_scale`` multiplies the elastic term (|grad SDF| for the potential-consistent normal
    force, 1 for the paper's), ``v_rel = v_B - v_A`` at the contact point, and the result is the
    force [N] on B (A receives its negative; under the patch model, before the pair's factor).
    """
    model = _model(model)
    if model == "patch" and damping:
        raise ValueError("the patch model's damping is the pair dashpot (normal_damping='pair')")
    key = (bool(damping), bool(friction), model, bool(no_tension))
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
        f_n = float(0.0)
        if wp.static(model == "patch"):
            f_n = elastic_scale * area_weight * depth
        if wp.static(model == "area"):
            f_n = elastic_scale * area_weight * e_star * wp.sqrt(depth / r_star) / wp.pi
            if wp.static(damping):
                k_node = 0.5 * area_weight * e_star / (wp.pi * wp.sqrt(r_star * depth))
                f_n = f_n - beta * wp.sqrt(5.0 * m_star * k_node) * v_n
        if wp.static(model == "node"):
            k_n = (4.0 / 3.0) * e_star * wp.sqrt(r_star * depth)
            f_n = elastic_scale * k_n * depth
            if wp.static(damping):
                f_n = f_n - beta * wp.sqrt(5.0 * m_star * k_n) * v_n
        if wp.static(no_tension):
            f_n = wp.max(f_n, 0.0)  # a dashpot never pulls a separating point back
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


def make_contact_energy(model: str):
    """``@wp.func (depth, e_star, r_star, area_weight) -> float``: the elastic energy of one contact
    point for the chosen contact model (Hertz per node or the area model's pressure; the patch model's
    energy is the whole contact's, :func:`patch_energy`)."""
    model = _model(model)
    if model in _ENERGY_CACHE:
        return _ENERGY_CACHE[model]

    @wp.func
    def contact_energy(depth: float, e_star: float, r_star: float, area_weight: float) -> float:
        if wp.static(model == "patch"):
            return 0.5 * area_weight * depth * depth
        if wp.static(model == "area"):
            return pressure_energy(depth, e_star, r_star, area_weight)
        return hertz_energy(depth, e_star, r_star)

    _ENERGY_CACHE[model] = contact_energy
    return contact_energy


_ELASTIC_CACHE = {}


def make_contact_elastic(model: str):
    """``@wp.func (depth, elastic_scale, area_weight, e_star, r_star) -> float``: the elastic part of a
    contact point's normal force [N] (the spring law weights the pair's normal and contact point by it;
    under the patch model ``a d`` of its share of area a, so its sum is the sampled overlap volume [m^3])."""
    model = _model(model)
    if model in _ELASTIC_CACHE:
        return _ELASTIC_CACHE[model]

    @wp.func
    def contact_elastic(depth: float, elastic_scale: float, area_weight: float, e_star: float, r_star: float) -> float:
        if wp.static(model == "patch"):
            return elastic_scale * area_weight * depth
        if wp.static(model == "area"):
            return elastic_scale * area_weight * e_star * wp.sqrt(depth / r_star) / wp.pi
        return elastic_scale * (4.0 / 3.0) * e_star * wp.sqrt(r_star * depth) * depth

    _ELASTIC_CACHE[model] = contact_elastic
    return contact_elastic


@wp.struct
class PairTangential:
    """The spring law's result for one contacting pair."""

    force: wp.vec3
    """Tangential force on the second body [N] (the first receives its negative)."""
    moment: wp.vec3
    """Twisting and rolling-resistance moment on the first body [N m] (the second receives its negative)."""
    spring: wp.vec3
    """The updated tangential spring force [N] (history)."""
    rolling: wp.vec3
    """The updated moment springs [N m] (history: rolling part in the tangent plane, twisting along the normal)."""


@wp.func
def turn_into_plane(v: wp.vec3, normal: wp.vec3) -> wp.vec3:
    """``v`` with its normal component removed and its length kept: a stored spring follows the
    contact plane as the bodies turn."""
    length = wp.length(v)
    t = v - wp.dot(v, normal) * normal
    t_len = wp.length(t)
    if t_len > 0.0:
        return t * (length / t_len)
    return wp.vec3(0.0)


@wp.func
def hertz_depth(f_el: float, e_star: float, r_star: float) -> float:
    """The Hertz overlap [m] that carries the elastic normal force ``f_el`` [N] (Hertz's law inverted)."""
    return wp.pow(0.75 * f_el / (e_star * wp.sqrt(r_star)), 2.0 / 3.0)


#: Damping ratio of the rolling dashpot (Ai et al. 2011, Powder Technol. 206: 269, recommend 0.3),
#: acting while the rolling moment is below its limit.
ROLLING_DAMPING_RATIO = 0.3
#: A contact node whose force has a component above this along the node's own outward unit normal is
#: "reversed": the force pushes its body's surface out, towards the other body (cos 84 deg; a node
#: pushed tangentially, as on the side face of a box pressed into a floor, is not).
REVERSED_COSINE = 0.1
#: ... and deeper than this fraction of the other body's inscribed radius: a contact that deep pulls
#: because the bodies have passed through each other (a sphere's nodes reverse past its centre, at its
#: radius). A shallower reversed node is one beside a sharp convex ridge of the other body, whose
#: medial axis reaches its surface there: pushed out through the ridge's other face, not pulled through.
REVERSED_MIN_DEPTH = 0.25

_STIFFNESS_CACHE = {}


def make_contact_stiffness(model: str):
    """``@wp.func (depth, elastic_scale, area_weight, e_star, r_star) -> float``: d F_el / d d of one
    contact point [N/m] (the pair dashpot sums them into the pair's stiffness). Under the patch model
    the point's area ``area_weight`` [m^2]: its sum is the contact's area A, whose flatness V / (A d) sets
    the pair dashpot's spread (:func:`spread_share`)."""
    model = _model(model)
    if model in _STIFFNESS_CACHE:
        return _STIFFNESS_CACHE[model]

    @wp.func
    def contact_stiffness(depth: float, elastic_scale: float, area_weight: float, e_star: float,
                          r_star: float) -> float:
        if wp.static(model == "patch"):
            return area_weight
        if wp.static(model == "area"):
            return elastic_scale * area_weight * e_star / (2.0 * wp.pi * wp.sqrt(r_star * depth))
        return elastic_scale * 2.0 * e_star * wp.sqrt(r_star * depth)

    _STIFFNESS_CACHE[model] = contact_stiffness
    return contact_stiffness


@wp.func
def patch_share(normal_a: wp.vec3, normal_b: wp.vec3) -> float:
    """The share of a contact point's cell that lies on the contact, ``(n_a . n_b)^2`` (``normal_a``: the
    other body's outward normal there; ``normal_b``: the point's own surface normal): 1 where the two surfaces
    are parallel (a curved contact, a face on a face), 1/2 at a cube's edge (its normal between the two faces,
    half its cell on the face in contact) and 1/3 at its corner. It depends on the bodies' orientation, not on
    the depth, so it keeps the overlap energy a function of the pose (up to its slow change with the angle)."""
    c = wp.dot(normal_a, normal_b)  # squared: a shell's node normal may face either way
    return c * c


#: Largest tilt (tangent of the angle) between a node's cell and the other surface that the cell model
#: follows (30 deg): beyond it a cell is counted at the tilt's cap (only deep contacts on curved bodies
#: tilt that far inside the patch).
PATCH_TILT_MAX = wp.constant(0.5773503)


@wp.struct
class PatchCell:
    """One contact point's cell under the patch model (:func:`patch_cell`)."""

    rates: wp.vec4
    """(dT/dd [m^4], dQ/dd [m^3], T_k [m^5], Q_k [m^4]): its part of the moments and their rates with its depth."""
    turn_t: wp.vec3
    """Rate of its T_k with a turn of the node's body [m^5/rad] (the tilt of its cell), world axes."""
    turn_q: wp.vec3
    """... and of its Q_k [m^4/rad]."""
    dot_t: float
    """Rate of its T_k with the cosine ``n_a . n_b`` between the two normals [m^5] (its share and its tilt)."""
    dot_q: float
    """... and of its Q_k [m^4]."""
    tilt_t: float
    """Rate of its T_k with the scale of its tilt (``NormalSample.tilt_scale``) [m^5]."""
    tilt_q: float
    """... and of its Q_k [m^4]."""
    area: float
    """The part of its area inside the other body [m^2] (the dashpot's spread weight)."""
    reach: float
    """Depth of its deepest corner [m] (> 0: the cell touches)."""


@wp.func
def _cell_mean(d: float, c: float, p: float) -> wp.vec2:
    """(mean, d mean / dc) over x in [-1, 1] of (d + c x)_+^p (``c`` >= 0, ``p`` 1, 2 or 3): a cell's depth
    profile, linear across it (integer powers by products: the narrow phase and the walls call it per cell)."""
    if c <= 1.0e-3 * wp.abs(d):
        dp = wp.max(d, 0.0)
        if p == 1.0:
            return wp.vec2(dp, 0.0)
        if p == 2.0:
            return wp.vec2(dp * dp, 2.0 * c / 3.0)
        return wp.vec2(dp * dp * dp, 2.0 * dp * c)
    u = wp.max(d + c, 0.0)
    v = wp.max(d - c, 0.0)
    up = u  # u^p, v^p
    vp = v
    if p >= 2.0:
        up = up * u
        vp = vp * v
    if p >= 3.0:
        up = up * u
        vp = vp * v
    mean = (up * u - vp * v) / (2.0 * c * (p + 1.0))
    return wp.vec2(mean, (up + vp) / (2.0 * c) - mean / c)


@wp.func
def patch_cell(depth: float, area: float, normal_a: wp.vec3, normal_b: wp.vec3, cell: wp.vec2,
               tilt_scale: float) -> PatchCell:
    """A contact point's cell as the patch model integrates it: the point's cell of area ``area`` [m^2] (its
    share counted) is a square of side ``cell[0]`` [m] on the tangent plane at the node (``normal_b`` the
    node's normal), lowered by ``cell[1]`` [m], the mean height of the tangent plane over the curved surface
    (kappa a / 12), and tilted against the other surface (``normal_a``) by the angle between them, so its
    depth runs linearly across it, ``depth - cell[1] + t x`` for x in [-w/2, w/2], t the tilt's tangent
    (capped at :data:`PATCH_TILT_MAX`), times ``tilt_scale`` (``NormalSample.tilt_scale``: 0 across the other's
    creases). A cell on a crease or a corner (width 0), or more than 60 deg off the other surface, is its
    node's point. A curved body's cells then enter and leave the contact as their
    corners cross the other surface, where its points switched at the nodes. The tilt turns with the bodies:
    ``turn_t``, ``turn_q`` are the moments' rates with a turn of the node's body (a turn of the other body's
    surface gives their negatives), whose couple keeps the force the gradient of the overlap energy."""
    out = PatchCell()
    dot = wp.dot(normal_a, normal_b)
    cos = wp.abs(dot)
    axis = wp.cross(normal_b, normal_a)
    sin = wp.length(axis)
    tilt = sin / wp.max(cos, 1.0e-6)
    capped = tilt >= PATCH_TILT_MAX
    tilt = wp.min(tilt, PATCH_TILT_MAX)
    d = depth - cell[1]
    half = 0.5 * cell[0]
    if cos < 0.5:  # more than 60 deg off the other surface: beside the contact, its node's point
        half = 0.0
        d = depth
    c = half * tilt * tilt_scale
    if area <= 0.0:  # none of its cell on the contact (its surface across the other's): no contact
        return out
    out.reach = d + c
    if out.reach <= 0.0:
        return out
    m1 = _cell_mean(d, c, 1.0)
    m2 = _cell_mean(d, c, 2.0)
    m3 = _cell_mean(d, c, 3.0)
    out.rates = wp.vec4(area * m2[0], area * m1[0], area * m3[0] / 3.0, 0.5 * area * m2[0])
    if c <= 1.0e-3 * wp.abs(d):
        out.area = area
    else:
        out.area = area * wp.clamp(0.5 * (d + c) / c, 0.0, 1.0)
    # rates with dot = n_a . n_b: the share (dot^2, in the area) by 2 / dot of itself, and the tilt's spread
    # c = w t / 2 (t = sin / cos, cos = |dot|) by dc / d dot = -sign(dot) w / (2 sin cos^2), unless capped
    dc = float(0.0)
    if not capped and sin > 1.0e-7:
        dc = -half * tilt_scale * wp.sign(dot) / (sin * cos * cos)
    out.dot_t = area * (2.0 / dot * m3[0] + m3[1] * dc) / 3.0
    out.dot_q = 0.5 * area * (2.0 / dot * m2[0] + m2[1] * dc)
    out.tilt_t = area * m3[1] * half * tilt / 3.0  # c = scale (w / 2) t
    out.tilt_q = 0.5 * area * m2[1] * half * tilt
    # a turn of B by a small angle about n_B x n_A (|n_B x n_A| = sin) raises dot by sin times the angle
    out.turn_t = out.dot_t * axis
    out.turn_q = out.dot_q * axis
    return out


def split_cell_reach(split: int) -> tuple[float, float, float]:
    """How far a node's ``split`` x ``split`` cells reach past it, as multiples (across, corner, drop): their
    centres lie within ``across w`` of the node across its square (``sqrt(2) (split - 1) / (2 split)``, the
    diagonal of the outermost centres), their corners ``corner w`` past their centres at the tilt's cap
    (``tan(30 deg) / (2 split)``) and their centres ``drop s`` behind the tangent plane (``3 (split - 1)^2 /
    split^2`` of the node's sag s: ``kappa r^2 / 2`` at the outermost). A cull by these bounds skips no cell
    that can touch (:func:`sdfdem.shapes.node_cell_reach`, the kernels' per-node culls)."""
    n = float(split)
    return (2.0**0.5 * (n - 1.0) / (2.0 * n), 0.5773503 / (2.0 * n), 3.0 * (n - 1.0) ** 2 / (n * n))


@wp.func
def patch_factors(moment_q: float, moment_t: float, e_star: float) -> wp.vec2:
    """The patch model's factors (alpha, beta) on its two force sums: the overlap energy ``c E* T / sqrt(Q)``
    (``moment_q`` Q [m^4], ``moment_t`` T [m^5]) pushes contact point k along its normal with
    ``dU/dd_k = alpha dT/dd_k + beta dQ/dd_k = a_k d_k (alpha d_k + beta)``, so a pair's force is
    ``alpha sum dT/dd_k n_k + beta sum dQ/dd_k n_k``; alpha = c E* / sqrt(Q), beta = -c E* T / (2 Q^(3/2)).
    A point's force grows from zero as it enters (no jump), the shallow points of a curved contact
    (d_k < T / (2 Q), a quarter of the depth on a paraboloid) pull a little, and the contact pushes."""
    if moment_q <= 0.0:
        return wp.vec2(0.0)
    # in float64: a contact just begun has moments near float32's smallest (Q ~ a d^3 / c for a cell's corner)
    q = wp.float64(moment_q)
    alpha = wp.float64(PATCH_C * e_star) / wp.sqrt(q)
    return wp.vec2(float(alpha), float(wp.float64(-0.5) * alpha * (wp.float64(moment_t) / q)))


@wp.func
def patch_energy(moment_q: float, moment_t: float, e_star: float) -> float:
    """The patch model's overlap energy ``c E* T / sqrt(Q)`` [J]."""
    if moment_q <= 0.0:
        return 0.0
    return PATCH_C * e_star * moment_t / wp.sqrt(moment_q)


#: How a pair's contact points combine (the ``rule`` argument of the pair functions).
RULE_SUM = wp.constant(0)
RULE_AVERAGE = wp.constant(1)
RULE_PATCH = wp.constant(2)


def pair_rule(features) -> int:
    """The ``rule`` constant of a resolved :class:`~sdfdem.Features` (patch, averaging or summing)."""
    if features.patch:
        return 2
    return 1 if features.reduction.value == "average" else 0


@wp.func
def pair_scale(rule: int, count: int, area: float, e_star: float) -> float:
    """Factor on a pair's summed point forces: 1/count averaged (eq. 20), 1 summed and under the patch
    model (whose sums :func:`patch_factors` combines)."""
    if rule == RULE_AVERAGE:
        return 1.0 / float(count)
    return 1.0


@wp.func
def pair_exponent(rule: int, f_el: float, k_el: float, depth: float) -> float:
    """The exponent n of the pair's force-overlap law F ~ d^n (d its deepest point's depth [m]).

    Averaging: 1.5 (a mean of Hertz points grows as d^(3/2) on flat and curved surfaces alike).
    Summing and the patch model: n = k d / F from the pair's stiffness ``k_el`` (summing: its points'
    summed stiffness; patch: :func:`patch_stiffness`)."""
    if rule == RULE_AVERAGE or f_el <= 0.0 or depth <= 0.0:
        return 1.5
    return k_el * depth / f_el


@wp.func
def patch_approach(f_el: float, moment_q: float, volume: float, factors: wp.vec2, depth: float) -> float:
    """The patch model's approach [m] of a pair along its normal: the depth ``depth`` d [m] of its deepest
    point, over the cosine between the points' normals and the pair's, ``F / G``: ``f_el`` F [N] is the
    energy's gradient along the pair's normal, G = sum dU/dd_k = alpha 2 Q + beta V its gradient in the
    points' depths (``moment_q`` Q [m^4], ``volume`` V = sum a_k d_k [m^3], ``factors`` (alpha, beta) of
    :func:`patch_factors`). On a wall the points' normals are the pair's (G = F); on a pair each point's
    depth runs along the other body's normal there, tilted from the pair's, so d grows slower than the
    approach and the stiffness n F / d would be too stiff."""
    gradient = factors[0] * 2.0 * moment_q + factors[1] * volume
    if f_el <= 0.0 or gradient <= f_el:
        return depth
    return depth * gradient / f_el


@wp.func
def patch_stiffness(f_el: float, energy: float, approach: float) -> float:
    """The patch model's pair stiffness [N/m], ``n F / delta`` with the exponent read from the overlap energy
    U [J] the pair stores: a law F = K delta^n stores U = F delta / (n + 1), so n = F delta / U - 1 (``f_el``
    F [N], ``approach`` delta [m], :func:`patch_approach`). U integrates the force over the approach, so n
    is the loading curve's mean exponent, which sets the rebound of a dashpot scaled by it, where the local
    slope (1 while one point touches, 1.5 once the patch is Hertzian) does not; exact for any homogeneous
    profile (a face, a wedge, a paraboloid)."""
    if f_el <= 0.0 or approach <= 0.0 or energy <= 0.0:
        return 0.0
    return wp.max(f_el * approach / energy - 1.0, 1.0) * f_el / approach


@wp.func
def pair_dashpot(zeta_table: wp.array(dtype=float), table_start: int, exponent_count: int, exponent_first: float,
                 exponent_step: float, f_el: float, k_el: float, depth: float, rule: int, m_star: float) -> float:
    """The pair dashpot's coefficient [N s/m], ``2 zeta(n) sqrt(m* k)``.

    The pair's force exponent n (:func:`pair_exponent`), clamped to the table; its stiffness k = n F / d
    (``f_el``, ``k_el``: the pair's elastic force and summed point stiffness as the rule scales them;
    ``depth``: its deepest point's)."""
    if f_el <= 0.0 or depth <= 0.0:
        return 0.0
    n = wp.clamp(pair_exponent(rule, f_el, k_el, depth), exponent_first,
                 exponent_first + exponent_step * float(exponent_count - 1))
    u = (n - exponent_first) / exponent_step
    k = wp.min(int(u), exponent_count - 2)
    w = u - float(k)
    zeta = (1.0 - w) * zeta_table[table_start + k] + w * zeta_table[table_start + k + 1]
    return 2.0 * zeta * wp.sqrt(m_star * n * f_el / depth)


@wp.func
def pair_normal_stiffness(rule: int, f_el: float, k_el: float, depth: float, e_star: float, r_star: float) -> float:
    """The pair's normal stiffness dF/dd [N/m] that the spring law's tangential and rolling stiffnesses
    follow: under the node rules Hertz's ``2 E* sqrt(R* d_H)`` at the Hertz depth d_H that carries the
    elastic force ``f_el``; under the patch model ``n F / d`` of the pair's own law (no bounding radius)."""
    if f_el <= 0.0:
        return 0.0
    if rule == RULE_PATCH:
        if depth <= 0.0:
            return 0.0
        return wp.clamp(pair_exponent(rule, f_el, k_el, depth), 1.0, 2.0) * f_el / depth
    return 2.0 * e_star * wp.sqrt(r_star * hertz_depth(f_el, e_star, r_star))


@wp.func
def normal_inverse_mass(inv_mass: float, inv_inertia: wp.vec3, q: wp.quat, arm: wp.vec3, normal: wp.vec3) -> float:
    """One body's part [1/kg] of the inverse effective mass of a contact along ``normal`` at ``arm`` (the
    contact point relative to the body's centre, world frame): ``1/m + (arm x n) . I^-1 (arm x n)``, the
    inverse inertia from the body's principal inverse moments ``inv_inertia`` [1/(kg m^2)] and its
    orientation ``q``. An impulse J along n at the point changes the point's normal speed by J times it."""
    b = wp.quat_rotate_inv(q, wp.cross(arm, normal))
    return inv_mass + wp.dot(b, wp.cw_mul(inv_inertia, b))


@wp.func
def spread_share(volume: float, area: float, depth: float) -> float:
    """Under the patch model, how much of the pair dashpot is spread over the contact points (the rest
    acts at the pair's contact point on its normal velocity there), from the patch's flatness
    phi = V / (A d) (``volume`` V [m^3] and ``area`` A [m^2] of its points, ``depth`` d its deepest
    point's [m]): 1 on a flat face, 1/2 on a paraboloid or a wedge. On a flat face the points' own
    velocities damp a face rocking on another (share 1); on a curved contact rocking is rolling, and
    spread dashpots would resist it (the points ahead sink, those behind rise), so the share falls to 0
    at phi = 1/2. The node models spread the whole dashpot (they do not call this)."""
    if area <= 0.0 or depth <= 0.0:
        return 1.0
    return wp.clamp(2.0 * volume / (area * depth) - 1.0, 0.0, 1.0)


@wp.func
def no_pull_factor(f_d_normal: float, f_normal: float) -> float:
    """Factor (<= 1) that keeps a dashpot force of normal component ``f_d_normal`` from making the
    total normal force ``f_normal + f_d_normal`` negative."""
    if f_d_normal < -f_normal and f_d_normal < 0.0:
        return wp.max(f_normal, 0.0) / (-f_d_normal)
    return 1.0


_PAIR_LAW_CACHE = {}


def make_pair_law(damping: bool, rolling: bool):
    """``@wp.func`` of the spring law for one contacting pair: the tangential spring and the rolling
    moment, once per pair (its contact points gave the normal force, dashpots included).

    Signature ``(spring, moment, normal, v_rel, w_rel, f_normal, f_el, k_n, patch_r2, e_star, g_star, r_star,
    m_star, i_star, beta, mu, mu_r, dt) -> PairTangential``: ``spring`` and ``moment`` (its rolling
    part in the tangent plane, its twisting part along the normal) are the pair's history, ``normal``
    its unit normal (towards the second body), ``v_rel`` the velocity of
    the second body relative to the first at the contact point, ``w_rel`` the angular velocity of
    the first relative to the second, ``f_normal`` the pair's normal force (along ``normal``) and
    ``f_el`` the size of its elastic part [N], ``k_n`` its normal stiffness [N/m]
    (:func:`pair_normal_stiffness`), ``patch_r2`` the mean square distance [m^2] of its
    contact points from its contact point (elastic weights), ``i_star`` its rolling inertia [kg m^2].

    - tangential spring with Mindlin's no-slip stiffness ``k_t = 4 (G* / E*) k_n`` (``8 G* a`` for a
      contact of radius a, whose normal stiffness is ``2 E* a``): its force is
      kept, turned into the current tangent plane and advanced by ``-k_t v_t dt`` (incremental, so
      a stiffness that changes with the load does no work); while it exceeds ``mu F_n`` the
      contact slides: the spring is truncated to the Coulomb force and no dashpot acts (LIGGGHTS'
      rule); while it sticks a dashpot ``2 sqrt(5/6) beta sqrt(k_t m*)`` (the normal dashpot's form)
      acts beside it, the sum kept inside the Coulomb cone;
    - twisting: the patch's friction against relative spin about the normal, a torsional spring
      ``k_t <r^2>`` (the tangential stiffness spread over the contact points) capped at
      ``mu F_n sqrt(<r^2>)``, with the dashpot ``c_t <r^2>`` while it sticks (a flat face resting
      on a wall does not spin freely; a point contact has <r^2> -> 0 and no twist resistance);
    - rolling (EPSD2): ``k_r = 2.25 k_n mu_r^2 R*^2`` (R* of the bounding radii), the moment advanced
      by ``-k_r w_r dt`` (w_r: the relative rotation about axes in the tangent plane) and capped at
      ``mu_r R* F_n``; below the cap a dashpot ``2 ROLLING_DAMPING_RATIO sqrt(k_r I*)`` damps the
      rocking, the sum within the cap.
    """
    key = (bool(damping), bool(rolling))
    if key in _PAIR_LAW_CACHE:
        return _PAIR_LAW_CACHE[key]

    @wp.func
    def pair_law(
        spring: wp.vec3,
        moment_history: wp.vec3,
        normal: wp.vec3,
        v_rel: wp.vec3,
        w_rel: wp.vec3,
        f_normal: float,
        f_el: float,
        k_n: float,
        patch_r2: float,
        e_star: float,
        g_star: float,
        r_star: float,
        m_star: float,
        i_star: float,
        beta: float,
        mu: float,
        mu_r: float,
        dt: float,
    ) -> PairTangential:
        out = PairTangential()
        out.force = wp.vec3(0.0)
        out.moment = wp.vec3(0.0)
        out.spring = wp.vec3(0.0)
        out.rolling = wp.vec3(0.0)
        if f_el <= 0.0:
            return out
        v_t = v_rel - wp.dot(v_rel, normal) * normal
        f_n = wp.max(f_normal, 0.0)
        k_t = 4.0 * (g_star / e_star) * k_n
        c_t = float(0.0)
        if wp.static(damping):
            c_t = 2.0 * wp.sqrt(5.0 / 6.0) * beta * wp.sqrt(k_t * m_star)
        # the spring's force, advanced incrementally (dF = -k_t v_t dt at the current stiffness: a
        # stiffness that changes with the load then does no work on a stored elongation)
        f_s = turn_into_plane(spring, normal) - (k_t * dt) * v_t
        cap = mu * f_n
        f_t = f_s
        f_len = wp.length(f_s)
        if f_len > cap:  # sliding: the spring truncated to the Coulomb force, no dashpot
            f_s = f_s * (cap / f_len)
            f_t = f_s
        else:  # sticking: spring and dashpot, kept inside the cone
            f_t = f_s - c_t * v_t
            f_len = wp.length(f_t)
            if f_len > cap:
                f_t = f_t * (cap / f_len)
        out.force = f_t
        out.spring = f_s
        # twisting: the moment history's normal part
        twist_cap = mu * f_n * wp.sqrt(patch_r2)
        twist = wp.dot(moment_history, normal) - (k_t * patch_r2 * dt) * wp.dot(w_rel, normal)
        twist_moment = twist
        if wp.abs(twist) > twist_cap:
            twist = wp.sign(twist) * twist_cap
            twist_moment = twist
        else:
            twist_moment = wp.clamp(twist - c_t * patch_r2 * wp.dot(w_rel, normal), -twist_cap, twist_cap)
        out.moment = twist_moment * normal
        out.rolling = twist * normal
        if wp.static(rolling):
            k_r = 2.25 * k_n * mu_r * mu_r * r_star * r_star
            w_r = w_rel - wp.dot(w_rel, normal) * normal
            rolling_old = moment_history - wp.dot(moment_history, normal) * normal
            m_r = rolling_old - (k_r * dt) * w_r
            m_cap = mu_r * r_star * f_n
            m_len = wp.length(m_r)
            moment = m_r
            if m_len > m_cap:  # rolling: the spring truncated to the limit, no dashpot
                m_r = m_r * (m_cap / m_len)
                moment = m_r
            else:  # rocking inside the limit: spring and dashpot, their sum kept within it
                moment = m_r - (2.0 * ROLLING_DAMPING_RATIO * wp.sqrt(k_r * i_star)) * w_r
                moment_len = wp.length(moment)
                if moment_len > m_cap:
                    moment = moment * (m_cap / moment_len)
            out.moment = out.moment + moment
            out.rolling = out.rolling + m_r
        return out

    _PAIR_LAW_CACHE[key] = pair_law
    return pair_law
