"""Paired comparisons of strategies on common seeds (numpy and scipy only, no I/O).

Every strategy of a campaign runs the same seeds, so the difference of two strategies' stopping
distances seed by seed removes the tribology's variance that both share. :func:`compare` gives,
per scenario and strategy against a reference: n (the seeds both ran), the mean and sd of the
differences, 95 % intervals (Student t, and a paired bootstrap that resamples seeds), wins, ties
and losses (a win: the strategy stops shorter by more than the tie tolerance), the sign test of
wins against losses, its Holm-adjusted p over every comparison of the campaign (the family), and
with a margin the equivalence verdict of two one-sided t-tests (TOST). :func:`rank_probabilities`
gives how often each strategy takes each rank of the mean stop over bootstrap resamples of the
seeds; :func:`wilson` the Wilson interval of a share.
"""
from __future__ import annotations

import math

import numpy as np

CONFIDENCE = 0.95
TIE_M = 0.001
"""Two stops within this distance [m] of each other are a tie in the win/tie/loss count."""
RESAMPLES = 9999
RANK_RESAMPLES = 2000
SEED = 0
"""The bootstraps' random seed: a summary recomputed from the same rows is the same."""


def wilson(k: int, n: int, confidence: float = CONFIDENCE) -> list[float] | None:
    """The Wilson score interval ``[low, high]`` of the share ``k / n``; None for ``n = 0``."""
    from scipy.stats import binomtest

    if n == 0:
        return None
    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return [float(ci.low), float(ci.high)]


def holm(pvalues) -> list[float]:
    """Holm's step-down adjustment of ``pvalues`` (family-wise error), in their order."""
    p = np.asarray(pvalues, dtype=float)
    order = np.argsort(p, kind="stable")
    scaled = p[order] * (p.size - np.arange(p.size))
    adjusted = np.empty_like(p)
    adjusted[order] = np.minimum(np.maximum.accumulate(scaled), 1.0)
    return adjusted.tolist()


def t_interval(diff, confidence: float = CONFIDENCE) -> list[float] | None:
    """The Student t interval of the mean of ``diff``; None below two values."""
    from scipy.stats import t

    diff = np.asarray(diff, dtype=float)
    if diff.size < 2:
        return None
    half = t.ppf(0.5 + confidence / 2, diff.size - 1) * diff.std(ddof=1) / math.sqrt(diff.size)
    return [float(diff.mean() - half), float(diff.mean() + half)]


def bootstrap_interval(x, y, confidence: float = CONFIDENCE, resamples: int = RESAMPLES,
                       seed: int = SEED) -> list[float] | None:
    """The BCa bootstrap interval of ``mean(x - y)``, resampling the pairs (seeds)."""
    from scipy.stats import bootstrap

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 2:
        return None
    d = x - y
    if np.ptp(d) == 0:  # every resample has the same mean (BCa is undefined)
        return [float(d[0]), float(d[0])]
    res = bootstrap((x, y), lambda a, b, axis: np.mean(a - b, axis=axis), paired=True,
                    vectorized=True, confidence_level=confidence, n_resamples=resamples,
                    batch=1000, rng=np.random.default_rng(seed))
    return [float(res.confidence_interval.low), float(res.confidence_interval.high)]


def sign_test(wins: int, losses: int) -> float:
    """Two-sided sign test of wins against losses (ties left out); 1 without either."""
    from scipy.stats import binomtest

    n = wins + losses
    return 1.0 if n == 0 else float(binomtest(wins, n, 0.5).pvalue)


def tost(diff, margin: float) -> float:
    """The p of two one-sided t-tests that the mean of ``diff`` lies inside ``(-margin,
    margin)``: the larger of the two one-sided p."""
    from scipy.stats import t

    diff = np.asarray(diff, dtype=float)
    n, mean = diff.size, float(diff.mean())
    se = float(diff.std(ddof=1)) / math.sqrt(n) if n > 1 else 0.0
    if se == 0:
        return 0.0 if abs(mean) < margin else 1.0
    lower = t.sf((mean + margin) / se, n - 1)  # H0: mean <= -margin
    upper = t.cdf((mean - margin) / se, n - 1)  # H0: mean >= margin
    return float(max(lower, upper))


def verdict(ci: list[float] | None, p_tost: float, margin: float,
            alpha: float = 1 - CONFIDENCE) -> str:
    """``equivalent`` (TOST p < alpha), ``shorter`` or ``longer`` by more than the margin (the
    whole interval beyond it), else ``inconclusive``."""
    if p_tost < alpha:
        return "equivalent"
    if ci is not None and ci[1] < -margin:
        return "shorter"
    if ci is not None and ci[0] > margin:
        return "longer"
    return "inconclusive"


def pair(x, y, tie_m: float = TIE_M, margin: float | None = None,
         bootstrap: bool = True) -> dict:
    """The paired figures of ``x - y`` (a strategy's stops against the reference's, seed by
    seed). The Holm-adjusted p is the family's: see :func:`compare`."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    d = x - y
    wins, losses = int((d < -tie_m).sum()), int((d > tie_m).sum())
    ci = t_interval(d)
    row = {"n": int(d.size), "mean_diff_m": float(d.mean()) if d.size else None,
           "sd_m": float(d.std(ddof=1)) if d.size > 1 else None, "ci95_m": ci,
           "ci95_half_width_m": None if ci is None else (ci[1] - ci[0]) / 2,
           "bootstrap_ci95_m": bootstrap_interval(x, y) if bootstrap else None,
           "wins": wins, "ties": int(d.size) - wins - losses, "losses": losses,
           "sign_test_p": sign_test(wins, losses)}
    if margin is not None and d.size:
        row["margin_m"] = margin
        row["tost_p"] = tost(d, margin)
        row["equivalence"] = verdict(ci, row["tost_p"], margin)
    return row


def common(df, scenario: str, strategies: list[str], column: str):
    """The seeds every one of ``strategies`` ran in ``scenario`` and their ``column`` as an
    array ``(seeds, strategies)``, from a campaign's rows (one per run)."""
    rows = df[(df["scenario"] == scenario) & df["strategy"].isin(strategies)]
    wide = rows.pivot_table(index="seed", columns="strategy", values=column, aggfunc="first")
    wide = wide.reindex(columns=strategies).dropna()
    return wide.index.to_numpy(), wide.to_numpy(dtype=float)


def compare(df, order: list[tuple[str, str]], reference: str, column: str,
            tie_m: float = TIE_M, margin: float | None = None,
            bootstrap: bool = True) -> list[dict]:
    """Every strategy of each scenario (in ``order``) against ``reference`` on the seeds both
    ran; ``sign_test_p_holm`` is adjusted over all of them."""
    out = []
    for scenario, strategy in order:
        if strategy == reference or (scenario, reference) not in order:
            continue
        _, v = common(df, scenario, [strategy, reference], column)
        row = {"scenario": scenario, "strategy": strategy, "reference": reference,
               **pair(v[:, 0], v[:, 1], tie_m, margin, bootstrap)}
        row["tie_m"] = tie_m
        out.append(row)
    for row, p in zip(out, holm([r["sign_test_p"] for r in out]), strict=True):
        row["sign_test_p_holm"] = p
    return out


def rank_probabilities(values, resamples: int = RANK_RESAMPLES, seed: int = SEED):
    """``p[i, k]``: the share of bootstrap resamples of the rows (seeds) of ``values`` (seeds x
    strategies) in which strategy ``i`` has rank ``k + 1`` by its mean (1: the shortest; equal
    means share the better rank)."""
    from scipy.stats import rankdata

    values = np.asarray(values, dtype=float)
    n, m = values.shape
    rng = np.random.default_rng(seed)
    means = rng.multinomial(n, np.full(n, 1 / n), size=resamples) @ values / n
    ranks = rankdata(means, method="min", axis=1).astype(int) - 1
    counts = np.zeros((m, m))
    for i in range(m):
        counts[i] = np.bincount(ranks[:, i], minlength=m)
    return counts / resamples
