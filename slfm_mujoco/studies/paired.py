"""Interval estimates of a study's tables: the bootstrap of a mean or median, paired tests.

The bootstrap is the percentile bootstrap (Efron 1979): ``n_boot`` resamples of the values
with replacement, drawn from ``numpy.random.default_rng(seed)``, and the 2.5 % and 97.5 %
quantiles of the statistic over them; a fixed seed makes a table reproducible. The paired
difference of two controllers is taken sample by sample on the plants both finished (the
same seed and index are the same plant for every controller), with the Wilcoxon
signed-rank test of scipy (exact for small sets without ties, two-sided).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy import stats

N_BOOT = 4000
"""Bootstrap resamples of every interval in a study's tables."""


def bootstrap_ci(
    values: Sequence[float],
    statistic: Callable[..., np.ndarray] = np.mean,
    seed: int = 0,
    n_boot: int = N_BOOT,
) -> tuple[float, float]:
    """Percentile-bootstrap 95 % interval of ``statistic`` (``np.mean``, ``np.median``)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("bootstrap_ci needs at least one value")
    boot = statistic(np.random.default_rng(seed).choice(x, size=(n_boot, x.size)), axis=1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return float(lo), float(hi)


def wilcoxon_p(diff: Sequence[float]) -> float:
    """Two-sided Wilcoxon signed-rank p of the differences (1.0 if all are zero)."""
    d = np.asarray(diff, dtype=float)
    return float(stats.wilcoxon(d).pvalue) if np.any(d != 0) else 1.0


def paired_difference(
    base: Sequence[float | None], other: Sequence[float | None], seed: int = 1
) -> dict | None:
    """``other − base`` on the samples where both are finite: mean, 95 % interval, p.

    ``base`` and ``other`` are per-sample values [rad] of the same plants, in sample order
    (None for a run that did not finish); None if fewer than 2 pairs remain.
    """
    a = np.array([np.nan if v is None else v for v in base], dtype=float)
    b = np.array([np.nan if v is None else v for v in other], dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired sets differ in size: {a.size} and {b.size}")
    both = np.isfinite(a) & np.isfinite(b)
    diff = b[both] - a[both]
    if diff.size < 2:
        return None
    return {
        "n": int(diff.size),
        "mean": float(diff.mean()),
        "ci95": list(bootstrap_ci(diff, seed=seed)),
        "wilcoxon_p": wilcoxon_p(diff),
        "base_better_in": int(np.sum(diff > 0)),
    }
