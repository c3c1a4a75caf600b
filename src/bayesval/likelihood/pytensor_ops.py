"""PyTensor Ops of the likelihood families (imported only when a PyMC model is built)."""

from __future__ import annotations

import numpy as np
import pytensor.tensor as pt
from pytensor.graph.basic import Apply
from pytensor.graph.op import Op

__all__ = ["Bisection"]


class Bisection(Op):
    """x with fun(NUMPY, x, *args) = target by ``solve(fun, target, args, lo, hi)`` (the NumPy
    bisection :func:`~bayesval.likelihood.namespace.bisect_increasing`, passed in by its caller),
    without gradient (the caller adds a Newton step that carries it).

    Ops with equal ``(fun, lo, hi, solve)`` — module-level functions — are equal (``__props__``), so
    PyTensor merges them and pickles them by reference; nothing is cached.
    """

    __props__ = ("fun", "lo", "hi", "solve")

    def __init__(self, fun, lo, hi, solve):
        self.fun, self.lo, self.hi, self.solve = fun, lo, hi, solve

    def make_node(self, target, *args):
        inputs = [pt.as_tensor_variable(v) for v in (target, *args)]
        out = pt.TensorType("float64", shape=(None,) * max(v.ndim for v in inputs))()
        return Apply(self, inputs, [out])

    def perform(self, node, inputs, outputs):
        outputs[0][0] = np.asarray(self.solve(self.fun, inputs[0], inputs[1:], self.lo, self.hi),
                                   dtype="float64")

    def grad(self, inputs, output_grads):
        return [pt.zeros_like(i) for i in inputs]
