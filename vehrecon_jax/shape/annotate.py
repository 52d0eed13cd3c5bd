"""Automatic keypoint annotation of CAD meshes by registering the template (replaces the paper's
manual labelling of 144 keypoints on its CAD models).

For a CAD mesh in V with a type label:

1. **Outer surface**: the faces a ray from outside hits (:mod:`outer_surface`); ``N_CAD_POINTS``
   area-uniform samples on them are the target point set ``C``.
2. **Initialisation**: the type's template (:func:`templates.template_keypoints`) with the
   length and height of ``C``'s extent and a robust width (99th percentile of ``|y|``, so that
   mirrors do not widen the body).
3. **Registration** (JAX + optax Adam, one jit each for all meshes), in two stages. The data
   term of both is a robust, mostly point-to-plane chamfer energy

       D(X) = mean_{s in S(X)} rho(d(s, C)) + mean_{c in C} rho(d(c, S(X)))

   with ``S(X)`` fixed-barycentric samples on the template faces (bottom faces excluded from the
   first term: the ground hides them), correspondences by nearest neighbour, ``d^2 = (r.n)^2 +
   TANGENTIAL |r_t|^2`` for the residual vector ``r`` and the normal ``n`` at the target of the
   correspondence (no floor from the sampling density), ``rho(d) = sqrt(d^2 + eps^2)`` (robust to
   mirrors/antennas the template lacks).

   a. **Profile stage** (``PROFILE_STEPS``): the type template's parameters (length, width,
      height, ordered station positions, belt/top heights, clearance, bumper line, greenhouse
      width; :func:`templates.body_keypoints_jax`) minimise ``D`` plus a Gaussian prior on the
      profile fractions around the type's values (std ``PROFILE_SIGMA``). This moves stations --
      windscreen, roof end, deck -- along the body, which a free-form fit does not: on three
      synthetic targets (sedans with station positions jittered by 4% of the length) it cut
      the appearance-keypoint error from 15/11/18 cm to 3/7/14 cm, where the free-form stage
      alone left it unchanged (the prior std 0.05 instead of 0.02 gave 3/9/19 cm and, on 23 of
      the CAD models, a 24% larger leave-one-out ASM error).
   b. **Free-form stage** (``DEFAULT_STEPS``): free keypoints ``P``, exactly left/right symmetric
      by ``X = (P + mirror(P)) / 2``, minimise
      ``D(X) + w_smooth * mean_{(i,j) in mesh edges} |(X_i - X0_i) - (X_j - X0_j)|^2 / l0^2``,
      a membrane on the displacement from the profile-stage result ``X0`` (``l0`` = 0.1 m).

   Limitation: surface distances barely constrain a keypoint sliding along a smooth stretch of
   body, so keypoints far from their template place (tens of cm) are not recovered.
4. **Wheel hubs** (in no face, so unconstrained by the surface): x from the CAD's ground-contact
   vertices (front and back clusters), hub height = tyre radius from tyre chords near the
   ground (:func:`wheel_radius`), y at the outer surface at the hub (95th percentile of ``|y|``
   nearby).
5. **Residual**: the symmetric mean distance between the registered template surface and the
   CAD's outer surface: ``(mean_{c} d(c, T) + mean_{t} d(t, C_outer)) / 2`` with ``c`` fresh
   outer-surface samples of the CAD, ``t`` outer-surface samples of the registered template
   ``T``, exact point-to-triangle distances (trimesh).
"""

from __future__ import annotations

import dataclasses
import io
import logging
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import trimesh

from vehrecon_jax.data.atomic import atomic_write_bytes
from vehrecon_jax.shape import outer_surface, templates
from vehrecon_jax.shape import topology as topo

LOG = logging.getLogger(__name__)

DEFAULT_STEPS = 150
PROFILE_STEPS = 150
PROFILE_LEARNING_RATE = 0.03
PROFILE_SIGMA = 0.02  # prior std of the profile fractions (0.02 x length ~ 9 cm)
W_PROFILE_PRIOR = 0.001
N_CAD_POINTS = 1200
N_RESIDUAL_POINTS = 2000
LEARNING_RATE = 0.025
W_SMOOTH = 0.3
ROBUST_EPS = 0.01  # m
TANGENTIAL = 0.05  # weight of the tangential part of a correspondence's distance
MEMBRANE_SCALE = 0.1  # m
#: Barycentric sample coordinates per template face (centroid and three inner points).
BARYCENTRIC = np.array(
    [[1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]]
)
N_BODY = topo.N_STATIONS * topo.RING_SIZE


@dataclasses.dataclass(frozen=True)
class Annotation:
    model_id: str
    type_name: str
    keypoints: np.ndarray  # (K, 3) in V
    residual_m: float
    residual_cad_to_template_m: float
    residual_template_to_cad_m: float
    seconds: float


def _mesh_edges() -> np.ndarray:
    e = np.concatenate([topo.FACES[:, [0, 1]], topo.FACES[:, [1, 2]], topo.FACES[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


MESH_EDGES = _mesh_edges()


def initial_keypoints(points: np.ndarray, type_name: str) -> np.ndarray:
    """Type template scaled to the extent of the outer-surface points ``points`` (N, 3)."""
    length = float(np.ptp(points[:, 0]))
    width = float(2 * np.percentile(np.abs(points[:, 1]), 99))
    height = float(points[:, 2].max())
    profile = type_name if type_name in templates.PROFILES else "sedan"
    return templates.template_keypoints(length, width, height, profile)


def _robust(sq):
    return jnp.sqrt(sq + ROBUST_EPS**2)


def _plane_distance_sq(diff, normals):
    """Mostly point-to-plane squared distance: ``(d.n)^2 + TANGENTIAL * |d - (d.n) n|^2``."""
    along = jnp.sum(diff * normals, axis=-1)
    return along**2 + TANGENTIAL * (jnp.sum(diff**2, axis=-1) - along**2)


def _data_energy(x, cad, cad_normals, sample_mask):
    """The two robust point-to-plane chamfer terms between template ``x`` and CAD points."""
    tri = x[topo.FACES]  # (F, 3, 3)
    samples = jnp.einsum("sk,fkd->fsd", jnp.asarray(BARYCENTRIC), tri).reshape(-1, 3)
    normals = jnp.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals = normals / jnp.sqrt(jnp.sum(normals**2, axis=-1, keepdims=True) + 1e-12)
    normals = jnp.repeat(normals, len(BARYCENTRIC), axis=0)
    # Correspondences: nearest neighbours by |s - c|^2 = |s|^2 + |c|^2 - 2 s.c (one GEMM);
    # the distances themselves are point-to-plane (no floor from the sampling density).
    sq = jnp.sum(samples**2, axis=1)[:, None] + jnp.sum(cad**2, axis=1)[None, :]
    sq = sq - 2.0 * samples @ cad.T  # (S, C)
    nearest_cad = jax.lax.stop_gradient(jnp.argmin(sq, axis=1))
    nearest_sample = jax.lax.stop_gradient(jnp.argmin(sq, axis=0))
    d_to_cad = _plane_distance_sq(samples - cad[nearest_cad], cad_normals[nearest_cad])
    d_to_template = _plane_distance_sq(cad - samples[nearest_sample], normals[nearest_sample])
    to_cad = jnp.sum(_robust(d_to_cad) * sample_mask) / jnp.sum(sample_mask)
    return to_cad + jnp.mean(_robust(d_to_template))


def _symmetric(params):
    return 0.5 * (params + params[topo.MIRROR] * jnp.array([1.0, -1.0, 1.0]))


def _energy(params, x0, cad, cad_normals, sample_mask, w_smooth):
    x = _symmetric(params)
    disp = x - x0
    diff = disp[MESH_EDGES[:, 0]] - disp[MESH_EDGES[:, 1]]
    membrane = jnp.mean(jnp.sum(diff**2, axis=-1)) / MEMBRANE_SCALE**2
    return _data_energy(x, cad, cad_normals, sample_mask) + w_smooth * membrane


def profile_parameters(profile: templates.SideProfile, dims) -> dict:
    """Stage-1 parameters of a side profile and (length, width, height): the station positions
    as softplus gaps (so that they stay ordered), heights and widths as plain fractions."""
    gaps = np.diff(np.asarray(profile.x, dtype=np.float64))
    return {
        "dims": jnp.asarray(dims, jnp.float32),
        "gaps": jnp.asarray(np.log(np.expm1(np.maximum(gaps, 1e-4))), jnp.float32),
        "belt": jnp.asarray(profile.belt, jnp.float32),
        "top": jnp.asarray(profile.top, jnp.float32),
        "clearance": jnp.float32(profile.clearance),
        "low": jnp.float32(profile.low),
        "greenhouse": jnp.float32(profile.greenhouse),
        "crown": jnp.float32(profile.crown),
    }


def parametric_body(params) -> jnp.ndarray:
    """Body keypoints (120, 3) of stage-1 parameters."""
    gaps = jax.nn.softplus(params["gaps"])
    x = jnp.concatenate([jnp.zeros(1), jnp.cumsum(gaps)]) / jnp.sum(gaps)
    length, width, height = params["dims"]
    return templates.body_keypoints_jax(
        length,
        width,
        height,
        x,
        params["belt"],
        params["top"],
        params["clearance"],
        params["low"],
        params["greenhouse"],
        jax.lax.stop_gradient(params["crown"]),
    )


@jax.jit(static_argnames=("steps",))
def fit_profile(params0, wheels, cad, cad_normals, sample_mask, steps: int = PROFILE_STEPS):
    """Stage 1: the type template's few profile parameters fitted to the CAD points (moves the
    stations -- windscreen, roof end, deck -- along the body, which a surface-only free-form
    fit cannot). Returns (K, 3) keypoints (``wheels`` (4, 3) carried unchanged)."""
    opt = optax.adam(optax.cosine_decay_schedule(PROFILE_LEARNING_RATE, steps, alpha=0.1))

    body0 = parametric_body(params0)

    def energy(params):
        body = parametric_body(params)
        x = jnp.concatenate([body, wheels])
        # Prior: the type's profile, PROFILE_SIGMA per fraction (the data barely constrain a
        # station sliding along a smooth stretch of body; the prior keeps it where it was).
        prior = sum(
            jnp.sum(((params[k] - params0[k]) / PROFILE_SIGMA) ** 2)
            for k in ("belt", "top", "low", "greenhouse")
        )
        station_shift = (body - body0)[:: topo.RING_SIZE, 0] / params0["dims"][0]
        prior += jnp.sum((station_shift / PROFILE_SIGMA) ** 2)
        return _data_energy(x, cad, cad_normals, sample_mask) + W_PROFILE_PRIOR * prior / 40.0

    grad_fn = jax.value_and_grad(energy)

    def step(carry, _):
        params, state = carry
        value, grad = grad_fn(params)
        updates, state = opt.update(grad, state, params)
        return (optax.apply_updates(params, updates), state), value

    (params, _), _ = jax.lax.scan(step, (params0, opt.init(params0)), None, length=steps)
    return jnp.concatenate([parametric_body(params), wheels])


@jax.jit(static_argnames=("steps",))
def register_points(
    x0, cad, cad_normals, sample_mask, steps: int = DEFAULT_STEPS, w_smooth=W_SMOOTH
):
    """Registered (K, 3) keypoints (see module docstring, step 3) and the final energy."""
    schedule = optax.cosine_decay_schedule(LEARNING_RATE, steps, alpha=0.1)
    opt = optax.adam(schedule)
    grad_fn = jax.value_and_grad(_energy)

    def step(carry, _):
        params, state = carry
        value, grad = grad_fn(params, x0, cad, cad_normals, sample_mask, w_smooth)
        updates, state = opt.update(grad, state, params)
        return (optax.apply_updates(params, updates), state), value

    (params, _), values = jax.lax.scan(step, (x0, opt.init(x0)), None, length=steps)
    return _symmetric(params), values[-1]


def _bottom_face_mask(keypoints: np.ndarray) -> np.ndarray:
    """(S,) 1 for template samples on faces that do not face the ground, else 0."""
    normals = topo.face_normals(keypoints)
    keep = (normals[:, 2] > -0.5).astype(np.float32)
    return np.repeat(keep, len(BARYCENTRIC))


def wheel_radius(points: np.ndarray, x_centre: float, half_width: float) -> float | None:
    """Tyre radius from chords of the tyre near the ground: at height h the tyre's x-extent is
    ``2c`` with ``c^2 = 2 r h - h^2``, so ``r = (c^2 + h^2) / 2h``; median over h = 6, 10, 14 cm.
    ``points`` are CAD vertices and surface samples; None when the tyre is not found."""
    radii = []
    for h in (0.06, 0.10, 0.14):
        sl = points[
            (np.abs(points[:, 2] - h) < 0.01)
            & (np.abs(points[:, 0] - x_centre) < 0.5)
            & (np.abs(points[:, 1]) > 0.3 * half_width)
        ]
        if len(sl) >= 4:
            c = 0.5 * float(np.ptp(sl[:, 0]))
            radii.append((c**2 + h**2) / (2 * h))
    if not radii:
        return None
    return float(np.clip(np.median(radii), 0.22, 0.55))


def place_wheels(
    keypoints: np.ndarray, mesh: trimesh.Trimesh, outer_points: np.ndarray, type_name: str
) -> np.ndarray:
    """Wheel hub keypoints from the CAD's ground contact and outer surface (step 4)."""
    kp = keypoints.copy()
    v = np.asarray(mesh.vertices)
    dense = np.concatenate([v, outer_points])
    half_width = float(np.percentile(np.abs(outer_points[:, 1]), 99))
    ground = v[v[:, 2] < 0.04]
    template_front = kp[topo.keypoint_index("wheel.front.left"), 0]
    template_back = kp[topo.keypoint_index("wheel.back.left"), 0]
    middle = 0.5 * (template_front + template_back)
    for axle, template_x, sel in (
        ("front", template_front, ground[:, 0] > middle),
        ("back", template_back, ground[:, 0] <= middle),
    ):
        x = float(np.median(ground[sel, 0])) if sel.sum() >= 3 else float(template_x)
        if abs(x - template_x) > 0.5:  # no credible contact cluster: keep the template's
            x = float(template_x)
        radius = wheel_radius(dense, x, half_width)
        if radius is None:
            radius = float(kp[topo.keypoint_index(f"wheel.{axle}.left"), 2])
        near = outer_points[
            (np.abs(outer_points[:, 0] - x) < 0.15) & (np.abs(outer_points[:, 2] - radius) < 0.15)
        ]
        if len(near) >= 5:
            y = float(np.percentile(np.abs(near[:, 1]), 95))
        else:
            y = float(kp[topo.keypoint_index(f"wheel.{axle}.left"), 1])
        kp[topo.keypoint_index(f"wheel.{axle}.left")] = (x, y, radius)
        kp[topo.keypoint_index(f"wheel.{axle}.right")] = (x, -y, radius)
    return kp


def template_mesh(keypoints: np.ndarray) -> trimesh.Trimesh:
    """The template surface of a keypoint set (all K vertices kept; wheel hubs unreferenced)."""
    return trimesh.Trimesh(np.asarray(keypoints, np.float64), topo.FACES, process=False)


def surface_residual(
    keypoints: np.ndarray, mesh: trimesh.Trimesh, cad_outer_mask: np.ndarray, seed: int = 1
) -> tuple[float, float]:
    """(mean CAD-outer -> template, mean template-outer -> CAD-outer) distances in m."""
    tmesh = template_mesh(keypoints)
    cad_points = outer_surface.sample_outer(mesh, N_RESIDUAL_POINTS, seed=seed, mask=cad_outer_mask)
    _, d1, _ = trimesh.proximity.closest_point(tmesh, cad_points)
    t_mask = outer_surface.outer_faces(tmesh)
    t_points = outer_surface.sample_outer(tmesh, N_RESIDUAL_POINTS, seed=seed, mask=t_mask)
    cad_outer = outer_surface.outer_submesh(mesh, cad_outer_mask)
    _, d2, _ = trimesh.proximity.closest_point(cad_outer, t_points)
    return float(np.mean(d1)), float(np.mean(d2))


def annotate_mesh(
    mesh: trimesh.Trimesh,
    type_name: str,
    model_id: str = "",
    steps: int | None = None,
    seed: int = 0,
) -> Annotation:
    """Keypoints of one CAD mesh (in V) by template registration, with its residual.

    ``steps`` (default: ``PROFILE_STEPS`` and ``DEFAULT_STEPS``) sets both stages' step counts.
    """
    start = time.perf_counter()
    mask = outer_surface.outer_faces(mesh)
    cad_points, cad_faces = outer_surface.sample_outer(
        mesh, N_CAD_POINTS, seed=seed, mask=mask, return_faces=True
    )
    x_init = initial_keypoints(cad_points, type_name)
    cad_points_j = jnp.asarray(cad_points, jnp.float32)
    cad_normals_j = jnp.asarray(np.asarray(mesh.face_normals)[cad_faces], jnp.float32)
    sample_mask = jnp.asarray(_bottom_face_mask(x_init))
    profile = templates.PROFILES.get(type_name, templates.PROFILES["sedan"])
    dims = templates.keypoint_dimensions(x_init)
    x0 = fit_profile(
        profile_parameters(profile, dims),
        jnp.asarray(x_init[N_BODY:], jnp.float32),
        cad_points_j,
        cad_normals_j,
        sample_mask,
        steps=steps or PROFILE_STEPS,
    )
    x, _ = register_points(
        x0, cad_points_j, cad_normals_j, sample_mask, steps=steps or DEFAULT_STEPS
    )
    keypoints = place_wheels(np.asarray(x, np.float64), mesh, cad_points, type_name)
    d1, d2 = surface_residual(keypoints, mesh, mask, seed=seed + 1)
    return Annotation(
        model_id=model_id,
        type_name=type_name,
        keypoints=keypoints,
        residual_m=0.5 * (d1 + d2),
        residual_cad_to_template_m=d1,
        residual_template_to_cad_m=d2,
        seconds=time.perf_counter() - start,
    )


def write_registration(path: Path, keypoints: np.ndarray) -> None:
    """The registered template mesh as PLY (frame V, metres), written atomically."""
    data = template_mesh(keypoints).export(file_type="ply")
    atomic_write_bytes(path, data if isinstance(data, bytes) else io.BytesIO(data).getvalue())


def annotate_models(entries, steps: int | None = None, registrations_dir: Path | None = None):
    """:func:`annotate_mesh` for every :class:`~vehrecon_jax.shape.cad.CadEntry`."""
    from vehrecon_jax.shape import cad

    if registrations_dir is not None:
        Path(registrations_dir).mkdir(parents=True, exist_ok=True)
    out = []
    for i, entry in enumerate(entries):
        mesh = cad.load_cad_mesh(entry)
        ann = annotate_mesh(mesh, entry.type_name, entry.model_id, steps=steps)
        LOG.info(
            "%d/%d %s (%s): residual %.3f m, %.1f s",
            i + 1,
            len(entries),
            entry.model_id,
            entry.type_name,
            ann.residual_m,
            ann.seconds,
        )
        if registrations_dir is not None:
            name = entry.model_id.replace("/", "__") + ".ply"
            write_registration(Path(registrations_dir) / name, ann.keypoints)
        out.append(ann)
    return out
