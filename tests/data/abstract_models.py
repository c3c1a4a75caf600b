"""User abstract models for tests/test_abstract_model.py (``[abstract] model = "abstract_models.py:..."``)."""

from __future__ import annotations

from bayesval.vehicles.params import AbstractParams
from bayesval.vehicles.single_track import simulate_abstract


class DoubledFront:
    """A deliberately wrong model: the single-track model with Ccy11 doubled inside (no keywords)."""

    uncertain = frozenset()

    def __init__(self) -> None:
        base = AbstractParams()
        self.params = base.with_overrides(Ccy11=2 * base.Ccy11)

    def simulate(self, samples, manoeuvre, dt, inputs):
        return simulate_abstract(self.params, manoeuvre, dt=dt, inputs=inputs)


class Tagged:
    """Takes only ``gain`` (a number) and ``label`` (no default): for the keyword checks."""

    uncertain = frozenset()

    def __init__(self, label, gain: float = 1.0) -> None:
        self.label, self.gain = label, gain

    def simulate(self, samples, manoeuvre, dt, inputs):
        return simulate_abstract(AbstractParams(), manoeuvre, dt=dt, inputs=inputs)


class NoSimulate:
    """Lacks the protocol's ``simulate``."""

    uncertain = frozenset()


class ReferenceShaped:
    """A reference plug-in's ``simulate(samples, manoeuvre, dt)``: no drive inputs."""

    uncertain = frozenset()

    def simulate(self, samples, manoeuvre, dt):
        raise AssertionError("never called")


class NoFlags:
    """Returns a run without the ``failed`` / ``failure_reason`` flags."""

    uncertain = frozenset()

    def simulate(self, samples, manoeuvre, dt, inputs):
        return simulate_abstract(AbstractParams(), manoeuvre, dt=dt, inputs=inputs).drop_vars(
            ["failed", "failure_reason"])


class Broken:
    """Raises an error of its own when built."""

    uncertain = frozenset()

    def __init__(self, **kwargs) -> None:
        raise RuntimeError("licence server not reachable")

    def simulate(self, samples, manoeuvre, dt, inputs):
        raise AssertionError("never called")
