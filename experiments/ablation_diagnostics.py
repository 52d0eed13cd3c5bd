"""Per-vehicle diagnostics of an ablation run (``experiments/ablation.py``): signed errors and the
worst vehicles, to find out *why* a variant's table looks the way it does.

For every variant with an ``OUT/evaluation/<variant>.json`` (written with per-vehicle records)
and its run folder ``OUT/runs/<variant>/`` (a variant reported as identical to an earlier one in
``OUT/manifest.json`` reads that variant's run), the matched vehicles of the ``hard`` level (which
contains every easier one) are paired with their label rows, and this prints, as Markdown:

- signed box-dimension errors (prediction - reference; length, width, height), mean and median;
- signed longitudinal error (along the camera's viewing ray to the reference, positive = the
  estimate lies farther away) and absolute lateral error, medians;
- how the heading errors split: < 5, 5-22.5, 22.5-67.5, 67.5-112.5 (sideways), 112.5-157.5,
  > 157.5 degrees (front and back swapped), in percent;
- the worst vehicles by position error, with distance, truncation, occlusion and CAD model
  (from the rendered root's ``vehicles/<frame>.json`` where present).

    python experiments/ablation_diagnostics.py --out /tmp/ablation_gt --root /tmp/bench --worst 8
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from vehrecon_jax.data.kitti import read_labels
from vehrecon_jax.eval.kitti_results import resolve_label_root

HEADING_BINS_DEG = (0.0, 5.0, 22.5, 67.5, 112.5, 157.5, 180.0001)
LEVEL = "hard"


def signed_errors(pred, ref) -> dict:
    """Signed errors of one matched pair of KITTI labels (prediction - reference).

    ``longitudinal_m``: the ground-plane (x, z) position error along the unit ray from the camera
    to the reference (positive = farther); ``lateral_m``: the absolute error across it.
    """
    ref_xz = np.array([ref.location[0], ref.location[2]], dtype=np.float64)
    delta = np.array([pred.location[0], pred.location[2]], dtype=np.float64) - ref_xz
    ray = ref_xz / np.linalg.norm(ref_xz)
    longitudinal = float(delta @ ray)
    lateral = float(abs(delta[0] * ray[1] - delta[1] * ray[0]))
    h_p, w_p, l_p = pred.dimensions
    h_r, w_r, l_r = ref.dimensions
    return {
        "length_m": float(l_p - l_r),
        "width_m": float(w_p - w_r),
        "height_m": float(h_p - h_r),
        "longitudinal_m": longitudinal,
        "lateral_m": lateral,
    }


def heading_split(errors_deg) -> list[float]:
    """Percent of the heading errors (degrees, in [0, 180]) in each bin of HEADING_BINS_DEG."""
    errors = np.asarray(errors_deg, dtype=np.float64)
    counts, _ = np.histogram(errors, bins=HEADING_BINS_DEG)
    return [100.0 * c / max(len(errors), 1) for c in counts]


def variant_records(out: Path, root: Path, variant: str, run_variant: str) -> list[dict]:
    evaluation = json.loads((out / "evaluation" / f"{variant}.json").read_text(encoding="utf-8"))
    label_root = resolve_label_root(root)
    run = out / "runs" / run_variant
    records, cache = [], {}
    for vehicle in evaluation.get("vehicles", []):
        if not vehicle.get(LEVEL):
            continue
        frame = vehicle["frame"]
        if frame not in cache:
            extras = label_root / "vehicles" / f"{frame}.json"
            cache[frame] = (
                read_labels(run / "label_2" / f"{frame}.txt"),
                read_labels(label_root / "label_2" / f"{frame}.txt"),
                json.loads(extras.read_text())["vehicles"] if extras.is_file() else [],
            )
        preds, refs, extras = cache[frame]
        pred, ref = preds[vehicle["pred_row"]], refs[vehicle["ref_row"]]
        extra = next((e for e in extras if e.get("label_row") == vehicle["ref_row"]), {})
        records.append(
            {
                **vehicle,
                **signed_errors(pred, ref),
                "truncation": ref.truncated,
                "occlusion": ref.occluded,
                "cad_model": extra.get("cad_model", "-"),
                "cad_type": extra.get("type", "-"),
            }
        )
    return records


def report(out: Path, root: Path, worst: int) -> str:
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    lines = [f"Per-vehicle diagnostics of {out} (matched vehicles of level '{LEVEL}')", ""]
    header = "| variant | n | Δl mean / median [m] | Δw mean / median [m] | Δh mean / median [m] "
    header += "| longitudinal median [m] | lateral median [m] | heading % per bin "
    header += f"{'/'.join(f'{b:g}' for b in HEADING_BINS_DEG[1:-1])} ° |"
    lines += [header, "|" + "---|" * 8]
    worst_rows = []
    for variant, run in manifest["runs"].items():
        run_variant = run.get("identical_to") or variant
        records = variant_records(out, root, variant, run_variant)
        if not records:
            continue

        def stat(key, records=records):
            values = np.array([r[key] for r in records])
            return f"{values.mean():+.2f} / {np.median(values):+.2f}"

        lon = np.median([r["longitudinal_m"] for r in records])
        lat = np.median([r["lateral_m"] for r in records])
        split = " / ".join(
            f"{p:.0f}" for p in heading_split([r["heading_error_deg"] for r in records])
        )
        name = variant + (f" (= {run_variant})" if run_variant != variant else "")
        lines.append(
            f"| {name} | {len(records)} | {stat('length_m')} | {stat('width_m')} | "
            f"{stat('height_m')} | {lon:+.2f} | {lat:.2f} | {split} |"
        )
        if run_variant == variant:
            for r in sorted(records, key=lambda r: -r["position_error_m"])[:worst]:
                worst_rows.append(
                    f"| {variant} | {r['frame']}:{r['ref_row']} | {r['position_error_m']:.2f} | "
                    f"{r['longitudinal_m']:+.2f} | {r['lateral_m']:.2f} | "
                    f"{r['heading_error_deg']:.1f} | {r['length_m']:+.2f} | "
                    f"{r['distance_m']:.1f} | {r['truncation']:.2f} | {r['occlusion']} | "
                    f"{r['cad_model']} ({r['cad_type']}) |"
                )
    lines += ["", f"Worst {worst} vehicles by position error, per reconstructed variant:", ""]
    lines += [
        "| variant | frame:row | t err [m] | longitudinal [m] | lateral [m] | θ err [°] "
        "| Δl [m] | distance [m] | truncation | occlusion | CAD model |",
        "|" + "---|" * 11,
        *worst_rows,
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="the ablation's output folder")
    parser.add_argument("--root", type=Path, required=True, help="the KITTI-layout root it ran on")
    parser.add_argument("--worst", type=int, default=5, help="worst vehicles listed per variant")
    args = parser.parse_args(argv)
    print(report(args.out, args.root, args.worst), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
