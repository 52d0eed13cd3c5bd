"""Energy terms of the paper's posterior (negative logs, lower is better) and their sum.

Every term has the signature ``term(state, obs, model, cfg) -> scalar``: pure, jittable with
``cfg`` (an :class:`~vehrecon_jax.config.EnergyConfig`) static, float32, finite with finite
gradients for every finite state. ``vmap`` a term over particles; :mod:`.total` combines them.

==================  ===========================================================================
``observation``     the ``Observation`` pytree (one field per input) and its builder
``point_to_mesh``   E_3D, Huber distance of the stereo points to the model mesh (Eq. E3D)
``keypoint``        E_K, heatmaps sampled at the projected visible keypoints
``wireframe``       E_W, Bhattacharyya coefficient of blurred projected edges and heatmaps
``freespace``       E_P, exact overlap of the model's ground box with free-space cells (Eq. Efree)
``viewpoint``       E_O, CNN viewpoint distribution and most likely viewpoint
``shape_prior``     E_S (Eq. ShapePrior) and the mean-shape E_S0 (Eq. ShapePriorUninformed)
``total``           weighted sum, the ablation variants, ``make_energy_fn`` for the sampler
``visibility``      self-occlusion look-up; ``heatmap``: image <-> heatmap coordinates, sampling
==================  ===========================================================================
"""
