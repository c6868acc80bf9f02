"""Gaussian radial basis functions (eqs. 14-16), compiled."""

from __future__ import annotations

import numpy as np

from slfm_mujoco.jit import njit


@njit
def rbf_into(inputs, centers, width: float, out) -> None:
    """out[j] = φ_j(X) = exp(−‖X − μ_j‖² / η²) (eq. 16) for one input X.

    Args:
        inputs: X, shape (m,).
        centers: μ_j as rows, shape (ι, m).
        width: η > 0, in the units of X.
        out: Φ(X), shape (ι,), written.
    """
    scale = width * width
    for j in range(centers.shape[0]):
        dist = 0.0
        for i in range(inputs.size):
            d = centers[j, i] - inputs[i]
            dist += d * d
        out[j] = np.exp(-dist / scale)


def rbf_vector(inputs: np.ndarray, centers: np.ndarray, width: float) -> np.ndarray:
    """Φ(X) of :func:`rbf_into` for inputs X (m,) or (B, m) and centers (ι, m): (ι,) or (B, ι)."""
    x = np.atleast_2d(np.asarray(inputs, dtype=float))
    c = np.ascontiguousarray(centers, dtype=float)
    out = np.empty((x.shape[0], c.shape[0]))
    for b in range(x.shape[0]):
        rbf_into(np.ascontiguousarray(x[b]), c, float(width), out[b])
    return out if np.ndim(inputs) > 1 else out[0]
