"""NUTS for the parameter-estimation model (Eqs. 4.4, 5.2, 5.3), compiled once per family.

The model θ ~ U(lower, upper), nuisance η ~ family priors, y ~ family is built with the data, the
θ bounds and the prior parameters as ``pm.Data``, compiled by nutpie (numba backend) and kept in a
cache keyed by family, parameterisation and the *kinds* of the priors; a new dataset of the same
family only swaps the data (``with_data``). Families whose ``pymc_dist`` needs constants as floats
are keyed by the constant values too. If nutpie cannot compile a model, PyMC's own NUTS is used.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from bayesval.errors import ParameterError
from bayesval.hypothesis import diagnostics as diag
from bayesval.likelihood.base import Family, Parameterisation, Prior

THETA = "theta"
OBSERVED = "y_obs"


@dataclass
class _Compiled:
    model: object          # pm.Model
    compiled: object       # nutpie compiled model, or None (fall back to pm.sample)


_CACHE: dict[tuple, _Compiled] = {}


def _prior_rv(name: str, prior: Prior):
    import pymc as pm

    if prior.kind == "uniform":
        if not (np.isfinite(prior.lower) and np.isfinite(prior.upper)):
            raise ParameterError(f"prior of {name}", prior, "a uniform prior needs finite bounds")
        return pm.Uniform(name, lower=pm.Data(f"{name}__lower", float(prior.lower)),
                          upper=pm.Data(f"{name}__upper", float(prior.upper)))
    return pm.HalfNormal(name, sigma=pm.Data(f"{name}__scale", float(prior.scale)))


def _data_values(y, priors: dict[str, Prior], lower: float, upper: float) -> dict[str, np.ndarray]:
    out = {"y": np.asarray(y, dtype=float), "theta__lower": np.asarray(lower, float),
           "theta__upper": np.asarray(upper, float)}
    for name, p in priors.items():
        if p.kind == "uniform":
            out[f"{name}__lower"] = np.asarray(float(p.lower))
            out[f"{name}__upper"] = np.asarray(float(p.upper))
        else:
            out[f"{name}__scale"] = np.asarray(float(p.scale))
    return out


def build_model(family: Family, y, constants: dict[str, float], priors: dict[str, Prior],
                parameterisation: Parameterisation = "location", lower: float = 0.0, upper: float = 1.0):
    """The PyMC model θ ~ U(lower, upper), η ~ priors, y ~ family (§4.4)."""
    import pymc as pm

    with pm.Model() as model:
        y_data = pm.Data("y", np.asarray(y, dtype=float))
        theta = pm.Uniform(THETA, lower=pm.Data("theta__lower", float(lower)),
                           upper=pm.Data("theta__upper", float(upper)))
        nuisance = {name: _prior_rv(name, p) for name, p in priors.items()}
        family.pymc_dist(OBSERVED, theta, nuisance, constants, parameterisation, observed=y_data)
    return model


def _compiled_for(family, y, constants, priors, parameterisation, lower, upper) -> _Compiled:
    key = (type(family).__qualname__, family.name, parameterisation,
           tuple((n, p.kind) for n, p in priors.items()), tuple(sorted(constants.items())))
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    model = build_model(family, y, constants, priors, parameterisation, lower, upper)
    compiled = None
    try:
        import nutpie

        compiled = nutpie.compile_pymc_model(model, backend="numba")
    except Exception:  # noqa: BLE001  (any compile failure → PyMC's NUTS)
        compiled = None
    entry = _Compiled(model, compiled)
    _CACHE[key] = entry
    return entry


def likelihood_bounded_at(family: Family, y, constants: dict[str, float], priors: dict[str, Prior],
                          parameterisation: Parameterisation, posterior, name: str, bound: float) -> bool:
    """True if the likelihood is zero just beyond ``bound`` of nuisance ``name`` (at the posterior
    medians of ``posterior``): mass piled there is the likelihood's support, not the prior's doing."""
    med = {n: float(np.median(posterior[n].values)) for n in priors}
    theta = float(np.median(posterior[THETA].values))
    step = 1e-6 * max(abs(bound), 1e-12)
    inside = dict(med, **{name: bound - step if med[name] < bound else bound + step})
    beyond = dict(med, **{name: bound + step if med[name] < bound else bound - step})
    ll_in = family.loglike(y, theta, inside, constants, parameterisation)
    ll_out = family.loglike(y, theta, beyond, constants, parameterisation)
    return bool(np.isfinite(ll_in) and not np.isfinite(ll_out))


def sample_nuts(family: Family, y, constants: dict[str, float], priors: dict[str, Prior], *,
                parameterisation: Parameterisation = "location", lower: float = 0.0, upper: float = 1.0,
                draws: int = 1000, tune: int = 1000, chains: int = 4, random_seed: int | None = None,
                retry_tune_factor: int = 4):
    """Sample the posterior; check diagnostics; retry once with ``retry_tune_factor``× tuning.

    Returns ``(idata, Diagnostics)``; ``Diagnostics.messages`` holds what still failed.
    """
    entry = _compiled_for(family, y, constants, priors, parameterisation, lower, upper)
    values = _data_values(y, priors, lower, upper)
    var_names = [THETA, *priors]

    def run(n_tune: int, target_accept: float, run_seed):
        if entry.compiled is not None:
            import nutpie

            compiled = entry.compiled.with_data(**values)
            kw = dict(draws=draws, tune=n_tune, chains=chains, cores=min(chains, os.cpu_count() or 1),
                      seed=run_seed, progress_bar=False)
            try:
                return nutpie.sample(compiled, target_accept=target_accept, **kw), "nuts (nutpie)"
            except TypeError:
                return nutpie.sample(compiled, **kw), "nuts (nutpie)"
        import pymc as pm

        with entry.model:
            pm.set_data(values)
            idata = pm.sample(draws=draws, tune=n_tune, chains=chains, cores=1, random_seed=run_seed,
                              target_accept=target_accept, progressbar=False,
                              compute_convergence_checks=False)
        return idata, "nuts (pymc)"

    def support_bound(name: str, bound: float) -> bool:
        return likelihood_bounded_at(family, y, constants, priors, parameterisation, idata.posterior,
                                     name, bound)

    seed0 = None if random_seed is None else int(random_seed)
    idata, label = run(tune, 0.8, seed0)
    d = diag.check_idata(idata, var_names, priors, method=label, support_bound=support_bound)
    if not d.passed:
        first = list(d.messages)
        idata, label = run(tune * retry_tune_factor, 0.95, None if seed0 is None else seed0 + 1)
        d = diag.check_idata(idata, var_names, priors, method=label, support_bound=support_bound)
        d.retried = True
        if not d.passed:
            d.messages = [f"after one retry with {retry_tune_factor}x tuning: {m}" for m in d.messages]
        else:
            d.messages = [f"first run failed ({'; '.join(first)}); the retry passed"]
            d.passed = True
    return idata, d
