"""``vehrecon bench``: particles/s of the energies and seconds per vehicle of the sampler.

Runs :func:`vehrecon_jax.benchmark.suite.run_benchmark` on the standard workload of issue 11 and
writes the JSON (``--json``), optionally the Markdown section of ``docs/benchmarks.md``
(``--markdown``) and the plots (``--plots``). ``--quick`` keeps the workload but uses fewer
repeats and shorter sweeps (for development; its figures are noisier). Outputs are written
atomically.
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES, output_file
from vehrecon_jax.errors import InputError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "bench",
        help=SUMMARIES["bench"],
        description="Throughput of every energy term and variant, the whole SMC per variant, "
        "baselines (NumPy reference, trimesh, plain JAX), FLOP rate vs a measured matmul, and "
        "scaling in points, faces and vehicles, on the standard workload (P = 2000, the learned "
        "shape model, 200 particles).",
    )
    parser.add_argument(
        "--json", type=output_file(".json"), help="write the results to this JSON file"
    )
    parser.add_argument(
        "--markdown",
        type=output_file(".md"),
        help="update the generated section of this Markdown file",
    )
    parser.add_argument("--plots", type=Path, help="write the PNG plots into this folder")
    parser.add_argument(
        "--quick", action="store_true", help="fewer repeats and shorter sweeps (development)"
    )
    parser.add_argument("--no-smc", action="store_true", help="skip the sampler runs")
    parser.add_argument("--no-scaling", action="store_true", help="skip the scaling sweeps")
    parser.add_argument(
        "--no-frame-stages",
        action="store_true",
        help="skip timing scene layout and detection on rendered frames",
    )
    parser.set_defaults(run=run)


def _check_writable(path: Path | None, what: str, is_dir: bool = False) -> None:
    if path is None:
        return
    parent = path if is_dir else path.parent
    if parent.exists() and not parent.is_dir():
        raise InputError(parent, f"{what}: not a directory")
    if is_dir and path.exists() and not path.is_dir():
        raise InputError(path, f"{what}: exists and is not a directory")


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax import compile_cache

    # the benchmark times compilation: no persistent cache unless --compile-cache names one
    compile_cache.enable(getattr(args, "compile_cache", None) or "off")
    from vehrecon_jax.benchmark import report
    from vehrecon_jax.benchmark.suite import BenchSettings, as_json_ready, run_benchmark
    from vehrecon_jax.data.atomic import atomic_write_text

    _check_writable(args.json, "--json")
    _check_writable(args.markdown, "--markdown")
    _check_writable(args.plots, "--plots", is_dir=True)
    if args.markdown is not None and args.markdown.exists() and not args.markdown.is_file():
        raise InputError(args.markdown, "--markdown: not a file")
    settings = BenchSettings.quick() if args.quick else BenchSettings()
    command = _command_line(args)
    results = as_json_ready(
        run_benchmark(
            settings,
            command=command,
            smc=not args.no_smc,
            scaling=not args.no_scaling,
            frame_stages=not args.no_frame_stages,
        )
    )
    if args.plots is not None:
        args.plots.mkdir(parents=True, exist_ok=True)
        results["plots"] = [str(p) for p in report.write_plots(results, args.plots)]
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.json, json.dumps(results, indent=1, allow_nan=False) + "\n")
    if args.markdown is not None:
        plots_dir = None
        if args.plots is not None:
            try:
                plots_dir = str(args.plots.resolve().relative_to(args.markdown.resolve().parent))
            except ValueError:
                plots_dir = str(args.plots.resolve())
        report.update_markdown(args.markdown, report.render_section(results, plots_dir))
    for entry in results["targets"].values():
        print(
            f"{entry['description']}: {entry['measured']} "
            f"({'>=' if entry['kind'] == 'min' else '<='} {entry['required']}; "
            f"{'met' if entry['met'] else 'NOT met'})"
        )
    return 0


def _command_line(args: argparse.Namespace) -> str:
    parts = ["vehrecon", "bench"]
    for flag in ("json", "markdown", "plots"):
        value = getattr(args, flag)
        if value is not None:
            parts += [f"--{flag}", shlex.quote(str(value))]
    for flag in ("quick", "no_smc", "no_scaling"):
        if getattr(args, flag):
            parts.append("--" + flag.replace("_", "-"))
    return " ".join(parts)
