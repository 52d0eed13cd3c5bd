"""A learned check of the stereo detector's clusters (beyond the paper; issue 17): is this
cluster a vehicle?

The stereo detector's size rules pass some walls, hedge pieces and tree trunks. The verifier is
a logistic regression on the cluster's description (``Detection.features``,
:data:`~vehrecon_jax.detect.stereo_detector.CLUSTER_FEATURES`) and their squares, standardised:

    p(vehicle | f) = sigmoid(b + w . [z, z^2]),   z = (f - mean) / scale,

fitted by L2-regularised maximum likelihood (convex; L-BFGS from SciPy) on detections of
rendered scenes of the learning meshes, each labelled by whether it has a partner among the
labelled vehicles (IoU >= 0.5). Its probability replaces the detection's score (so the devkit's
AP ranks by it) and detections below ``threshold`` are dropped. ``experiments/
learn_detector_verifier.py`` makes the asset; ``[detect] verifier`` selects it.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.errors import InputError

log = logging.getLogger(__name__)


class ClusterVerifier(NamedTuple):
    """A fitted verifier.

    Attributes:
      feature_names: the features it reads, in order.
      mean, scale: (F,) standardisation of the features.
      weights: (2F,) weights of ``[z, z^2]``; bias: the intercept.
      threshold: detections with a lower probability are dropped.
      provenance: how it was made (command, data, counts), for the data card.
    """

    feature_names: tuple[str, ...]
    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    bias: float
    threshold: float
    provenance: dict

    def probability(self, features) -> np.ndarray:
        """p(vehicle) of each row of ``features`` (N, F)."""
        design = _design(np.asarray(features, dtype=np.float64), self.mean, self.scale)
        return _sigmoid(design @ self.weights + self.bias)

    def to_json(self) -> dict:
        return {
            "feature_names": list(self.feature_names),
            "mean": self.mean.tolist(),
            "scale": self.scale.tolist(),
            "weights": self.weights.tolist(),
            "bias": self.bias,
            "threshold": self.threshold,
            "provenance": self.provenance,
        }

    def save(self, path: str | Path) -> None:
        atomic_write_text(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> ClusterVerifier:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
            verifier = cls(
                tuple(data["feature_names"]),
                np.asarray(data["mean"], np.float64),
                np.asarray(data["scale"], np.float64),
                np.asarray(data["weights"], np.float64),
                float(data["bias"]),
                float(data["threshold"]),
                dict(data.get("provenance", {})),
            )
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(path, f"not a detector verifier: {exc}") from exc
        n = len(verifier.feature_names)
        shapes = (verifier.mean.shape, verifier.scale.shape, verifier.weights.shape)
        if shapes != ((n,), (n,), (2 * n,)):
            raise InputError(path, "verifier arrays do not match its feature names")
        return verifier


@functools.lru_cache(maxsize=8)
def load_verifier(path: Path) -> ClusterVerifier:
    """:meth:`ClusterVerifier.load`, once per file and process (a run reads it per frame)."""
    if not Path(path).is_file():
        raise InputError(path, "detector verifier not found ([detect] verifier)")
    return ClusterVerifier.load(path)


@functools.lru_cache(maxsize=8)
def verifier_for(path: Path, config) -> ClusterVerifier:
    """The verifier of ``path`` for the ``[detect]`` rules ``config``: loaded once, and a warning
    logged once when it was learned on the candidates of other rules (:func:`rules_differ`)."""
    verifier = load_verifier(path)
    changed = rules_differ(verifier, config)
    if changed:
        log.warning(
            "%s was learned on the candidates of other [detect] rules (%s): its scores may not "
            "mean what they did there",
            path,
            ", ".join(changed),
        )
    return verifier


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # stable for large |x|


def _design(features: np.ndarray, mean: np.ndarray, scale: np.ndarray) -> np.ndarray:
    z = (features.reshape(-1, len(mean)) - mean) / scale
    return np.concatenate([z, z**2], axis=1)


def fit_verifier(
    features,
    is_vehicle,
    feature_names: Sequence[str],
    l2: float = 1.0,
    provenance: dict | None = None,
) -> ClusterVerifier:
    """The maximum-likelihood logistic regression of ``is_vehicle`` (N,) on ``features`` (N, F)
    with an L2 penalty ``l2 |w|^2 / 2`` (the bias unpenalised); threshold 0.5 until
    :func:`choose_threshold` sets it."""
    from scipy.optimize import minimize

    features = np.asarray(features, dtype=np.float64)
    y = np.asarray(is_vehicle, dtype=np.float64).reshape(-1)
    if features.ndim != 2 or len(features) != len(y) or len(y) == 0:
        raise ValueError("need features (N, F) and N labels, N > 0")
    if y.min() == y.max():
        raise ValueError("need both vehicles and non-vehicles to fit a verifier")
    mean = features.mean(axis=0)
    scale = np.where(features.std(axis=0) > 1e-9, features.std(axis=0), 1.0)
    design = _design(features, mean, scale)

    def loss(params):
        w, b = params[:-1], params[-1]
        logits = design @ w + b
        # log(1 + exp(x)) - y x, stable
        value = np.sum(np.logaddexp(0.0, logits) - y * logits) + 0.5 * l2 * w @ w
        residual = _sigmoid(logits) - y
        grad = np.concatenate([design.T @ residual + l2 * w, [residual.sum()]])
        return value, grad

    result = minimize(loss, np.zeros(design.shape[1] + 1), jac=True, method="L-BFGS-B")
    return ClusterVerifier(
        tuple(feature_names),
        mean,
        scale,
        result.x[:-1],
        float(result.x[-1]),
        0.5,
        dict(provenance or {}, converged=bool(result.success)),
    )


def choose_threshold(probabilities, is_vehicle, min_precision: float = 0.9) -> float:
    """The lowest probability threshold whose kept detections (``p >= threshold``) reach
    ``min_precision``, i.e. the largest recall at that precision; the highest probability when
    none does."""
    p = np.asarray(probabilities, dtype=np.float64).reshape(-1)
    y = np.asarray(is_vehicle, dtype=bool).reshape(-1)
    order = np.argsort(-p, kind="stable")
    hits = np.cumsum(y[order])
    precision = hits / np.arange(1, len(p) + 1)
    ok = np.flatnonzero(precision >= min_precision)
    if ok.size == 0:
        return float(p.max()) if p.size else 0.5
    return float(p[order][ok[-1]])


def rules_differ(verifier: ClusterVerifier, config) -> list[str]:
    """The ``[detect]`` rules (``config``, a ``DetectConfig``) that differ from those the
    verifier's candidates were made with (its provenance's ``detect_rules``), as
    ``"name: learned -> now"``; empty when they agree or the verifier does not record them."""
    learned = verifier.provenance.get("detect_rules") or {}
    if not learned:
        return []
    now = dataclasses.asdict(config)
    # a rule added after the verifier was made held its default value for it (rules are added
    # switched off)
    default = dataclasses.asdict(type(config)())
    changed = []
    for k in sorted(now):
        # box_correction moves the boxes after both verifiers have read them (pipeline/frame.py)
        if k in ("source", "label_types", "verifier", "appearance_verifier", "box_correction"):
            continue
        then = learned.get(k, json.loads(json.dumps(default[k])))
        if json.loads(json.dumps(now[k])) != then:
            changed.append(f"{k}: {then} -> {now[k]}")
    return changed


def feature_columns(verifier: ClusterVerifier, names: Sequence[str]) -> np.ndarray:
    """Indices into a detection's features (named ``names``) of the features the verifier
    reads, in its order; an :class:`InputError` names those it reads and ``names`` lacks."""
    missing = [n for n in verifier.feature_names if n not in names]
    if missing:
        raise InputError(
            "detector verifier", f"reads features the detector does not record: {missing}"
        )
    return np.array([list(names).index(n) for n in verifier.feature_names], dtype=np.int64)


def cluster_features(detection: Detection, names: Sequence[str]) -> np.ndarray:
    """The detection's cluster features (float64), one per name of ``names`` (the detector's);
    an :class:`InputError` names the detection when their counts differ."""
    if len(detection.features) != len(names):
        raise InputError(
            detection.source or "detection",
            f"{len(detection.features)} cluster features, the detector records {len(names)}",
        )
    return np.asarray(detection.features, dtype=np.float64)


def verify(
    detections: Sequence[Detection],
    verifier: ClusterVerifier,
    names: Sequence[str] | None = None,
) -> list[Detection]:
    """The detections the verifier keeps, each scored by its probability, by decreasing score.
    ``names`` are the names of the detections' features (default the stereo detector's
    :data:`~vehrecon_jax.detect.stereo_detector.CLUSTER_FEATURES`); the verifier reads its own
    subset of them by name. Detections without features (other sources) pass unchanged."""
    if names is None:
        # imported here: the stereo detector pulls in OpenCV, which a verifier of another
        # detector's features does not need
        from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES as names
    columns = feature_columns(verifier, names)
    kept = []
    for detection in detections:
        if not detection.features:
            kept.append(detection)
            continue
        row = cluster_features(detection, names)[columns]
        probability = float(verifier.probability(row[None])[0])
        if probability >= verifier.threshold:
            kept.append(dataclasses.replace(detection, score=probability))
    return sorted(kept, key=lambda d: -d.score)
