"""The two array namespaces a family's formulas are written against: NumPy/SciPy (``NUMPY``, for
``native``, ``loglike`` and the fits) and PyTensor (``PYTENSOR``, for ``pymc_dist``).

A mapping such as the Beta's κ = μ(1 − μ)/σ² − 1, α = μκ, β = (1 − μ)κ (Eq. 5.2) is written once
as a function of ``xp`` and the arrays, and called with either namespace, so the NumPy and the PyMC
model cannot drift apart. Only the handful of functions the families need are offered:

    sqrt log log1p exp expm1 erfc erfcx gamma ive where   (``where`` is ``pt.switch`` in PyTensor)
    invert_increasing(fun, target, args, lo, hi)          (x with fun(xp, x, *args) = target)

``invert_increasing`` is vectorised bisection in NumPy; in PyTensor it is the same bisection in a
gradient-free Op followed by one Newton step, whose gradient is the implicit-function derivative
∂x/∂target = 1/fun'(x) (and likewise for the other arguments), so NUTS sees the exact gradient.
PyTensor is imported on first use only (importing it costs about a second).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy import special

__all__ = ["NUMPY", "PYTENSOR", "Namespace"]

#: fun(xp, x, *args) → values increasing in x; lo/hi(xp, target, *args) → the bracket of x.
Increasing = Callable[..., object]


def bisect_increasing(fun: Increasing, target, args, lo: Increasing, hi: Increasing,
                      iters: int = 80) -> np.ndarray:
    """Vectorised bisection in NumPy: x ∈ [lo, hi] with fun(NUMPY, x, *args) = target (NaN where
    the target lies outside [fun(lo), fun(hi)])."""
    target = np.asarray(target, dtype=float)
    args = tuple(np.asarray(a, dtype=float) for a in args)
    shape = np.broadcast_shapes(target.shape, *(a.shape for a in args))
    target = np.broadcast_to(target, shape)
    args = tuple(np.broadcast_to(a, shape) for a in args)
    with np.errstate(all="ignore"):
        a = np.broadcast_to(np.asarray(lo(NUMPY, target, *args), dtype=float), shape).copy()
        b = np.broadcast_to(np.asarray(hi(NUMPY, target, *args), dtype=float), shape).copy()
        ok = (fun(NUMPY, a, *args) <= target) & (fun(NUMPY, b, *args) >= target)
        for _ in range(iters):
            mid = 0.5 * (a + b)
            up = fun(NUMPY, mid, *args) < target
            a = np.where(up, mid, a)
            b = np.where(up, b, mid)
    return np.where(ok, 0.5 * (a + b), np.nan)


class Namespace:
    """NumPy/SciPy functions under the names the families use."""

    name = "numpy"
    sqrt = staticmethod(np.sqrt)
    log = staticmethod(np.log)
    log1p = staticmethod(np.log1p)
    exp = staticmethod(np.exp)
    expm1 = staticmethod(np.expm1)
    erfc = staticmethod(special.erfc)
    erfcx = staticmethod(special.erfcx)
    gamma = staticmethod(special.gamma)
    where = staticmethod(np.where)

    @staticmethod
    def ive(order: int, x):
        """Exponentially scaled modified Bessel function of the first kind, I_v(x)·e^(−|x|)."""
        return special.ive(order, x)

    @staticmethod
    def invert_increasing(fun: Increasing, target, args: tuple, lo: Increasing, hi: Increasing):
        return bisect_increasing(fun, target, args, lo, hi)


class _PyTensorNamespace(Namespace):
    """PyTensor's functions under the same names (imported on first use)."""

    name = "pytensor"

    def __getattribute__(self, item):
        if item in ("sqrt", "log", "log1p", "exp", "expm1", "erfc", "erfcx", "gamma"):
            import pytensor.tensor as pt

            return getattr(pt, item)
        if item == "where":
            import pytensor.tensor as pt

            return pt.switch
        return super().__getattribute__(item)

    @staticmethod
    def ive(order: int, x):
        import pytensor.tensor as pt

        return pt.ive(order, x)

    @staticmethod
    def invert_increasing(fun: Increasing, target, args: tuple, lo: Increasing, hi: Increasing):
        import pytensor.tensor as pt
        from pytensor.gradient import zero_grad

        x0 = zero_grad(_bisection_op(fun, lo, hi)(target, *args))
        fx = fun(PYTENSOR, x0, *args)
        dfx = pt.grad(pt.sum(fx), x0)
        return x0 - (fx - target) / dfx


def _bisection_op(fun: Increasing, lo: Increasing, hi: Increasing):
    from bayesval.likelihood.pytensor_ops import Bisection

    return Bisection(fun, lo, hi, bisect_increasing)


NUMPY = Namespace()
PYTENSOR = _PyTensorNamespace()
