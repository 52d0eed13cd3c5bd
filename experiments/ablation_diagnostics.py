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
  (from the rendered root's ``vehicles/<frame>.json`` where present);
- the references no fit was matched to, with the nearest fit's heading and position error;
- the mean offset between the reference dimensions (mesh bounding box) and the reference
  keypoints' extent (what a perfect fit would report), over the root's vehicles;
- with ``--asm FILE``: the keypoint extents of the ASM's mean, of its type modes and of the shape
  the type-aware prior centres on when the type distribution is uniform (no CNN);
- with ``--paired A,B,...``: the pose criteria of those variants on the vehicles matched in all
  of them (per level), so that a comparison is not confounded by different matched sets.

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
    header += f"{'/'.join(f'{b:g}' for b in HEADING_BINS_DEG[1:-1])} ° "
    header += "| med t err [m], θ err < 22.5 / > 157.5 ° |"
    lines += [header, "|" + "---|" * 9]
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
        headings = np.array([r["heading_error_deg"] for r in records])
        split = " / ".join(f"{p:.0f}" for p in heading_split(headings))
        name = variant + (f" (= {run_variant})" if run_variant != variant else "")
        t_err = np.array([r["position_error_m"] for r in records])
        good, flipped = headings < 22.5, headings > 157.5
        by_heading = " / ".join(
            f"{np.median(t_err[m]):.2f}" if m.any() else "-" for m in (good, flipped)
        )
        lines.append(
            f"| {name} | {len(records)} | {stat('length_m')} | {stat('width_m')} | "
            f"{stat('height_m')} | {lon:+.2f} | {lat:.2f} | {split} | {by_heading} |"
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


def paired_criteria(evaluations: dict, level: str) -> tuple[int, dict]:
    """(n, {variant: criteria}) over the references matched in every variant at ``level``.

    ``evaluations``: {variant: evaluation JSON with per-vehicle records}. Criteria as the paper's
    (percent below the thresholds, medians): t25/t50/t75, theta5/theta22.5, t75+theta5.
    """
    by_variant = {
        v: {(r["frame"], r["ref_row"]): r for r in e.get("vehicles", []) if r.get(level)}
        for v, e in evaluations.items()
    }
    common = sorted(set.intersection(*(set(records) for records in by_variant.values())))
    out = {}
    for variant, records in by_variant.items():
        t = np.array([records[k]["position_error_m"] for k in common])
        h = np.array([records[k]["heading_error_deg"] for k in common])
        pct = (lambda mask: float(100.0 * np.mean(mask))) if common else (lambda mask: None)
        out[variant] = {
            "t25": pct(t < 0.25),
            "t50": pct(t < 0.50),
            "t75": pct(t < 0.75),
            "theta5": pct(h < 5.0),
            "theta22_5": pct(h < 22.5),
            "t75_theta5": pct((t < 0.75) & (h < 5.0)),
            "median_t_m": float(np.median(t)) if common else None,
            "median_theta_deg": float(np.median(h)) if common else None,
        }
    return len(common), out


def paired_report(out: Path, variants: list[str]) -> str:
    evaluations = {
        v: json.loads((out / "evaluation" / f"{v}.json").read_text(encoding="utf-8"))
        for v in variants
    }
    keys = ("t25", "t50", "t75", "theta5", "theta22_5", "t75_theta5")
    lines = [
        "",
        f"Paired: the vehicles matched in every one of {', '.join(variants)}",
        "",
        "| level | n | variant | t25 % | t50 % | t75 % | θ5 % | θ22.5 % | t75+θ5 % "
        "| med t [m] | med θ [°] |",
        "|" + "---|" * 11,
    ]
    for level in ("easy", "moderate", "hard"):
        n, criteria = paired_criteria(evaluations, level)
        for variant, c in criteria.items():
            if n == 0:
                continue
            cells = " | ".join(f"{c[k]:.1f}" for k in keys)
            lines.append(
                f"| {level} | {n} | {variant} | {cells} | {c['median_t_m']:.2f} | "
                f"{c['median_theta_deg']:.1f} |"
            )
    return "\n".join(lines) + "\n"


def unmatched_summary(out: Path, root: Path, variant: str) -> dict | None:
    """The references of ``variant``'s frames that no fit was matched to (any level), each with
    the fit nearest to it on the ground plane: how far that fit is and how it is turned.

    Returns n and the fractions of heading errors < 22.5, 22.5-157.5 and > 157.5 degrees, of
    position errors > 0.75 m, the median position error and the median reference distance.
    """
    evaluation = json.loads((out / "evaluation" / f"{variant}.json").read_text(encoding="utf-8"))
    matched = {(v["frame"], v["ref_row"]) for v in evaluation.get("vehicles", [])}
    label_root = resolve_label_root(root)
    rows = []
    for path in sorted((out / "runs" / variant / "label_2").glob("*.txt")):
        preds = read_labels(path)
        for i, ref in enumerate(read_labels(label_root / "label_2" / path.name)):
            if (path.stem, i) in matched or not preds:
                continue
            dist = [
                np.hypot(p.location[0] - ref.location[0], p.location[2] - ref.location[2])
                for p in preds
            ]
            pred = preds[int(np.argmin(dist))]
            turn = abs((pred.rotation_y - ref.rotation_y + np.pi) % (2 * np.pi) - np.pi)
            rows.append((min(dist), np.degrees(turn), np.hypot(ref.location[0], ref.location[2])))
    if not rows:
        return None
    t, h, d = np.array(rows).T
    return {
        "n": len(rows),
        "heading_below_22_5": float(np.mean(h < 22.5)),
        "heading_22_5_to_157_5": float(np.mean((h >= 22.5) & (h <= 157.5))),
        "heading_above_157_5": float(np.mean(h > 157.5)),
        "t_above_0_75": float(np.mean(t > 0.75)),
        "median_t_m": float(np.median(t)),
        "median_distance_m": float(np.median(d)),
    }


def reference_dimension_offset(root: Path) -> tuple[int, np.ndarray]:
    """(n, mean (l, w, h)) of the reference label's dimensions (the CAD mesh's bounding box, as
    the renderer writes them) minus the extent of the same vehicle's reference keypoints (the
    quantity the pipeline reports as a fitted model's dimensions), over the root's vehicles."""
    offsets = []
    for path in sorted((resolve_label_root(root) / "vehicles").glob("*.json")):
        for vehicle in json.loads(path.read_text(encoding="utf-8"))["vehicles"]:
            if vehicle.get("keypoints_v") is not None:
                extent = np.ptp(np.asarray(vehicle["keypoints_v"], dtype=np.float64), axis=0)
                offsets.append(np.asarray(vehicle["dimensions_lwh"], dtype=np.float64) - extent)
    return len(offsets), np.mean(offsets, axis=0) if offsets else np.full(3, np.nan)


def mixture_mode_extents(asm_path: Path) -> dict:
    """Keypoint extents (l, w, h) of the ASM's mean, of each type mode and of the shape the
    subcategory-aware prior E_S centres on when every type has the same probability (the mean
    of the type modes' coefficients; DESIGN.md's mode equation), read from an ASM asset."""
    asset = np.load(asm_path)
    mean, sigmas = asset["mean"], asset["sigmas"]
    basis = (asset["components"] * sigmas[:, None, None]).reshape(len(sigmas), -1).T
    deltas = (asset["type_means"] - mean).reshape(len(asset["type_means"]), -1).T
    modes = np.linalg.lstsq(basis, deltas, rcond=None)[0].T
    extents = {"mean": np.ptp(mean, axis=0)}
    for name, gamma in zip(asset["type_names"], modes, strict=True):
        extents[str(name)] = np.ptp(mean + (basis @ gamma).reshape(mean.shape), axis=0)
    uniform = mean + (basis @ modes.mean(axis=0)).reshape(mean.shape)
    extents["uniform mixture"] = np.ptp(uniform, axis=0)
    return extents


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="the ablation's output folder")
    parser.add_argument("--root", type=Path, required=True, help="the KITTI-layout root it ran on")
    parser.add_argument("--worst", type=int, default=5, help="worst vehicles listed per variant")
    parser.add_argument("--paired", help="comma-separated variants compared on common vehicles")
    parser.add_argument("--asm", type=Path, help="ASM asset: print its type modes' extents")
    args = parser.parse_args(argv)
    print(report(args.out, args.root, args.worst), end="")
    manifest = json.loads((args.out / "manifest.json").read_text(encoding="utf-8"))
    print("\nUnmatched references and the fit nearest to each (per reconstructed variant):\n")
    for variant, run in manifest["runs"].items():
        if run.get("identical_to"):
            continue
        u = unmatched_summary(args.out, args.root, variant)
        if u:
            print(
                f"- {variant}: {u['n']} unmatched; nearest fit turned < 22.5 / 22.5-157.5 / "
                f"> 157.5 deg: {100 * u['heading_below_22_5']:.0f} / "
                f"{100 * u['heading_22_5_to_157_5']:.0f} / {100 * u['heading_above_157_5']:.0f} %; "
                f"> 0.75 m away: {100 * u['t_above_0_75']:.0f} % (median {u['median_t_m']:.2f} m); "
                f"median reference distance {u['median_distance_m']:.1f} m"
            )
    n, offset = reference_dimension_offset(args.root)
    print(
        f"\nReference dimensions (mesh box) minus reference keypoint extent, mean over {n} "
        f"vehicles: l {offset[0]:+.3f}, w {offset[1]:+.3f}, h {offset[2]:+.3f} m"
    )
    if args.asm:
        print(f"\nKeypoint extents (l, w, h) [m] of {args.asm}:\n")
        for name, extent in mixture_mode_extents(args.asm).items():
            print(f"- {name}: " + ", ".join(f"{e:.2f}" for e in extent))
    if args.paired:
        print(paired_report(args.out, [v for v in args.paired.split(",") if v]), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
