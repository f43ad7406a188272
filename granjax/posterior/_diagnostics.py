"""Convergence diagnostics of several chains: split R-hat and the effective sample size, in NumPy.

Both follow Gelman et al., Bayesian Data Analysis (3rd ed., 2013), Sec. 11.4-11.5, as Stan
computes them. Each chain is split into halves, so that a chain whose first half differs from
its second counts as two chains that disagree. With W the mean within-half variance, B/n the
variance of the half means and n the draws per half,

    var+ = (n - 1)/n W + B/n,    R-hat = (var+ / W)^(1/2),

which tends to 1 from above as the chains forget their starts. The effective sample size is
M n / tau, tau = 1 + 2 sum_t rho_t, with the autocorrelations rho_t = 1 - (W - C_t)/var+ (C_t
the mean autocovariance at lag t over the halves) summed by Geyer's initial monotone sequence:
pairs rho_2t + rho_2t+1 while positive, made non-increasing. ESS can exceed the number of draws
where successive draws are anticorrelated, as NUTS's often are.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["effective_sample_size", "split_rhat"]


def _halves(draws) -> np.ndarray:
    """(chains, samples, ...) -> (2 chains, samples // 2, ...): each chain split in two (the middle draw of
    an odd count dropped)."""
    draws = np.asarray(draws, np.float64)
    if draws.ndim < 2 or draws.shape[1] < 4:
        raise ValueError(f"draws must be (chains, samples[, ...]) with at least 4 samples, not shape {draws.shape}")
    half = draws.shape[1] // 2
    return np.concatenate([draws[:, :half], draws[:, draws.shape[1] - half:]], axis=0)


def split_rhat(draws) -> np.ndarray:
    """Split R-hat of each quantity (BDA3, Eq. 11.4, on half chains).

    **Arguments:** ``draws``, an array (chains, samples) or (chains, samples, k); one chain
    will do, its halves are compared.

    **Returns:** R-hat, of shape () or (k,); NaN where every draw is the same.
    """
    halves = _halves(draws)
    n = halves.shape[1]
    within = halves.var(axis=1, ddof=1).mean(axis=0)
    between = n * halves.mean(axis=1).var(axis=0, ddof=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(((n - 1) / n * within + between / n) / within)


def effective_sample_size(draws) -> np.ndarray:
    """The effective sample size of each quantity (BDA3, Sec. 11.5, on half chains, as Stan computes it).

    **Arguments:** ``draws``, an array (chains, samples) or (chains, samples, k).

    **Returns:** ESS, of shape () or (k,); 0 where every draw is the same.
    """
    halves = _halves(draws)
    flat = halves.reshape(halves.shape[0], halves.shape[1], -1)
    ess = np.array([_one(flat[:, :, j]) for j in range(flat.shape[2])])
    return ess.reshape(halves.shape[2:])


def _one(chains):
    m, n = chains.shape
    centred = chains - chains.mean(axis=1, keepdims=True)
    size = 1 << (2 * n - 1).bit_length()
    spectrum = np.fft.rfft(centred, n=size, axis=1)
    # Autocovariance at lags 0..n-1, divided by n (the biased estimate, as Stan's), averaged over chains.
    covariance = (np.fft.irfft(spectrum * np.conj(spectrum), n=size, axis=1)[:, :n] / n).mean(axis=0)
    within = covariance[0] * n / (n - 1)
    plus = within * (n - 1) / n + (chains.mean(axis=1).var(ddof=1) if m > 1 else 0.0)
    if not (within > 0 and math.isfinite(plus)):
        return 0.0
    rho = 1 - (within - covariance) / plus
    rho[0] = 1.0
    # Geyer's initial positive sequence: pairs of autocorrelations while their sum stays positive.
    kept = np.zeros(n)
    kept[0], kept[1] = rho[0], rho[1]
    t = 1
    even, odd = rho[0], rho[1]
    while t < n - 4 and even + odd > 0:
        even, odd = rho[t + 1], rho[t + 2]
        if even + odd >= 0:
            kept[t + 1], kept[t + 2] = even, odd
        t += 2
    last = t
    if even > 0:  # Stan's improvement: the first even term of the pair that ended the sequence
        kept[last + 1] = even
    # ... made monotone: no pair larger than the one before it.
    for t in range(1, last - 2, 2):
        if kept[t + 1] + kept[t + 2] > kept[t - 1] + kept[t]:
            kept[t + 1] = kept[t + 2] = (kept[t - 1] + kept[t]) / 2
    tau = -1 + 2 * kept[:last].sum() + kept[last + 1]
    total = m * n
    # Stan's cap: an anticorrelated chain cannot claim more than M n log10(M n) effective draws.
    return total / max(tau, 1 / math.log10(total))
