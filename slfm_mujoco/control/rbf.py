"""Gaussian radial basis functions (eqs. 14-16)."""

from __future__ import annotations

import numpy as np


def rbf_vector(inputs: np.ndarray, centers: np.ndarray, width: float) -> np.ndarray:
    """Φ(X) with φ_j = exp(−‖X − μ_j‖² / η²) (eq. 16), shape (..., ι).

    Args:
        inputs: X, shape (..., m) (a leading batch axis is optional).
        centers: μ_j as rows, shape (ι, m) or (..., ι, m).
        width: η > 0, in the units of X; a scalar or (..., 1).
    """
    diff = centers - inputs[..., None, :]  # (..., ι, m)
    return np.exp(-np.einsum("...ij,...ij->...i", diff, diff) / np.square(width))
