"""Intervals for the metrics and paired tests between two runs on the same episodes.

* Rates (SR, CR, TR) get Wilson score intervals: exact enough at n = 500 and, unlike the normal approximation,
  never outside [0, 1] near a rate of 0 or 1 (Wilson, JASA 1927).
* The other metrics (NT, PL, MP, FF) get percentile bootstrap intervals over episodes: each resample draws the
  episodes with replacement and recomputes the metric exactly as `crowdzoo.eval.metrics.aggregate` does (means
  over successes, pooled step fractions), so the interval respects each metric's own definition (Efron and
  Tibshirani, "An Introduction to the Bootstrap", 1993, ch. 13).
* The social-navigation metrics (`crowdzoo.eval.social`), where the records carry them, are means of per-episode
  values over the episodes that define them: bootstrap intervals too, except the rate failure_to_progress
  (Wilson, over the episodes).
* Two runs on the same episodes are compared pairwise: success with the exact McNemar test (a two-sided binomial
  test on the discordant episodes; McNemar, Psychometrika 1947), the other metrics with a paired bootstrap of the
  difference, episodes resampled together in both runs.

Everything is deterministic: the bootstrap draws from a fixed seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from crowdzoo.eval.metrics import METRICS, EpisodeRecord

RATES = ("SR", "CR", "TR")
"""Metrics that are a fraction of episodes: Wilson intervals."""
BOOTSTRAP_SAMPLES = 2000
"""Bootstrap resamples per interval."""
BOOTSTRAP_SEED = 0
"""Seed of the bootstrap's resampling (intervals are reproducible)."""
Z95 = 1.959963984540054
"""The 97.5 % quantile of the standard normal: two-sided 95 % intervals."""


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of k successes in n trials (two-sided, 95 % by default)."""
    if n <= 0:
        raise ValueError(f"a rate needs at least one trial, got n = {n}")
    if not 0 <= k <= n:
        raise ValueError(f"k must lie in [0, n = {n}], got {k}")
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


class _Columns:
    """The per-episode columns the metrics read, as arrays (index i = record i)."""

    def __init__(self, records: Sequence):
        rec = [r if isinstance(r, dict) else _as_dict(r) for r in records]
        if not rec:
            raise ValueError("no episodes")
        self.n = len(rec)
        self.outcome = np.array([r["outcome"] for r in rec])
        self.success = self.outcome == "success"
        self.collision = self.outcome == "collision"
        self.time = np.array([r["time"] for r in rec], np.float64)
        self.path = np.array([r["path_length"] for r in rec], np.float64)
        md = [r["min_distance"] for r in rec]
        self.min_distance = np.array([np.nan if d is None else d for d in md], np.float64)
        self.seen = np.isfinite(self.min_distance)
        self.steps = np.array([r["steps"] for r in rec], np.float64)
        self.stopped = np.array([r["stopped_steps"] for r in rec], np.float64)
        from crowdzoo.eval.social import social_values

        self.social = social_values(rec) or {}
        """Social metric -> its per-episode values (n,), NaN where undefined; {} without them."""

    def metrics(self, idx: np.ndarray) -> dict[str, np.ndarray]:
        """Every metric for each row of the index matrix `idx` (R, n) of episode indices: (R,) arrays."""
        def masked_mean(values, mask):
            w = mask[idx].astype(np.float64)
            num = (np.where(mask, values, 0.0)[idx] * w).sum(axis=1)
            den = w.sum(axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                return np.where(den > 0, num / den, np.nan)

        n = idx.shape[1]
        steps = self.steps[idx].sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            ff = np.where(steps > 0, self.stopped[idx].sum(axis=1) / steps, np.nan)
        return {
            "SR": self.success[idx].sum(axis=1) / n,
            "CR": self.collision[idx].sum(axis=1) / n,
            "TR": (~self.success & ~self.collision)[idx].sum(axis=1) / n,
            "NT": masked_mean(self.time, self.success),
            "PL": masked_mean(self.path, self.success),
            "MP": masked_mean(self.min_distance, self.seen),
            "FF": ff,
        } | {k: masked_mean(np.nan_to_num(v), np.isfinite(v)) for k, v in self.social.items()}


def _as_dict(r: EpisodeRecord) -> dict:
    return r.to_json()


def _resamples(n: int, samples: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, n, size=(samples, n))


def _percentile_interval(values: np.ndarray) -> list[float] | None:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    lo, hi = np.percentile(values, [2.5, 97.5])
    return [float(lo), float(hi)]


def confidence_intervals(records: Sequence, *, samples: int = BOOTSTRAP_SAMPLES,
                         seed: int = BOOTSTRAP_SEED) -> dict[str, list[float] | None]:
    """95 % intervals of every metric of `records` (`EpisodeRecord`s or their JSON dicts): {"SR": [lo, hi], ...};
    None where the metric is undefined (e.g. NT with no success). With social metrics in the records (every
    record's ``social``), their intervals follow HiCrowd's seven, under the same keys as `aggregate` gives."""
    cols = _Columns(records)
    out: dict[str, list[float] | None] = {}
    counts = {"SR": int(cols.success.sum()), "CR": int(cols.collision.sum())}
    counts["TR"] = cols.n - counts["SR"] - counts["CR"]
    for k in RATES:
        out[k] = list(wilson(counts[k], cols.n))
    boot = cols.metrics(_resamples(cols.n, samples, seed))
    for k in METRICS:
        if k not in RATES:
            out[k] = _percentile_interval(boot[k])
    from crowdzoo.eval.social import SOCIAL_METRICS

    kinds = {m.name: m.kind for m in SOCIAL_METRICS}
    for k, v in cols.social.items():
        defined = v[np.isfinite(v)]
        if kinds[k] == "rate":
            out[k] = list(wilson(int(defined.sum()), defined.size)) if defined.size else None
        else:
            out[k] = _percentile_interval(boot[k])
    return out


def mcnemar_exact(a_success: np.ndarray, b_success: np.ndarray) -> dict:
    """The exact McNemar test of paired binary outcomes: {"a_only", "b_only", "p"} (two-sided p-value)."""
    from scipy.stats import binomtest

    a, b = np.asarray(a_success, bool), np.asarray(b_success, bool)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes must have the same shape, got {a.shape} and {b.shape}")
    a_only, b_only = int(np.sum(a & ~b)), int(np.sum(~a & b))
    p = 1.0 if a_only + b_only == 0 else float(binomtest(a_only, a_only + b_only, 0.5).pvalue)
    return {"a_only": a_only, "b_only": b_only, "p": p}


def _bootstrap_p(d: np.ndarray) -> float:
    """Two-sided bootstrap p-value of "no difference": twice the smaller tail at 0, as (1 + count) / (1 + R) so it
    is never below the resolution of R resamples."""
    r = d.size
    tail = min(np.sum(d <= 0), np.sum(d >= 0))
    return float(min(1.0, 2 * (1 + tail) / (1 + r)))


def paired_comparison(records_a: Sequence, records_b: Sequence, *, samples: int = BOOTSTRAP_SAMPLES,
                      seed: int = BOOTSTRAP_SEED) -> dict[str, dict]:
    """Compare two runs on the same episodes, metric by metric: {metric: {"a", "b", "diff", "ci95", "p", ...}}.

    `diff` is b − a. SR carries the exact McNemar test; every metric carries the paired bootstrap interval of the
    difference and its two-sided bootstrap p-value (`_bootstrap_p`). The records must be of the
    same episodes in the same order (checked by name when the records carry one).
    """
    ra, rb = list(records_a), list(records_b)
    if len(ra) != len(rb):
        raise ValueError(f"the runs cover {len(ra)} and {len(rb)} episodes; a paired test needs the same episodes")
    names_a = [(r if isinstance(r, dict) else _as_dict(r)).get("episode") for r in ra]
    names_b = [(r if isinstance(r, dict) else _as_dict(r)).get("episode") for r in rb]
    if names_a != names_b:
        first = next(i for i, (x, y) in enumerate(zip(names_a, names_b)) if x != y)
        raise ValueError(f"the runs differ at record {first} ({names_a[first]!r} against {names_b[first]!r}); a "
                         "paired test needs the same episodes in the same order")
    ca, cb = _Columns(ra), _Columns(rb)
    full = np.arange(ca.n)[None]
    point_a, point_b = ca.metrics(full), cb.metrics(full)
    idx = _resamples(ca.n, samples, seed)
    boot_a, boot_b = ca.metrics(idx), cb.metrics(idx)
    out = {}
    for k in METRICS:
        a, b = float(point_a[k][0]), float(point_b[k][0])
        d = boot_b[k] - boot_a[k]
        d = d[np.isfinite(d)]
        row = {"a": a, "b": b, "diff": b - a, "ci95": _percentile_interval(d),
               "p": None if d.size == 0 else _bootstrap_p(d)}
        out[k] = row
    out["SR"]["mcnemar"] = mcnemar_exact(ca.success, cb.success)
    out["SR"]["p"] = out["SR"]["mcnemar"]["p"]
    return out


def format_comparison(comparison: dict, name_a: str, name_b: str) -> str:
    """A markdown table of `paired_comparison`: metric, both values, the difference with its interval, p."""
    lines = [f"| metric | {name_a} | {name_b} | {name_b} − {name_a} (95 % CI) | p |", "|---|---:|---:|---:|---:|"]
    for k in METRICS:
        row = comparison[k]
        fmt = "{:.3f}" if k in RATES or k == "FF" else "{:.2f}"

        def f(v):
            return "–" if v is None or not math.isfinite(v) else fmt.format(v)

        ci = row["ci95"]
        ci_text = "" if ci is None else f" [{f(ci[0])}, {f(ci[1])}]"
        test = " (McNemar)" if "mcnemar" in row else ""
        p = "–" if row["p"] is None else f"{row['p']:.3g}{test}"
        lines.append(f"| {k} | {f(row['a'])} | {f(row['b'])} | {f(row['diff'])}{ci_text} | {p} |")
    if "mcnemar" in comparison["SR"]:
        m = comparison["SR"]["mcnemar"]
        lines.append(f"\nepisodes that only {name_a} solved: {m['a_only']}; only {name_b}: {m['b_only']}")
    return "\n".join(lines)
