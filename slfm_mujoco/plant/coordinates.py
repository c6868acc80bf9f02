"""The paper's state coordinates and the joint coordinates of the MJCF model.

Joint coordinates (eq. 7): η = (θ, α, θ̇, α̇), hub angle θ and link deflection α [rad].
Paper coordinates (eq. 8): x = (x1, x2, x3, x4) = (θ + α, θ̇ + α̇, α, α̇); x1 = y is the
tip angle, the tracked output.
"""

from __future__ import annotations

import numpy as np

JOINT_TO_PAPER = np.array(
    [
        [1.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 1.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
"""x = JOINT_TO_PAPER @ η (eq. 8)."""

PAPER_TO_JOINT = np.linalg.inv(JOINT_TO_PAPER)
"""η = PAPER_TO_JOINT @ x."""


def joint_to_paper(eta: np.ndarray) -> np.ndarray:
    """Map joint coordinates (θ, α, θ̇, α̇) [rad, rad/s] to x (eq. 8); works on (4, ...) arrays."""
    return np.tensordot(JOINT_TO_PAPER, np.asarray(eta, dtype=float), axes=1)


def paper_to_joint(x: np.ndarray) -> np.ndarray:
    """Map x = (θ+α, θ̇+α̇, α, α̇) to (θ, α, θ̇, α̇); works on (4, ...) arrays."""
    x = np.asarray(x, dtype=float)
    return np.stack([x[0] - x[2], x[2], x[1] - x[3], x[3]])
