"""Driver inputs: road-wheel steering angle δ(t) [rad] and target longitudinal speed [m/s].

Every manoeuvre is a small frozen dataclass (picklable, so it travels to Dask workers) with

- ``duration`` [s] and ``speed`` [m/s] (the target speed of the speed controller, §5.2.1),
- ``steer(t)``: road-wheel angle δ [rad] at times ``t`` [s] (vectorised),
- ``plateau``: the time window [s] in which the steering input is held constant, or ``None``;
  metrics use it for the final value M_f of rise time, overshoot and settling time (§3.3),
- ``time_grid(dt)``: the uniform simulation grid 0 … duration [s].

A positive δ steers left (counter-clockwise yaw, positive lateral acceleration).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bayesval.errors import ParameterError

KMH = 1.0 / 3.6  # m/s per km/h

#: most time steps a simulation may take (10^4 s at the default 0.01 s): more is a mistyped
#: duration or time step, and would exhaust the memory instead of running
MAX_TIME_STEPS = 1_000_000


def _smoothstep(u: np.ndarray) -> np.ndarray:
    """Cubic ramp 3u² − 2u³ on u ∈ [0, 1], clipped outside (zero slope at both ends)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _check_positive(name: str, value: float) -> None:
    if not np.isfinite(value) or value <= 0:
        raise ParameterError(name, value, "must be a finite number > 0")


def _check_finite(name: str, value: float) -> None:
    if not np.isfinite(value):
        raise ParameterError(name, value, "must be finite")


@dataclass(frozen=True)
class Manoeuvre:
    """Base class: constant target speed, zero steering. Subclasses override :meth:`steer`."""

    duration: float = 17.0
    speed: float = 30.0 * KMH
    name: str = "straight"

    def __post_init__(self) -> None:
        _check_positive("duration", self.duration)
        _check_positive("speed", self.speed)

    def steer(self, t: np.ndarray) -> np.ndarray:
        """Road-wheel steering angle δ(t) [rad]."""
        return np.zeros_like(np.asarray(t, dtype=float))

    @property
    def plateau(self) -> tuple[float, float] | None:
        """Window [s] in which δ is held constant (defines the final value M_f), or ``None``."""
        return None

    def time_grid(self, dt: float) -> np.ndarray:
        """Uniform grid 0, dt, …, duration [s]; ``duration`` must be a multiple of ``dt`` to 1e-9, in at
        most :data:`MAX_TIME_STEPS` steps."""
        _check_positive("dt", dt)
        steps = self.duration / dt
        if not steps <= MAX_TIME_STEPS:
            raise ParameterError("dt", dt, f"the manoeuvre of {self.duration:g} s would take "
                                 f"{steps:.3g} time steps, more than {MAX_TIME_STEPS:,}: raise dt or "
                                 "shorten the duration")
        n = int(round(steps))
        if abs(n * dt - self.duration) > 1e-9 * max(1.0, self.duration):
            raise ParameterError("dt", dt, f"must divide the manoeuvre duration {self.duration} s")
        return np.linspace(0.0, self.duration, n + 1)


@dataclass(frozen=True)
class NinetyDegreeTurn(Manoeuvre):
    """The 90° left turn of §5.2.1 (Eq. 5.1, Fig. 5.1) at 30 km/h.

    δ rises from 0 at ``t0`` to ``amplitude`` at ``t1`` along the cubic 3u² − 2u³ with
    u = (t − t0)/(t1 − t0), is held until ``t2``, and falls back to 0 at ``t3`` along the mirrored
    cubic with u = (t − t2)/(t3 − t2). The printed Eq. 5.1 writes ``t`` where ``t − t0`` and
    ``t − t2`` are meant (as printed, the ramps would neither start at t0 nor be continuous); this is
    the intended smooth, C¹-continuous profile of Fig. 5.1.
    """

    amplitude: float = 0.07
    t0: float = 2.0
    t1: float = 4.5
    t2: float = 12.5
    t3: float = 15.0
    duration: float = 17.0
    speed: float = 30.0 * KMH
    name: str = "ninety-degree-turn"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_finite("amplitude", self.amplitude)
        if not (0.0 <= self.t0 < self.t1 <= self.t2 < self.t3 <= self.duration):
            raise ParameterError(
                "t0..t3", (self.t0, self.t1, self.t2, self.t3),
                f"need 0 <= t0 < t1 <= t2 < t3 <= duration ({self.duration} s)",
            )

    def steer(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        up = _smoothstep((t - self.t0) / (self.t1 - self.t0))
        down = _smoothstep((t - self.t2) / (self.t3 - self.t2))
        return self.amplitude * (up - down)

    @property
    def plateau(self) -> tuple[float, float]:
        return (self.t1, self.t2)


@dataclass(frozen=True)
class ConstantSteer(Manoeuvre):
    """Steady-state circular driving: δ ramps smoothly to ``amplitude`` over ``ramp`` seconds
    starting at ``t_start``, then is held to the end, long enough to reach steady state."""

    amplitude: float = 0.07
    t_start: float = 1.0
    ramp: float = 2.0
    duration: float = 30.0
    speed: float = 30.0 * KMH
    name: str = "constant-steer"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_finite("amplitude", self.amplitude)
        _check_positive("ramp", self.ramp)
        if self.t_start < 0 or self.t_start + self.ramp >= self.duration:
            raise ParameterError("t_start", self.t_start, "ramp must start at >= 0 and end before duration")

    def steer(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return self.amplitude * _smoothstep((t - self.t_start) / self.ramp)

    @property
    def plateau(self) -> tuple[float, float]:
        return (self.t_start + self.ramp, self.duration)


@dataclass(frozen=True)
class StepSteer(Manoeuvre):
    """Step steer: δ jumps to ``amplitude`` at ``t_step`` (a linear ramp of ``rise`` seconds, as
    ISO 7401 allows; ``rise`` must be resolved by the time step) and is held to the end."""

    amplitude: float = 0.05
    t_step: float = 1.0
    rise: float = 0.1
    duration: float = 10.0
    speed: float = 30.0 * KMH
    name: str = "step-steer"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_finite("amplitude", self.amplitude)
        _check_positive("rise", self.rise)
        if self.t_step < 0 or self.t_step + self.rise >= self.duration:
            raise ParameterError("t_step", self.t_step, "step must start at >= 0 and end before duration")

    def steer(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return self.amplitude * np.clip((t - self.t_step) / self.rise, 0.0, 1.0)

    @property
    def plateau(self) -> tuple[float, float]:
        return (self.t_step + self.rise, self.duration)


@dataclass(frozen=True)
class TabulatedSteer(Manoeuvre):
    """A general steering input δ(t) given as a table, linearly interpolated, held at the ends."""

    times: tuple[float, ...] = field(default=(0.0, 1.0))
    angles: tuple[float, ...] = field(default=(0.0, 0.0))
    plateau_window: tuple[float, float] | None = None
    duration: float = 1.0
    speed: float = 30.0 * KMH
    name: str = "tabulated"

    def __post_init__(self) -> None:
        super().__post_init__()
        t = np.asarray(self.times, dtype=float)
        a = np.asarray(self.angles, dtype=float)
        if t.ndim != 1 or t.shape != a.shape or t.size < 2:
            raise ParameterError("times/angles", (t.shape, a.shape),
                                 "need two 1-D tables of equal length >= 2")
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ParameterError(f"angles[{bad[0]}]", float(a[bad[0]]), "steering angle must be finite")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("times", self.times, "must be finite and strictly increasing")

    @classmethod
    def from_arrays(cls, times, angles, *, speed: float = 30.0 * KMH, duration: float | None = None,
                    plateau: tuple[float, float] | None = None, name: str = "tabulated") -> TabulatedSteer:
        """Build from arrays; ``duration`` defaults to the last table time."""
        t = tuple(float(x) for x in np.asarray(times, dtype=float))
        return cls(times=t, angles=tuple(float(x) for x in np.asarray(angles, dtype=float)),
                   plateau_window=plateau, duration=float(duration if duration is not None else t[-1]),
                   speed=speed, name=name)

    def steer(self, t: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(t, dtype=float), np.asarray(self.times), np.asarray(self.angles))

    @property
    def plateau(self) -> tuple[float, float] | None:
        return self.plateau_window


MANOEUVRES: dict[str, type[Manoeuvre]] = {
    "ninety-degree-turn": NinetyDegreeTurn,
    "constant-steer": ConstantSteer,
    "step-steer": StepSteer,
}


def make_manoeuvre(name: str, **kwargs) -> Manoeuvre:
    """Build a manoeuvre by its CLI/config name; ``kwargs`` override its fields (None is ignored)."""
    try:
        cls = MANOEUVRES[name]
    except KeyError:
        raise ParameterError("manoeuvre", name, f"unknown; choose one of {sorted(MANOEUVRES)}") from None
    return cls(**{k: v for k, v in kwargs.items() if v is not None})
