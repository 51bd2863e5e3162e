"""Probability distributions of varied quantities, drawn by inverse CDF.

Every random quantity of a study is a transform of one uniform variate
``u`` in (0, 1): ``x = dist.ppf(u)``. Sampling (pseudo-random, Latin
hypercube, Sobol, Saltelli) therefore only has to produce points of the unit
hypercube, and Sobol indices can be computed over its coordinates.

``u`` is clipped to ``[U_EPS, 1 - U_EPS]`` before the transform, so a normal
variate never lies further than about 7 standard deviations from its mean;
:meth:`Distribution.support` returns the exact range that results, which the
study checks against each quantity's physical domain.

Kinds offered to study files (:data:`USER_KINDS`):

- ``fixed``: ``value`` (consumes no uniform dimension);
- ``normal``: ``mean``, ``sd``;
- ``truncnormal``: ``mean``, ``sd``, ``low``, ``high`` (normal restricted to
  [low, high]);
- ``uniform``: ``low``, ``high``;
- ``lognormal``: ``median``, ``sigma`` (``ln x`` is normal with mean
  ``ln median`` and standard deviation ``sigma``).

Kinds used internally by the tolerance mapping: ``halfnormal`` (``sd``, the
scale of ``|N(0, sd^2)|``), ``rayleigh`` (``sd``, per-component standard
deviation of a 2-D isotropic normal whose length it is) and ``phase``
(uniform on [0, 2 pi) rad).

Units are those of the quantity the distribution is attached to.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import special, stats

__all__ = [
    "U_EPS",
    "USER_KINDS",
    "KIND_PARAMS",
    "DistributionError",
    "Distribution",
    "clip_unit",
    "ppf_columns",
]

#: Uniform variates are clipped to [U_EPS, 1 - U_EPS] before any transform.
U_EPS = 1e-12

#: Distribution kinds a study file may name.
USER_KINDS: tuple[str, ...] = ("fixed", "normal", "truncnormal", "uniform", "lognormal")

#: Required parameters of each kind, in order.
KIND_PARAMS: dict[str, tuple[str, ...]] = {
    "fixed": ("value",),
    "normal": ("mean", "sd"),
    "truncnormal": ("mean", "sd", "low", "high"),
    "uniform": ("low", "high"),
    "lognormal": ("median", "sigma"),
    "halfnormal": ("sd",),
    "rayleigh": ("sd",),
    "phase": (),
}


class DistributionError(ValueError):
    """Invalid distribution parameters; the message names the parameter."""


def clip_unit(u: np.ndarray) -> np.ndarray:
    """Clip uniform variates into [U_EPS, 1 - U_EPS] (float64)."""
    return np.clip(np.asarray(u, dtype=np.float64), U_EPS, 1.0 - U_EPS)


@dataclass(frozen=True)
class Distribution:
    """One univariate distribution, evaluated by its inverse CDF.

    Construct with :meth:`make`, which validates the parameters.
    """

    kind: str
    params: tuple[tuple[str, float], ...] = field(default=())

    # ----------------------------------------------------------------- build
    @classmethod
    def make(cls, kind: str, **params: float) -> Distribution:
        """Validated distribution of ``kind`` with the given parameters."""
        if kind not in KIND_PARAMS:
            raise DistributionError(f"unknown distribution kind {kind!r}")
        need = KIND_PARAMS[kind]
        for name in need:
            if name not in params:
                raise DistributionError(f"{name}: missing parameter of a {kind} distribution")
        for name in params:
            if name not in need:
                raise DistributionError(f"{name}: not a parameter of a {kind} distribution")
        vals: dict[str, float] = {}
        for name in need:
            v = params[name]
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise DistributionError(f"{name}: must be a finite number, got {v!r}")
            vals[name] = float(v)
        d = cls(kind, tuple((n, vals[n]) for n in need))
        d._validate()
        return d

    def p(self, name: str) -> float:
        """Value of parameter ``name``."""
        return dict(self.params)[name]

    def _validate(self) -> None:
        k = self.kind
        if k in ("normal", "truncnormal", "halfnormal", "rayleigh") and not self.p("sd") > 0:
            raise DistributionError(f"sd: must be > 0, got {self.p('sd')!r}")
        if k in ("uniform", "truncnormal") and not self.p("low") < self.p("high"):
            raise DistributionError(
                f"low: must be below high, got low={self.p('low')!r}, high={self.p('high')!r}"
            )
        if k == "lognormal":
            if not self.p("median") > 0:
                raise DistributionError(f"median: must be > 0, got {self.p('median')!r}")
            if not self.p("sigma") > 0:
                raise DistributionError(f"sigma: must be > 0, got {self.p('sigma')!r}")
        if k == "truncnormal":
            a, b = self._ab()
            mass = special.ndtr(b) - special.ndtr(a)
            if not mass > 1e-9:
                raise DistributionError(
                    "low: the interval [low, high] holds no probability of the normal "
                    f"(mean={self.p('mean')!r}, sd={self.p('sd')!r})"
                )

    def _ab(self) -> tuple[float, float]:
        mu, sd = self.p("mean"), self.p("sd")
        return (self.p("low") - mu) / sd, (self.p("high") - mu) / sd

    # ---------------------------------------------------------------- query
    @property
    def n_dims(self) -> int:
        """Uniform dimensions consumed per draw (0 for ``fixed``, else 1)."""
        return 0 if self.kind == "fixed" else 1

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Inverse CDF at uniform variates ``u`` (clipped by :func:`clip_unit`)."""
        k = self.kind
        if k == "fixed":
            return np.full(np.shape(u), self.p("value"), dtype=np.float64)
        u = clip_unit(u)
        if k in _ELEMENTWISE:
            return _elementwise_ppf(k, u, self.p)
        if k == "truncnormal":
            a, b = self._ab()
            x = stats.truncnorm.ppf(u, a, b, loc=self.p("mean"), scale=self.p("sd"))
            return np.clip(x, self.p("low"), self.p("high"))
        if k == "lognormal":
            return self.p("median") * np.exp(self.p("sigma") * special.ndtri(u))
        raise AssertionError(k)  # pragma: no cover

    def support(self) -> tuple[float, float]:
        """Exact (min, max) of :meth:`ppf` over the clipped unit interval."""
        if self.kind == "fixed":
            v = self.p("value")
            return v, v
        lo, hi = self.ppf(np.array([0.0, 1.0]))
        return float(lo), float(hi)

    def mean(self) -> float:
        """Mean of the distribution (before clipping)."""
        k = self.kind
        if k == "fixed":
            return self.p("value")
        if k == "normal":
            return self.p("mean")
        if k == "truncnormal":
            a, b = self._ab()
            return float(stats.truncnorm.mean(a, b, loc=self.p("mean"), scale=self.p("sd")))
        if k == "uniform":
            return 0.5 * (self.p("low") + self.p("high"))
        if k == "lognormal":
            return self.p("median") * math.exp(0.5 * self.p("sigma") ** 2)
        if k == "halfnormal":
            return self.p("sd") * math.sqrt(2.0 / math.pi)
        if k == "rayleigh":
            return self.p("sd") * math.sqrt(math.pi / 2.0)
        return math.pi  # phase

    def describe(self) -> str:
        """Short text such as ``normal(mean=1, sd=0.05)``."""
        inner = ", ".join(f"{n}={v:g}" for n, v in self.params)
        return f"{self.kind}({inner})"

    def to_dict(self) -> dict[str, float | str]:
        """The distribution as a plain dict (``distribution`` plus parameters)."""
        return {"distribution": self.kind, **dict(self.params)}


#: kinds whose inverse CDF is elementwise arithmetic on ``u`` with scalar parameters: the
#: columns of one such kind go through it as one array (:func:`ppf_columns`)
_ELEMENTWISE = ("normal", "uniform", "halfnormal", "rayleigh", "phase")


def _elementwise_ppf(kind: str, u: np.ndarray, par: Callable[[str], Any]) -> np.ndarray:
    """The inverse CDF of an elementwise ``kind`` at clipped variates ``u``, its
    parameters ``par(name)``: scalars (one column, :meth:`Distribution.ppf`) or row
    vectors broadcast over the columns of ``u`` (:func:`ppf_columns`), the same
    operations on every element either way."""
    if kind == "normal":
        return par("mean") + par("sd") * special.ndtri(u)
    if kind == "uniform":
        lo, hi = par("low"), par("high")
        return lo + (hi - lo) * u
    if kind == "halfnormal":
        return par("sd") * special.ndtri(0.5 + 0.5 * u)
    if kind == "rayleigh":
        return par("sd") * np.sqrt(-2.0 * np.log1p(-u))
    if kind == "phase":
        return 2.0 * math.pi * u
    raise AssertionError(kind)  # pragma: no cover


def ppf_columns(
    dists: tuple[Distribution, ...] | list[Distribution], U: np.ndarray, columns: tuple[int, ...]
) -> np.ndarray:
    """The values (b, len(dists)) of ``dists`` at the uniform rows ``U`` (b, D): column
    j is ``dists[j].ppf(U[:, columns[j]])``, or its fixed value where ``columns[j]`` is
    negative. The columns of one elementwise kind are transformed together, with the
    parameters as row vectors: the same operations on every element as one
    :meth:`Distribution.ppf` call a column, so the same values bit for bit, at a fraction
    of the calls (a study's pitch block alone has a thousand columns)."""
    b = U.shape[0]
    out = np.empty((b, len(dists)))
    groups: dict[str, list[int]] = {}
    for j, (col, d) in enumerate(zip(columns, dists, strict=True)):
        if col < 0:
            out[:, j] = d.p("value")
        elif d.kind in _ELEMENTWISE:
            groups.setdefault(d.kind, []).append(j)
        else:
            out[:, j] = d.ppf(U[:, col])
    for kind, idx in groups.items():
        u = clip_unit(U[:, [columns[j] for j in idx]])

        def par(name: str, idx: list[int] = idx) -> np.ndarray:
            return np.array([dists[j].p(name) for j in idx], dtype=np.float64)

        out[:, idx] = _elementwise_ppf(kind, u, par)
    return out
