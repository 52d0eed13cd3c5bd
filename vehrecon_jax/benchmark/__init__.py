"""Throughput benchmarks of the energies and the sampler (``vehrecon bench``, issue 11).

``workload`` builds the standard inputs, ``timing`` measures (warm-up, medians, compile time,
memory), ``baselines`` holds the peers the speed-ups are ratios against, ``limits`` the analytic
FLOP counts and the measured matmul throughput, ``suite`` runs everything into one JSON-ready
dict, ``report`` turns that dict into the table of ``docs/benchmarks.md`` and the plots.
"""
