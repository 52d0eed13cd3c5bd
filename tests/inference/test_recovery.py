"""The issue's recovery test: observations generated from the shape model itself.

Ten random true states s* (fixed seeds; t* 8-18 m ahead and up to 4 m aside, theta* uniform,
gamma* = a random type's mode + N(0, 0.3)), each observed as ``synthetic_scene`` describes
(visible surface points with 0.5 px stereo depth noise; keypoint heatmaps as the CNN is trained
to output them, on its 224 px crop, pooled to the energy's 56 px; a free-space grid built by the
pipeline's code from a per-pixel stereo cloud of the vehicle and the road with the same noise;
viewpoint and type distributions). The initial particle comes from
:func:`~vehrecon_jax.inference.initialisation.initial_particle`; for every second vehicle its
heading is turned by 180 degrees (an initial guess opposite to the truth, which the +-180 deg
first interval must overcome). All ten vehicles run as one bucketed call at the paper's
settings (n_p = 200, n_it = 10, n_b = 10).

Full variant: the wireframe heatmaps of these scenes are empty, which makes E_W exactly 0 (the
energy's rule for zero heatmaps; checked below), so the Full energy is evaluated without that
term (``EnergyConfig.terms``) to save its cost; the values are identical.

Where the Full energy's minimum lies (grid scan of each term over t* +- 0.5 m in 2.5 cm steps
and theta* +- 5 deg in 1 deg steps, gamma = gamma* fixed; offset of the minimum from t*):

- The earlier version of these scenes (16 px heatmaps with blobs sampled at the heatmap pixel
  centres, sigma 1.5 heatmap px; free space from a noise-free road lattice of 4 points per cell
  plus only the 300 subsampled vehicle points) moved it: E_3D alone 0.00-0.11 m (the 3D term's
  own, unchanged below), E_3D + E_K 0.04-0.21 m (a bilinear interpolant of a sampled blob peaks
  at a heatmap pixel centre, half a 16 px pixel being 0.1-0.2 m here), E_3D + E_P 0.00-0.21 m
  and 4 deg (E_P(s*) 0.08-0.40: cells the box partly covers holding road points but no vehicle
  point, rho = 1), all terms 0.03-0.29 m. In 7 of 10 runs the estimate's energy was below E(s*).
- These scenes: E_3D + E_K 0.00-0.08 m, E_3D + E_P 0.00-0.09 m (E_P(s*) <= 0.008 except seed 3,
  0.11), all terms 0.00-0.08 m and 0 deg in every scene.

Measured (seeds 0-9, key 0; on the template-learned default shape model):

- Full, the paper's sampler alone: t error 0.07 0.14 0.42 0.15 0.12 0.40 0.04 0.19 0.27 0.33 m
  (6/10 within 0.25 m), theta error 0.2 1.9 0.7 1.9 6.8 2.1 1.6 2.5 4.3 2.5 deg (9/10 within
  5 deg; all five flipped initialisations recovered). The issue's target (9/10 within 0.25 m)
  is not met by sampling alone, and no longer because of the energy: in all ten scenes the
  estimate's energy is *above* E(s*) (by 0.25-1.17), almost all of it in E_K (0.53-0.92 above
  its value at s*, while the shape prior is 0.0-0.6 below): the faithful keypoint maps make
  E_K a set of narrow wells (blob sigma about 0.1 m on the car), which 2,200 uniform samples
  over 3 + n_s dimensions, with final intervals of +-0.29 m and +-35 deg, do not hit.
- Full with the optional gradient refinement of the final seeds (``SMCConfig.refine``, Adam, 50
  steps; the same sampler first): t error 0.07 0.05 0.12 0.03 0.06 0.19 0.06 0.05 0.15 0.09 m
  (10/10 within 0.25 m), theta error 0.7 0.3 1.5 0.1 1.4 0.1 0.7 0.1 0.1 0.1 deg (10/10 within
  5 deg): the issue's criterion holds for the Full energy once the sampler's result is refined.
- Base (E_3D + mean-shape prior; its inputs are unchanged): t error 0.40 0.15 0.33 0.29 0.50
  0.17 0.35 0.36 0.57 0.16 m (9/10 within 0.5 m); its heading is ambiguous front/back (no
  appearance terms), as expected.
- Full with the long schedule (``config.LONG_SCHEDULE``: n_p = 100, n_it = 20, so 2,100
  evaluations instead of the paper's 2,200, no refinement): t error 0.11 0.03 0.06 0.07 0.12
  0.05 0.03 0.05 0.13 0.05 m (10/10 within 0.25 m), theta error 0.2 0.0 0.2 0.2 2.8 0.2 0.8 0.1
  1.2 0.2 deg (10/10 within 5 deg). With keys 1 and 2 as well (``experiments/smc_recovery.py
  --key K --smc n_particles=100,n_iterations=20``): 10/10 and 10/10 for every key (largest
  error 0.22 m), where the paper's schedule gets 6, 8 and 4 of 10 within 0.25 m. Narrower final
  intervals (+-0.06 m and +-7 deg after 19 shrinks by 0.85, against +-0.35 m and +-42 deg after
  9) reach the keypoint wells that the paper's last populations straddle. Base with it is not
  uniformly better: 8/10 within 0.5 m with key 0 (one car 1.42 m off: without appearance terms
  its heading is front/back ambiguous, and the faster narrowing commits to one side earlier),
  10/10 with keys 1 and 2 (paper's schedule 9, 8, 8); so the Base test keeps the paper's schedule.
The assertions below hold these figures with a small margin (the refined run and the long
schedule: the issue's criterion).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vehrecon_jax.config import LONG_SCHEDULE, EnergyConfig, SMCConfig
from vehrecon_jax.energy import total as energy_total
from vehrecon_jax.inference.smc import wrap_heading
from vehrecon_jax.shape import asset as shape_asset
from vehrecon_jax.testing import synthetic_scene

pytestmark = pytest.mark.slow

N_SCENES = 10
SMC = SMCConfig(vehicle_buckets=(N_SCENES,), vehicle_batch_size=5)
FULL_TERMS = ("3d", "keypoint", "position", "orientation", "shape")  # full minus E_W (= 0 here)


@pytest.fixture(scope="module")
def problem():
    model = shape_asset.load_shape_model()
    scenes = [synthetic_scene.make_scene(model, seed) for seed in range(N_SCENES)]
    initials = synthetic_scene.alternating_initial_particles(model, scenes)
    return model, scenes, initials


def errors(result, scenes):
    truth_t = np.stack([np.asarray(s.truth.translation) for s in scenes])
    truth_h = np.array([float(s.truth.heading) for s in scenes])
    t_error = np.linalg.norm(np.asarray(result.estimate.translation) - truth_t, axis=1)
    h_error = np.degrees(np.abs(np.asarray(wrap_heading(result.estimate.heading - truth_h))))
    return t_error, h_error


def run(problem, energy_config, smc=SMC):
    model, scenes, initials = problem
    energy_fn = energy_total.make_energy_fn(model, energy_config)
    result = synthetic_scene.infer_scenes(jax.random.key(0), initials, scenes, energy_fn, smc)
    return result, energy_fn


def truth_energies(energy_fn, scenes):
    energy = jax.jit(energy_fn)
    return np.array([float(energy(s.truth, s.observation)) for s in scenes])


def test_initial_headings_include_opposite_guesses(problem):
    _, scenes, initials = problem
    truth = np.array([float(s.truth.heading) for s in scenes])
    guess = np.array([float(p.heading) for p in initials])
    error = np.degrees(np.abs(np.asarray(wrap_heading(jnp.asarray(guess - truth)))))
    assert np.all(error[1::2] > 170) and np.all(error[0::2] < 10), error


def test_full_variant_recovers_pose(problem):
    """The paper's sampler alone (see the module doc for why 6/10, not 9/10, within 0.25 m)."""
    model, scenes, _ = problem
    full = EnergyConfig(variant="full")
    wireframe = energy_total.TERMS["wireframe"]
    for scene in scenes[:2]:  # E_W is exactly 0 on empty wireframe heatmaps
        assert float(wireframe(scene.truth, scene.observation, model, full)) == 0.0
    result, energy_fn = run(problem, EnergyConfig(terms=FULL_TERMS))
    t_error, h_error = errors(result, scenes)
    assert np.sum(t_error < 0.25) >= 6 and t_error.max() < 0.5, t_error
    assert np.sum(h_error < 5.0) >= 9 and h_error.max() < 10.0, h_error
    assert np.all(h_error[1::2] < 10.0), h_error  # the opposite initial guesses
    truth_energy = truth_energies(energy_fn, scenes)
    assert np.all(np.asarray(result.energy) <= truth_energy + 1.4)
    assert np.all(
        np.asarray(result.energy) <= np.asarray(result.trace.population_best_energy[:, 0])
    )


def test_full_variant_with_refinement_meets_the_issue_criterion(problem):
    """The same sampler, then gradient refinement of its n_b final seeds: 9/10 within 0.25 m
    and 5 deg (measured 10/10, the largest errors 0.19 m and 1.5 deg)."""
    _, scenes, _ = problem
    smc = dataclasses.replace(SMC, refine=True)
    result, energy_fn = run(problem, EnergyConfig(terms=FULL_TERMS), smc)
    t_error, h_error = errors(result, scenes)
    assert np.sum((t_error < 0.25) & (h_error < 5.0)) >= 9, (t_error, h_error)
    assert t_error.max() < 0.3 and h_error.max() < 5.0, (t_error, h_error)
    assert np.all(np.asarray(result.energy) <= np.asarray(result.sampled_energy) + 1e-6)
    assert np.all(np.asarray(result.energy) <= truth_energies(energy_fn, scenes) + 0.6)


def test_full_variant_with_the_long_schedule_meets_the_issue_criterion(problem):
    """The paper's sampler with its evaluation budget spent on 20 iterations of 100 particles
    (``LONG_SCHEDULE``, 2,100 evaluations instead of 2,200), no refinement: 9/10 within 0.25 m
    and 5 deg (measured 10/10, the largest errors 0.13 m and 2.8 deg)."""
    _, scenes, _ = problem
    smc = dataclasses.replace(SMC, **LONG_SCHEDULE)
    result, energy_fn = run(problem, EnergyConfig(terms=FULL_TERMS), smc)
    t_error, h_error = errors(result, scenes)
    assert np.sum((t_error < 0.25) & (h_error < 5.0)) >= 9, (t_error, h_error)
    assert t_error.max() < 0.3 and h_error.max() < 5.0, (t_error, h_error)
    assert np.all(h_error[1::2] < 5.0), h_error  # the opposite initial guesses
    assert np.all(np.asarray(result.energy) <= truth_energies(energy_fn, scenes) + 0.6)


def test_base_variant_recovers_position(problem):
    _, scenes, _ = problem
    result, _ = run(problem, EnergyConfig(variant="base"))
    t_error, _ = errors(result, scenes)
    assert np.sum(t_error < 0.5) >= 9 and t_error.max() < 0.7, t_error
