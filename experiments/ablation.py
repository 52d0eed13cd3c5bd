"""The paper's ablation: every energy variant on one KITTI-layout root, evaluated, as tables and
figures (paper, "Test setup" and "Evaluation").

For each variant of ``experiments/configs/<variant>.toml`` (Base, Base+S, Base+S+P+O, Base+K+W,
Full, Full+refine) this script writes the config actually used (the variant's file plus the
``--config`` overrides, e.g. a smaller sampler, and ``--detector``/``--asm``/``--cnn-weights``)
to ``OUT/configs/<variant>.toml``, runs ``vehrecon reconstruct`` with it into
``OUT/runs/<variant>/`` and evaluates that folder against the root with
:func:`vehrecon_jax.eval.kitti_results.evaluate_folder` (Velodyne RMSE where the root has
``velodyne/``). Then it writes, each file headed by the command that made it:

- ``pose.md/.csv``: Tab. "PoseResults" (t25/t50/t75, theta5/10/22.5, t75+theta5, medians and
  MADs, recall, devkit AP/AOS/OS) per difficulty and variant;
- ``shape.md/.csv``: Tabs. "EvalShapeKITTI"/"EvalShapeIcsens" (box dimension errors, Velodyne
  RMSE median/mean, keypoint RMSE) with the type accuracy of Tab. "CategoryClassResults";
- ``lateral_longitudinal.md/.csv``: Tab. "EvalLongLat";
- ``distance.md/.csv``: Tab. "ResultsDistance";
- ``variants.md/.csv``: per variant the energy terms it names and the terms that were actually
  active (read back from the runs' JSON: without CNN weights the pipeline drops the CNN terms
  keypoint, wireframe and orientation from every variant, see
  :func:`vehrecon_jax.pipeline.energy_config_for`), frames, vehicles, detector, CNN weights;
- ``velodyne_rmse_vs_distance.png``: Fig. "VeloEval", mean Velodyne RMSE per distance bin and
  variant, one panel per difficulty;
- ``type_scores.png``: Figs. "CategoryBranchHist" and "Top1Top2Prop", histograms of the #1 type
  score and of the ratio #2/#1 over the matched vehicles, per difficulty;
- ``results.md`` (all of it), ``evaluation/<variant>.json`` (every metric) and
  ``manifest.json`` (every file and the command that made it).

A variant whose effective config (:func:`effective_config`: the active energy terms after the
pipeline drops the CNN terms, ``refine`` and every other setting) equals an earlier variant's is
not reconstructed again: it is reported with that variant's results, titled e.g.
``Base+K+W (= Base)`` in the tables, with ``identical_to`` in the manifest and the ``run`` column
of ``variants.md`` saying so (``--rerun-identical`` reconstructs it anyway). Without CNN weights
Base+K+W is then Base's run and Full is Base+S+P+O's.

Example: the smoke run of ``experiments/README.md`` (3 rendered frames, a tiny sampler)::

    python experiments/ablation.py --root /tmp/abl_root --out /tmp/abl_out \\
        --detector labels --config /tmp/tiny_smc.toml --pose-types car,van,truck

See ``experiments/README.md`` for the real benchmark (held-out CAD meshes).
"""

from __future__ import annotations

# ruff: noqa: E402 (NumPy and the package load after BLAS is pinned)
import argparse
import csv
import dataclasses
import io
import json
import shlex
import sys
import time
import tomllib
from pathlib import Path

# The reconstructions run in this process (cli.main), so BLAS is pinned here, before NumPy
# loads, as the `vehrecon` command pins it: a serial ablation then sums as a --workers one does.
from vehrecon_jax import cli  # imports nothing of NumPy

cli.pin_blas_threads()

import numpy as np

from vehrecon_jax.config import VARIANTS, dumps_toml, energy_weights_overrides, load_config
from vehrecon_jax.data.atomic import atomic_write_bytes, atomic_write_text
from vehrecon_jax.energy.total import active_terms
from vehrecon_jax.errors import InputError
from vehrecon_jax.eval.difficulty import DIFFICULTIES
from vehrecon_jax.eval.kitti_results import evaluate_folder, resolve_label_root
from vehrecon_jax.eval.pose import DISTANCE_BINS_M
from vehrecon_jax.eval.tables import POSE_COLUMNS, distance_table
from vehrecon_jax.figure_text import without_machine_paths
from vehrecon_jax.pipeline import energy_config_for
from vehrecon_jax.runs import EXIT_FRAMES_FAILED

CONFIGS = Path(__file__).resolve().parent / "configs"

#: Paper-style names of the variants (Tab. "PoseResults").
VARIANT_TITLES = {
    "base": "Base",
    "base_s": "Base+S",
    "base_s_p_o": "Base+S+P+O",
    "base_k_w": "Base+K+W",
    "full": "Full",
    "full_refine": "Full+refine",
}

SHAPE_COLUMNS = (
    ("n", "n", 0),
    ("dim_length_m", "Δl [m]", 2),
    ("dim_width_m", "Δw [m]", 2),
    ("dim_height_m", "Δh [m]", 2),
    ("velodyne_rmse_median_m", "Velodyne RMSE median [m]", 3),
    ("velodyne_rmse_mean_m", "Velodyne RMSE mean [m]", 3),
    ("velodyne_n", "Velodyne n", 0),
    ("keypoint_rmse_m", "ε_rms^K [m]", 3),
    ("keypoint_n", "keypoint n", 0),
    ("type_top1", "type top-1 %", 1),
    ("type_top2", "top-2 %", 1),
    ("type_top3", "top-3 %", 1),
    ("type_n", "type n", 0),
)
LATLON_COLUMNS = (
    ("n", "n", 0),
    ("t25_lat", "t25 lateral %", 1),
    ("t50_lat", "t50 lateral %", 1),
    ("t75_lat", "t75 lateral %", 1),
    ("t25_lon", "t25 longitudinal %", 1),
    ("t50_lon", "t50 longitudinal %", 1),
    ("t75_lon", "t75 longitudinal %", 1),
)
DISTANCE_KEYS = ("n", "median_t_m", "median_theta_deg", "sigma_x_m", "perpendicular_m")


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, required=True, help="KITTI-layout root with labels")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--variants",
        default=",".join(VARIANTS),
        help=f"comma-separated variants (default: all of {', '.join(VARIANTS)})",
    )
    parser.add_argument("--frames", help="comma-separated frame ids (default: all)")
    parser.add_argument("--detector", help="stereo | labels | detection files (default: config's)")
    parser.add_argument(
        "--config",
        type=Path,
        help="TOML overrides applied on top of every variant's config (e.g. a smaller [smc])",
    )
    parser.add_argument(
        "--energy-weights",
        type=Path,
        help="[energy] w_* weights file for every variant run (e.g. the output of `vehrecon "
        "learn-weights`, experiments/configs/learned_weights.toml)",
    )
    parser.add_argument("--asm", help="shape model asset for every variant")
    parser.add_argument("--cnn-weights", help="CNN weights folder for every variant")
    parser.add_argument(
        "--pose-types",
        default="car",
        help="reference types whose pose is evaluated (default car, as KITTI; rendered scenes: "
        "car,van,truck)",
    )
    parser.add_argument("--no-velodyne", action="store_true", help="skip the Velodyne RMSE")
    parser.add_argument("--resume", action="store_true", help="keep frames already reconstructed")
    parser.add_argument(
        "--rerun-identical",
        action="store_true",
        help="reconstruct every variant even when its effective config (active energy terms, "
        "refine, everything else) equals an earlier variant's (default: run it once and report "
        "the later variant as identical)",
    )
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="local Dask cluster of N worker processes")
    where.add_argument("--scheduler", help="Dask scheduler address")
    return parser.parse_args(argv)


def variant_config(variant: str, args: argparse.Namespace):
    """The variant's committed config with the run's overrides (returns the Config)."""
    overrides: dict = {}
    if args.config is not None:
        try:
            overrides = tomllib.loads(args.config.read_text(encoding="utf-8"))
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise InputError(args.config, f"not a readable TOML file ({exc})") from None
        if "energy" in overrides and "variant" in overrides["energy"]:
            raise InputError(args.config, "[energy].variant is set per variant by the ablation")
    if args.detector:
        overrides.setdefault("detect", {})["source"] = args.detector
    if getattr(args, "energy_weights", None) is not None:
        overrides.setdefault("energy", {}).update(
            energy_weights_overrides(args.energy_weights)["energy"]
        )
    if args.asm:
        overrides.setdefault("shape", {})["asm_path"] = args.asm
    if args.cnn_weights is not None:
        overrides.setdefault("cnn", {})["weights"] = args.cnn_weights
    return load_config(CONFIGS / f"{variant}.toml", overrides)


def effective_config(config):
    """The config a reconstruction actually runs: the energy section as the pipeline uses it
    (without CNN weights the CNN terms are dropped,
    :func:`vehrecon_jax.pipeline.energy_config_for`), its terms as an unordered set, the sampler
    as the variant runs it (:attr:`~vehrecon_jax.config.Config.sampler`) and the variant name
    neutralised, everything else unchanged.

    Two variants with equal effective configs run the same terms with the same weights, sampler
    (``refine`` included), detector, shape model, CNN and per-frame seeds; only the order in which
    the terms are summed may differ (e.g. Full without CNN sums 3d + position + shape, Base+S+P+O
    3d + shape + position).
    """
    energy = energy_config_for(config.energy, has_cnn=config.cnn.enabled)
    terms = tuple(sorted(active_terms(energy)))
    energy = dataclasses.replace(energy, variant="base", terms=terms)
    # the sampler as the variant runs it (full_refine's refinement) before the name goes
    return dataclasses.replace(config, energy=energy, smc=config.sampler)


def identical_variants(configs: dict) -> dict:
    """{variant: the first earlier variant with the same :func:`effective_config`, or None}, in
    the order of ``configs``."""
    first: dict = {}
    twins = {}
    for variant, config in configs.items():
        key = effective_config(config)
        twins[variant] = first.get(key)
        first.setdefault(key, variant)
    return twins


def display_titles(twins: dict) -> dict:
    """Table titles: a variant reported from an earlier variant's run says so, e.g.
    ``Base+K+W (= Base)``."""
    return {
        v: VARIANT_TITLES[v] + (f" (= {VARIANT_TITLES[t]})" if t else "") for v, t in twins.items()
    }


def reconstruct_argv(args, config_path: Path, run_dir: Path) -> list[str]:
    argv = ["reconstruct", "--root", str(args.root), "--out", str(run_dir)]
    argv += ["--config", str(config_path)]
    if args.frames:
        argv += ["--frames", args.frames]
    if args.resume:
        argv.append("--resume")
    if args.workers is not None:
        argv += ["--workers", str(args.workers)]
    if args.scheduler:
        argv += ["--scheduler", args.scheduler]
    return argv


def run_provenance(run_dir: Path) -> dict:
    """What the runs' JSON files say was used: energy terms, detector, CNN, shape model."""
    terms, details, frames, vehicles = set(), {}, 0, 0
    for path in sorted((run_dir / "json").glob("*.json")):
        document = json.loads(path.read_text(encoding="utf-8"))
        terms.add(tuple(document["energy_terms"]))
        for key in ("detector", "cnn_weights", "shape_model"):
            details.setdefault(key, set()).add(str(document.get(key)))
        frames += 1
        vehicles += len(document["vehicles"])
    return {
        "active_terms": sorted(terms),
        "frames": frames,
        "vehicles": vehicles,
        **{key: sorted(values) for key, values in details.items()},
    }


# -- tables ---------------------------------------------------------------------------------------


def _fmt(value, digits: int) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool | int) or digits == 0:
        return str(int(value))
    return f"{value:.{digits}f}"


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def _csv(header: list[str], rows: list[list], command: str) -> str:
    buffer = io.StringIO()
    buffer.write(f"# made by: {command}\n")
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(["" if v is None else v for v in row] for row in rows)
    return buffer.getvalue()


def summary_table(
    results_by_variant: dict, columns, titles: dict | None = None
) -> tuple[str, list[str], list[list]]:
    """Rows (difficulty, variant) of ``columns``: Markdown text, CSV header and CSV rows."""
    titles = VARIANT_TITLES | (titles or {})
    header = ["difficulty", "variant", *[title for _, title, _ in columns]]
    md_rows, csv_rows = [], []
    for d in DIFFICULTIES:
        for variant, results in results_by_variant.items():
            values = [results[d].get(key) for key, _, _ in columns]
            md_rows.append(
                [d, titles[variant]]
                + [_fmt(v, digits) for v, (_, _, digits) in zip(values, columns, strict=True)]
            )
            csv_rows.append([d, variant, *values])
    csv_header = ["difficulty", "variant", *[key for key, _, _ in columns]]
    return _markdown(header, md_rows), csv_header, csv_rows


def distance_tables(
    results_by_variant: dict, titles: dict | None = None
) -> tuple[str, list[str], list[list]]:
    titles = VARIANT_TITLES | (titles or {})
    md = []
    csv_rows = []
    for variant, results in results_by_variant.items():
        md.append(f"#### {titles[variant]}\n\n{distance_table(results)}")
        for d in DIFFICULTIES:
            for row in results[d]["by_distance"]:
                sigma, perp = row["sigma_x_m"], row["perpendicular_m"]
                csv_rows.append(
                    [variant, d, row["bin"], row["n"], row["median_t_m"], row["median_theta_deg"]]
                    + [sigma[0], sigma[1], perp[0], perp[1]]
                )
    header = ["variant", "difficulty", "bin", "n", "median_t_m", "median_theta_deg"]
    header += ["sigma_x_lo_m", "sigma_x_hi_m", "perpendicular_lo_m", "perpendicular_hi_m"]
    return "\n\n".join(md), header, csv_rows


def variants_table(
    provenance: dict, configs: dict, twins: dict | None = None
) -> tuple[str, list[str], list[list]]:
    header = ["variant", "terms named", "terms active", "frames", "vehicles", "detector", "CNN"]
    header.append("run")
    twins = twins or {}
    md_rows, csv_rows = [], []
    for variant, info in provenance.items():
        named = ", ".join(active_terms(configs[variant].energy))
        active = " / ".join(", ".join(t) for t in info["active_terms"]) or "-"
        detector = ", ".join(info.get("detector", [])) or "-"
        cnn = ", ".join(info.get("cnn_weights", [])) or "-"
        refine = " + refine" if configs[variant].sampler.refine else ""
        twin = twins.get(variant)
        run = (
            f"identical effective config to {VARIANT_TITLES[twin]}: not rerun, its results"
            if twin
            else "reconstructed"
        )
        row = [named + refine, active, info["frames"], info["vehicles"], detector, cnn, run]
        md_rows.append([VARIANT_TITLES[variant], *map(str, row)])
        csv_rows.append([variant, *row])
    return _markdown(header, md_rows), header, csv_rows


# -- figures --------------------------------------------------------------------------------------


def velodyne_figure(
    path: Path, results_by_variant: dict, command: str, labels_by_variant: dict | None = None
) -> None:
    """Mean Velodyne RMSE per distance bin, one line per variant, one panel per difficulty
    (``labels_by_variant``: legend labels, default the variants' titles)."""
    legend = VARIANT_TITLES | (labels_by_variant or {})
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bins = [(0.0, DISTANCE_BINS_M[0][0]), *DISTANCE_BINS_M]
    centres = [(lo + hi) / 2 if np.isfinite(hi) else lo + 2.5 for lo, hi in bins]
    labels = [f"{lo:.0f}-{hi:.0f}" if np.isfinite(hi) else f">{lo:.0f}" for lo, hi in bins]
    fig, axes = plt.subplots(len(DIFFICULTIES), 1, figsize=(7, 3 * len(DIFFICULTIES)), sharex=True)
    any_value = False
    for ax, d in zip(axes, DIFFICULTIES, strict=True):
        for variant, results in results_by_variant.items():
            vehicles = [
                v for v in results.get("vehicles", []) if v[d] and v["velodyne_rmse_m"] is not None
            ]
            distance = np.array([v["distance_m"] for v in vehicles])
            rmse = np.array([v["velodyne_rmse_m"] for v in vehicles], dtype=np.float64)
            means = [
                float(np.mean(rmse[(distance >= lo) & (distance < hi)]))
                if np.any((distance >= lo) & (distance < hi))
                else np.nan
                for lo, hi in bins
            ]
            any_value |= bool(np.isfinite(means).any())
            finite = np.isfinite(means)  # join the bins that have vehicles
            ax.plot(
                np.asarray(centres)[finite],
                np.asarray(means)[finite],
                marker="o",
                label=legend[variant],
            )
        ax.set_title(d)
        ax.set_ylabel("mean Velodyne RMSE [m]")
        ax.grid(alpha=0.3)
    axes[-1].set_xticks(centres, labels)
    axes[-1].set_xlabel("distance to the camera [m]")
    axes[0].legend(fontsize=8, ncol=3)
    if not any_value:
        fig.suptitle("no Velodyne RMSE (no velodyne/ or no meshes)")
    _caption(fig, command)
    _save(fig, path)


def type_score_figure(path: Path, scores_by_difficulty: dict, uniform: bool, command: str):
    """Histograms of the #1 type score and of the ratio #2/#1 (Figs. 'CategoryBranchHist',
    'Top1Top2Prop'), one series per difficulty."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top_ax, ratio_ax) = plt.subplots(1, 2, figsize=(10, 3.8))
    edges = np.linspace(0.0, 1.0, 21)
    for d, scores in scores_by_difficulty.items():
        top = np.array([s[0] for s in scores])
        ratio = np.array([s[1] / s[0] if s[0] > 0 else np.nan for s in scores])
        weights = None if len(top) == 0 else np.full(len(top), 100.0 / len(top))
        top_ax.hist(top, bins=edges, weights=weights, histtype="step", label=f"{d} (n={len(top)})")
        ratio_ax.hist(ratio, bins=edges, weights=weights, histtype="step", label=d)
    top_ax.set_xlabel("#1 type score")
    ratio_ax.set_xlabel("#2 / #1 type score")
    for ax in (top_ax, ratio_ax):
        ax.set_ylabel("% of matched vehicles")
        ax.grid(alpha=0.3)
    top_ax.legend(fontsize=8)
    if uniform:
        fig.suptitle("uniform type distributions: no CNN weights (type branch not run)")
    _caption(fig, command)
    _save(fig, path)


def _caption(fig, command: str) -> None:
    caption = f"made by: {without_machine_paths(command)}"
    fig.text(0.01, 0.005, caption, fontsize=5, family="monospace", wrap=True)


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.tight_layout(rect=(0, 0.03, 1, 0.97))
    fig.savefig(buffer, format="png", dpi=120)
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


def matched_type_scores(run_dir: Path, results: dict) -> tuple[dict, bool]:
    """(#1, #2) type scores of the matched predictions per difficulty; and whether every
    distribution was uniform."""
    extras: dict[str, list] = {}
    scores: dict[str, list] = {d: [] for d in DIFFICULTIES}
    uniform = True
    for vehicle in results.get("vehicles", []):
        frame = vehicle["frame"]
        if frame not in extras:
            path = run_dir / "vehicles" / f"{frame}.json"
            extras[frame] = json.loads(path.read_text()) if path.is_file() else []
        entry = next((e for e in extras[frame] if e.get("row") == vehicle["pred_row"]), None)
        if entry is None or not entry.get("type_distribution"):
            continue
        probs = np.sort(np.array(list(entry["type_distribution"].values()), np.float64))[::-1]
        uniform &= bool(np.allclose(probs, probs[0]))
        pair = (float(probs[0]), float(probs[1]) if len(probs) > 1 else 0.0)
        for d in DIFFICULTIES:
            if vehicle[d]:
                scores[d].append(pair)
    return scores, uniform


# -- main -----------------------------------------------------------------------------------------


def main(argv=None) -> int:
    args = parse_args(argv)
    command = shlex.join(
        ["python", "experiments/ablation.py", *(sys.argv[1:] if argv is None else argv)]
    )
    variants = [v for v in args.variants.split(",") if v]
    unknown = set(variants) - set(VARIANTS)
    if unknown:
        raise InputError("--variants", f"unknown {sorted(unknown)}; known: {', '.join(VARIANTS)}")
    resolve_label_root(args.root)  # fails early on a root without labels
    out: Path = args.out
    pose_types = tuple(t.strip() for t in args.pose_types.split(",") if t.strip())
    manifest: dict = {"command": command, "files": {}, "runs": {}}
    results_by_variant, provenance = {}, {}
    configs = {variant: variant_config(variant, args) for variant in variants}
    twins = dict.fromkeys(variants) if args.rerun_identical else identical_variants(configs)
    titles = display_titles(twins)
    for variant in variants:
        config = configs[variant]
        config_path = out / "configs" / f"{variant}.toml"
        atomic_write_text(config_path, dumps_toml(config))
        evaluation = out / "evaluation" / f"{variant}.json"
        twin = twins[variant]
        if twin is not None:
            # Same effective config as an earlier variant: its run is this variant's run.
            results_by_variant[variant] = results_by_variant[twin]
            provenance[variant] = provenance[twin]
            atomic_write_text(evaluation, json.dumps(results_by_variant[twin], indent=1) + "\n")
            manifest["runs"][variant] = {
                "identical_to": twin,
                "reason": "same effective config (active energy terms, refine and every other "
                "setting); not reconstructed, the results are those of " + twin,
                "evaluation": str(evaluation.relative_to(out)),
                **provenance[twin],
            }
            print(f"{variant}: identical effective config to {twin}, not rerun")
            continue
        run_dir = out / "runs" / variant
        argv_reconstruct = reconstruct_argv(args, config_path, run_dir)
        started = time.perf_counter()
        status = cli.main(argv_reconstruct)
        seconds = time.perf_counter() - started
        if status == EXIT_FRAMES_FAILED:
            print(
                f"variant {variant}: some frames failed ({run_dir / 'failures.json'}); "
                "evaluated without them",
                file=sys.stderr,
            )
        elif status != 0:
            print(f"reconstruct failed for variant {variant} (exit {status})", file=sys.stderr)
            return status
        results = evaluate_folder(
            run_dir,
            args.root,
            frames=args.frames.split(",") if args.frames else None,
            velodyne=not args.no_velodyne,
            pose_types=pose_types,
            per_vehicle=True,
        )
        absent = results.get("missing_predictions") or []
        if absent:
            print(
                f"{variant}: {len(absent)} frame(s) without predictions "
                "(failed, see runs/<variant>/failures.json) count as misses",
                file=sys.stderr,
            )
        results_by_variant[variant] = results
        provenance[variant] = run_provenance(run_dir)
        atomic_write_text(evaluation, json.dumps(results, indent=1) + "\n")
        manifest["runs"][variant] = {
            "command": shlex.join(["vehrecon", *argv_reconstruct]),
            "seconds": round(seconds, 1),
            "evaluation": str(evaluation.relative_to(out)),
            **provenance[variant],
        }
        print(f"{variant}: {provenance[variant]['vehicles']} vehicles in {seconds:.0f} s")

    sections = []

    def table(name: str, title: str, built) -> None:
        markdown, header, rows = built
        text = f"### {title}\n\nMade by: `{command}`\n\n{markdown}\n"
        atomic_write_text(out / f"{name}.md", text)
        atomic_write_text(out / f"{name}.csv", _csv(header, rows, command))
        manifest["files"][f"{name}.md"] = manifest["files"][f"{name}.csv"] = command
        sections.append(text)

    table(
        "variants",
        "Variants and the energy terms that were active",
        variants_table(provenance, configs, twins),
    )
    table(
        "pose",
        "Pose (Tab. PoseResults) and 2D detection (devkit AP/AOS/OS, R40)",
        summary_table(results_by_variant, POSE_COLUMNS, titles),
    )
    table(
        "shape",
        "Shape and type (Tabs. EvalShapeKITTI, EvalShapeIcsens, CategoryClassResults)",
        summary_table(results_by_variant, SHAPE_COLUMNS, titles),
    )
    table(
        "lateral_longitudinal",
        "Lateral / longitudinal position (Tab. EvalLongLat)",
        summary_table(results_by_variant, LATLON_COLUMNS, titles),
    )
    table(
        "distance",
        "By distance (Tab. ResultsDistance)",
        distance_tables(results_by_variant, titles),
    )

    # One line per run: a variant identical to an earlier one shares its line and label.
    own_runs = [v for v in variants if twins[v] is None]
    legend = {
        v: " = ".join(VARIANT_TITLES[w] for w in variants if w == v or twins[w] == v)
        for v in own_runs
    }
    velodyne_figure(
        out / "velodyne_rmse_vs_distance.png",
        {v: results_by_variant[v] for v in own_runs},
        command,
        legend,
    )
    type_variant = "full" if "full" in results_by_variant else variants[-1]
    type_run = twins[type_variant] or type_variant
    scores, uniform = matched_type_scores(out / "runs" / type_run, results_by_variant[type_variant])
    type_score_figure(out / "type_scores.png", scores, uniform, command)
    for name in ("velodyne_rmse_vs_distance.png", "type_scores.png"):
        manifest["files"][name] = command
    figures = (
        "### Figures\n\n"
        f"Made by: `{command}`\n\n"
        "- `velodyne_rmse_vs_distance.png`: mean Velodyne RMSE per distance bin and variant "
        "(Fig. VeloEval)\n"
        f"- `type_scores.png`: #1 type score and #2/#1 ratio of the matched vehicles of variant "
        f"{titles[type_variant]} (Figs. CategoryBranchHist, Top1Top2Prop)"
        + (": every distribution uniform, no CNN weights\n" if uniform else "\n")
    )
    sections.append(figures)
    header = (
        f"# Ablation on {args.root}\n\nMade by: `{command}`\n\n"
        f"Pose types evaluated: {', '.join(pose_types)}. Percentages are of the matched "
        "vehicles (recall separately).\n"
    )
    atomic_write_text(out / "results.md", "\n".join([header, *sections]))
    manifest["files"]["results.md"] = command
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=1) + "\n")
    print(f"tables and figures -> {out}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
