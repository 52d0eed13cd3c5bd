"""ASM learning: PCA over annotated exemplars and per-type modes (paper, "Subcategory-aware shape
prior", Eq. ASM and Eq. ASMModeLearning).

Exemplar keypoints (N, K, 3) are stacked into vectors of length 3K. With the mean ``m`` and the
centred data matrix ``D`` (N x 3K), the eigen-decomposition of the sample covariance
``D^T D / (N - 1)`` gives unit eigenvectors ``e_s`` and eigenvalues ``sigma_s^2`` (computed by
the SVD of ``D``; at most N - 1 are non-zero). A shape is ``M(gamma) = m + sum_s gamma_s sigma_s
e_s`` with gamma in standard deviations (docs/conventions.md).

Type modes: with ``A = [sigma_1 e_1, ..., sigma_n e_n]`` (3K x n) and the mean shape ``m^tau`` of
the exemplars of type tau, ``gamma^tau = (A^T A)^-1 A^T (m^tau - m)`` (least squares).

This module is NumPy (float64): learning runs once, offline; the learned arrays go into the
:class:`~vehrecon_jax.shape.model.ShapeModel` pytree for the jitted consumers.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class AsmFit:
    """A learned ASM with all non-degenerate components.

    mean: (K, 3); components: (S, K, 3) unit eigenvectors e_s; sigmas: (S,) sqrt eigenvalues,
    descending; type_names: (T,) names; type_means: (T, K, 3) mean shape m^tau per type;
    type_counts: (T,) exemplars per type.
    """

    mean: np.ndarray
    components: np.ndarray
    sigmas: np.ndarray
    type_names: tuple[str, ...]
    type_means: np.ndarray
    type_counts: np.ndarray

    @property
    def n_components(self) -> int:
        return len(self.sigmas)

    def basis(self, n_components: int | None = None) -> np.ndarray:
        """(n, K, 3) pre-scaled basis ``sigma_s e_s`` of the first n components."""
        n = self.n_components if n_components is None else n_components
        return self.components[:n] * self.sigmas[:n, None, None]

    def type_modes(self, n_components: int | None = None) -> np.ndarray:
        """(T, n) gamma^tau by Eq. ASMModeLearning for the first n components."""
        return type_modes(self.mean, self.basis(n_components), self.type_means)


def learn_asm(
    exemplars: np.ndarray,
    labels: list[str] | tuple[str, ...],
    type_names: tuple[str, ...] | None = None,
    rel_tol: float = 1e-9,
) -> AsmFit:
    """PCA of (N, K, 3) exemplars with their N type labels.

    ``type_names`` fixes the order of the types (default: order of first appearance); types
    without exemplars are dropped. Components whose eigenvalue is below ``rel_tol`` times the
    largest are dropped (they carry no variance).
    """
    x = np.asarray(exemplars, dtype=np.float64)
    if x.ndim != 3 or x.shape[2] != 3:
        raise ValueError(f"exemplars must be (N, K, 3), got {x.shape}")
    n, k, _ = x.shape
    if len(labels) != n:
        raise ValueError(f"{len(labels)} labels for {n} exemplars")
    if n < 2:
        raise ValueError("PCA needs at least two exemplars")
    flat = x.reshape(n, 3 * k)
    mean = flat.mean(axis=0)
    centred = flat - mean
    _, singular, vt = np.linalg.svd(centred, full_matrices=False)
    eigenvalues = singular**2 / (n - 1)
    keep = eigenvalues > rel_tol * max(eigenvalues[0], 1e-30)
    sigmas = np.sqrt(eigenvalues[keep])
    components = vt[keep].reshape(-1, k, 3)
    if type_names is None:
        type_names = tuple(dict.fromkeys(labels))
    labels_arr = np.asarray(labels)
    present = tuple(t for t in type_names if np.any(labels_arr == t))
    type_means = np.stack([x[labels_arr == t].mean(axis=0) for t in present])
    counts = np.array([int(np.sum(labels_arr == t)) for t in present])
    return AsmFit(mean.reshape(k, 3), components, sigmas, present, type_means, counts)


def type_modes(mean: np.ndarray, basis: np.ndarray, type_means: np.ndarray) -> np.ndarray:
    """(T, n) ``gamma^tau = (A^T A)^-1 A^T (m^tau - m)``, ``A`` the (3K, n) stacked ``basis``."""
    a = np.asarray(basis, dtype=np.float64).reshape(len(basis), -1).T
    rhs = (np.asarray(type_means, np.float64) - np.asarray(mean, np.float64)).reshape(
        len(type_means), -1
    )
    return np.linalg.solve(a.T @ a, a.T @ rhs.T).T


def project(mean: np.ndarray, basis: np.ndarray, shapes: np.ndarray) -> np.ndarray:
    """(..., n) least-squares coefficients gamma of (..., K, 3) shapes in the given basis."""
    a = np.asarray(basis, dtype=np.float64).reshape(len(basis), -1).T
    s = np.asarray(shapes, dtype=np.float64)
    rhs = (s - mean).reshape(*s.shape[:-2], -1)
    return np.linalg.solve(a.T @ a, (rhs @ a)[..., None])[..., 0]


def reconstruct(mean: np.ndarray, basis: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """(..., K, 3) ``m + sum_s gamma_s basis_s`` (NumPy twin of ``model.synthesize``)."""
    return np.asarray(mean) + np.tensordot(np.asarray(gamma), np.asarray(basis), axes=(-1, 0))


def keypoint_rmse(a: np.ndarray, b: np.ndarray) -> float:
    """RMS over keypoints of the 3D distance between two (..., K, 3) keypoint sets, in m."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    return float(np.sqrt(np.mean(np.sum(d**2, axis=-1))))


def type_fit_rmse(fit: AsmFit, max_components: int | None = None) -> np.ndarray:
    """(T, n_max) RMSE of fitting the ASM with n = 1..n_max components to each type mean m^tau.

    The paper's figure "RMSE of the ASM fitting to the individual considered vehicle types":
    ``M(gamma^tau)`` (Eq. ASMModeLearning) against ``m^tau``.
    """
    n_max = fit.n_components if max_components is None else min(max_components, fit.n_components)
    out = np.zeros((len(fit.type_names), n_max))
    for n in range(1, n_max + 1):
        basis = fit.basis(n)
        modes = type_modes(fit.mean, basis, fit.type_means)
        for t in range(len(fit.type_names)):
            out[t, n - 1] = keypoint_rmse(reconstruct(fit.mean, basis, modes[t]), fit.type_means[t])
    return out


def heldout_rmse(
    exemplars: np.ndarray, labels: list[str], n_components: tuple[int, ...] = (3, 5, 10)
) -> dict[int, float]:
    """Leave-one-out generalisation: RMSE (m) of reconstructing each exemplar from an ASM learned
    without it (least-squares projection onto n components), pooled over all exemplars.

    For n larger than the components available (N - 2), all available components are used.
    """
    x = np.asarray(exemplars, dtype=np.float64)
    sq = {n: [] for n in n_components}
    for i in range(len(x)):
        rest = np.delete(np.arange(len(x)), i)
        fit = learn_asm(x[rest], [labels[j] for j in rest])
        for n in n_components:
            basis = fit.basis(min(n, fit.n_components))
            gamma = project(fit.mean, basis, x[i])
            sq[n].append(np.mean(np.sum((reconstruct(fit.mean, basis, gamma) - x[i]) ** 2, -1)))
    return {n: float(np.sqrt(np.mean(v))) for n, v in sq.items()}
