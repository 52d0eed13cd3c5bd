"""What the tests, the benchmarks and the experiments share, kept inside the package so that none
of them reaches into ``tests/``: the plain NumPy float64 references of the energy terms
(:mod:`~vehrecon_jax.testing.reference`, the correctness oracle and the benchmark's loop
baseline), small synthetic shape models (:mod:`~vehrecon_jax.testing.models`) and the synthetic
one-vehicle scene of the sampler tests (:mod:`~vehrecon_jax.testing.synthetic_scene`).
Nothing in the library proper imports this package.
"""
