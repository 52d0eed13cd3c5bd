"""The learn-asm pipeline: exemplars (templates, or CAD meshes annotated by registration) ->
PCA + type modes -> asset arrays, report and figures."""

from __future__ import annotations

import dataclasses
import datetime
from pathlib import Path

import numpy as np

from vehrecon_jax import __version__
from vehrecon_jax.shape import asm, templates
from vehrecon_jax.shape.asset import asset_arrays

HELDOUT_COMPONENTS = (3, 5, 10)


@dataclasses.dataclass
class LearnResult:
    fit: asm.AsmFit
    arrays: dict
    report: dict


def _report(fit: asm.AsmFit, exemplars, labels, extra: dict) -> dict:
    rmse = asm.type_fit_rmse(fit, 10)
    heldout = asm.heldout_rmse(exemplars, labels, HELDOUT_COMPONENTS)
    dims = templates.keypoint_dimensions(exemplars)
    report = {
        "n_exemplars": int(len(exemplars)),
        "n_keypoints": int(exemplars.shape[1]),
        "n_components_stored": None,
        "types": {t: int(c) for t, c in zip(fit.type_names, fit.type_counts, strict=True)},
        "heldout_keypoint_rmse_m": {str(n): round(v, 4) for n, v in heldout.items()},
        "heldout_protocol": "leave-one-out over exemplars, least-squares projection onto n_s "
        "components of the ASM learned without the exemplar; RMS of 3D keypoint distances",
        "type_mode_rmse_m": {
            t: [round(float(v), 4) for v in row]
            for t, row in zip(fit.type_names, rmse, strict=True)
        },
        "sigmas": [round(float(s), 4) for s in fit.sigmas[:10]],
        "dimensions_m": {
            "mean": [round(float(v), 3) for v in dims.mean(0)],
            "std": [round(float(v), 3) for v in dims.std(0, ddof=1)],
            "min": [round(float(v), 3) for v in dims.min(0)],
            "max": [round(float(v), 3) for v in dims.max(0)],
            "order": ["length", "width", "height"],
        },
        "registration_residual_median_m": None,
    }
    report.update(extra)
    return report


def learn_from_templates(seed: int = 0, command: str = "") -> LearnResult:
    """The default asset: ASM of the procedural template set, all components kept."""
    exemplars, labels = templates.template_exemplars(seed)
    fit = asm.learn_asm(exemplars, labels, templates.TYPE_NAMES)
    provenance = {
        "source": "procedural template vehicles (vehrecon_jax.shape.templates), seed "
        f"{seed}; dimension statistics from Coenen & Rottensteiner's tables",
        "command": command or f"vehrecon learn-asm --out FILE --seed {seed}",
        "version": __version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    extra = {
        "exemplars": exemplars.astype(np.float32),
        "exemplar_labels": np.array(labels),
    }
    arrays = asset_arrays(fit, provenance, extra=extra)
    report = _report(fit, exemplars, labels, {"source": "templates", "seed": seed})
    report["n_components_stored"] = int(len(arrays["sigmas"]))
    return LearnResult(fit, arrays, report)


def learn_from_cad(
    folders,
    steps: int | None = None,
    limit: int | None = None,
    registrations_dir: Path | None = None,
    command: str = "",
    max_components: int = 10,
) -> LearnResult:
    """Annotate every CAD model under ``folders`` by template registration, then learn the ASM."""
    from vehrecon_jax.shape import annotate, cad

    entries = cad.list_cad_models(folders)
    if limit is not None:
        entries = entries[:limit]
    annotations = annotate.annotate_models(
        entries, steps=steps, registrations_dir=registrations_dir
    )
    exemplars = np.stack([a.keypoints for a in annotations])
    labels = [a.type_name for a in annotations]
    fit = asm.learn_asm(exemplars, labels, templates.TYPE_NAMES)
    residuals = {a.model_id: round(a.residual_m, 4) for a in annotations}
    provenance = {
        "source": "CAD meshes annotated by template registration: "
        + ", ".join(sorted({e.source for e in entries})),
        "models": [e.model_id for e in entries],
        "command": command or "vehrecon learn-asm --cad " + " ".join(map(str, folders)),
        "version": __version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    arrays = asset_arrays(fit, provenance, max_components=max_components)
    extra = {
        "source": "cad",
        "registration_residual_m": residuals,
        "registration_residual_median_m": round(float(np.median(list(residuals.values()))), 4),
        "registration_residual_mean_m": round(float(np.mean(list(residuals.values()))), 4),
        "registration_seconds": round(sum(a.seconds for a in annotations), 1),
        "model_types": {a.model_id: a.type_name for a in annotations},
    }
    report = _report(fit, exemplars, labels, extra)
    report["n_components_stored"] = int(len(arrays["sigmas"]))
    return LearnResult(fit, arrays, report)


def write_figures(result: LearnResult, folder: Path, stem: str) -> None:
    from vehrecon_jax.shape import figures

    fit = result.fit
    n = min(3, fit.n_components)
    subtitle = f"{result.report['n_exemplars']} exemplars ({result.report['source']}), n_s = {n}"
    figures.modes_figure(
        folder / f"{stem}_modes.png",
        fit.mean,
        fit.basis(n),
        fit.type_names,
        fit.type_modes(n),
        subtitle,
    )
    figures.rmse_figure(
        folder / f"{stem}_rmse.png", fit.type_names, asm.type_fit_rmse(fit, 10), subtitle
    )
    figures.sigma_modes_figure(
        folder / f"{stem}_sigma_modes.png",
        fit.mean,
        fit.basis(n),
        k=2.0,
        n_modes=n,
        subtitle=subtitle,
    )
