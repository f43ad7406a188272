"""The exact posterior of (eps, a) on a grid: the reference the sampler's draws are checked against.

With two parameters the posterior is cheap to tabulate. On (u, v) = (logit eps, ln a), under
the default prior (eps uniform on (0, 1), ln a uniform on [ln 1e-3, ln 1e3]), the density is

    p(u, v) ~ exp(-chi^2(eps, a) / 2) eps (1 - eps)    on the prior's box, 0 outside,

eps (1 - eps) = d eps / du being the Jacobian of the uniform prior on eps (ln a's prior is uniform
in v already). chi^2 comes from granjax.mu directly, vmapped over the grid: nothing of
granjax.fit.Problem, granjax.posterior or the sampler is used. The grid is found by zooming
(twice) onto where ln p lies within `DEPTH` of its maximum, then tabulated at ``size`` x ``size``
points; marginals, quantiles, means and covariances are trapezoid sums over it. ``grid_error``
compares a table with one at twice the spacing, the reference's own error.
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

import granjax

A_BOUNDS = (math.log(1e-3), math.log(1e3))
U_RANGE = (-10.0, 25.0)
DEPTH = 32.0
"""ln p below its maximum by more than this carries < 1e-13 of the mass: outside the table."""
CHUNK = 16384


def _one(u, v, N, mu, sigma, nu, nu_max):
    eps, a = jax.nn.sigmoid(u), jnp.exp(v)
    r = (granjax.mu(N, jnp.full(N.shape, eps), jnp.full(N.shape, a), nu, nu_max) - mu) / sigma
    return -0.5 * (r @ r) + jax.nn.log_sigmoid(u) + jax.nn.log_sigmoid(-u)


# The data are arguments, not constants: data sets of one size share one compiled table.
_batch = jax.jit(jax.vmap(_one, in_axes=(0, 0, None, None, None, None, None)))


def _log_density(dataset):
    arrays = tuple(jnp.asarray(x, jnp.float64) for x in (dataset.N, dataset.mu, dataset.mu_err, dataset.nu))
    nu_max = jnp.asarray(float(dataset.nu_max), jnp.float64)
    return lambda u, v: _batch(jnp.asarray(u), jnp.asarray(v), *arrays, nu_max)


def _table(density, u, v):
    U, V = np.meshgrid(u, v, indexing="ij")
    flat_u, flat_v = U.ravel(), V.ravel()
    out = np.concatenate([np.asarray(density(flat_u[s:s + CHUNK], flat_v[s:s + CHUNK]))
                          for s in range(0, len(flat_u), CHUNK)])
    out = np.where(np.isfinite(out), out, -np.inf)
    return out.reshape(U.shape)


def _box(u, v, table):
    inside = table > table.max() - DEPTH
    rows, columns = np.flatnonzero(inside.any(axis=1)), np.flatnonzero(inside.any(axis=0))
    du, dv = u[1] - u[0], v[1] - v[0]
    return ((max(u[rows[0]] - du, U_RANGE[0]), min(u[rows[-1]] + du, U_RANGE[1])),
            (max(v[columns[0]] - dv, A_BOUNDS[0]), min(v[columns[-1]] + dv, A_BOUNDS[1])))


def _trapezoid(x):
    weights = np.full(len(x), x[1] - x[0])
    weights[[0, -1]] /= 2
    return weights


@dataclasses.dataclass(frozen=True)
class Exact:
    """The tabulated posterior: u, v axes, the normalised density on them, and what follows from it."""

    u: np.ndarray
    v: np.ndarray
    density: np.ndarray

    def _marginal(self, name):
        if name == "eps":
            return self.u, self.density @ _trapezoid(self.v)
        return self.v, _trapezoid(self.u) @ self.density

    def _cdf(self, name):
        x, p = self._marginal(name)
        steps = np.diff(x) * (p[1:] + p[:-1]) / 2
        return x, p, np.concatenate([[0.0], np.cumsum(steps)])

    def quantile(self, name, q):
        """The ``q`` quantile of eps or a (natural units)."""
        x, p, cdf = self._cdf(name)
        # Inside a cell the density is linear, the CDF quadratic: solve for the point, not interpolate the CDF.
        k = int(np.clip(np.searchsorted(cdf, q) - 1, 0, len(x) - 2))
        p0, slope, rest = p[k], (p[k + 1] - p[k]) / (x[k + 1] - x[k]), q - cdf[k]
        # p0 t + slope t^2 / 2 = rest, in the form that needs no division by the slope.
        point = x[k] + 2 * rest / (p0 + math.sqrt(max(p0 * p0 + 2 * slope * rest, 0.0)))
        return float(jax.nn.sigmoid(point)) if name == "eps" else math.exp(point)

    def density_at(self, name, value):
        """The marginal density of eps or a at ``value`` (natural units)."""
        x, p = self._marginal(name)
        if name == "eps":
            u = math.log(value) - math.log1p(-value)
            return float(np.interp(u, x, p)) / (value * (1 - value))
        return float(np.interp(math.log(value), x, p)) / value

    @property
    def natural(self):
        U, V = np.meshgrid(self.u, self.v, indexing="ij")
        return np.asarray(jax.nn.sigmoid(U)), np.exp(V)

    @property
    def weights(self):
        return self.density * np.outer(_trapezoid(self.u), _trapezoid(self.v))

    @property
    def mean(self):
        eps, a = self.natural
        w = self.weights
        return np.array([np.sum(w * eps), np.sum(w * a)])

    @property
    def covariance(self):
        eps, a = self.natural
        w = self.weights
        d = [eps - np.sum(w * eps), a - np.sum(w * a)]
        return np.array([[np.sum(w * d[i] * d[j]) for j in range(2)] for i in range(2)])


def exact(dataset, size=400):
    """The exact posterior of ``dataset`` (a BagnoldData with mu_err) under the default prior, on a grid."""
    density = _log_density(dataset)
    u, v = np.linspace(*U_RANGE, 281), np.linspace(*A_BOUNDS, 281)
    for _ in range(2):
        (u_low, u_high), (v_low, v_high) = _box(u, v, _table(density, u, v))
        u, v = np.linspace(u_low, u_high, 161), np.linspace(v_low, v_high, 161)
    (u_low, u_high), (v_low, v_high) = _box(u, v, _table(density, u, v))
    u, v = np.linspace(u_low, u_high, size), np.linspace(v_low, v_high, size)
    table = _table(density, u, v)
    p = np.exp(table - table.max())
    p /= _trapezoid(u) @ p @ _trapezoid(v)
    return Exact(u, v, p)


def grid_error(dataset, name, q, size=400):
    """|quantile on a size x size table - on a (size // 2) x (size // 2) one|: the reference's own error, at most."""
    return abs(exact(dataset, size).quantile(name, q) - exact(dataset, size // 2).quantile(name, q))
