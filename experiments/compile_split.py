"""Where the first call of the sampler goes (issue 21): tracing, lowering and XLA's compile.

    XLA_FLAGS=--xla_cpu_prefer_vector_width=512 python experiments/compile_split.py \
        [--variants full,full_refine]

One vehicle of the benchmark's standard workload (``vehrecon bench``) through
``infer_vehicles``, per variant: the first call (compilation included) and the second, and
JAX's own compile events of the first (``jax.monitoring`` duration events, summed by name:
``jaxpr_trace_duration``, ``jaxpr_to_mlir_module_duration``, ``backend_compile_duration``).
The persistent compilation cache is switched off, so every variant compiles afresh; the
variants share no executable, so their order does not matter. Figures: docs/benchmarks.md,
"Where a new bucket's compilation goes".
"""

from __future__ import annotations

import argparse
import collections
import json
import time

import jax
from jax import monitoring


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", default="full,full_refine")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    jax.config.update("jax_compilation_cache_dir", None)  # every call compiles afresh

    from vehrecon_jax.benchmark import suite
    from vehrecon_jax.config import smc_for_variant
    from vehrecon_jax.shape import load_shape_model

    durations: dict[str, float] = collections.defaultdict(float)

    def listen(event: str, seconds: float, **_) -> None:
        durations[event] += seconds

    monitoring.register_event_duration_secs_listener(listen)
    settings = suite.BenchSettings()
    model = load_shape_model()
    workload = suite._standard(model, settings)
    energy_fns = suite.EnergyFns(model)
    vehicle = suite._vehicle(workload, settings.seed)
    key = jax.random.PRNGKey(settings.seed + 7)
    report = {}
    for name in args.variants.split(","):
        smc = smc_for_variant(settings.smc, name)
        calls = []
        for call in range(2):
            if call == 0:
                durations.clear()
            started = time.perf_counter()
            out = suite._infer([vehicle], energy_fns(name), smc, key)
            jax.block_until_ready(out.energy)
            calls.append(time.perf_counter() - started)
            if call == 0:
                events = {k.rsplit("/", 1)[-1]: v for k, v in durations.items()}
        report[name] = {"first_call_s": calls[0], "second_call_s": calls[1], "events_s": events}
        print(f"{name}: first call {calls[0]:.1f} s, second {calls[1]:.2f} s")
        for event, seconds in sorted(events.items(), key=lambda kv: -kv[1])[:6]:
            print(f"  {seconds:7.2f} s  {event}")
    if args.json:
        from vehrecon_jax.data.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    main()
