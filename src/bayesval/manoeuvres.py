"""Driver inputs: road-wheel steering angle δ(t) [rad] and target longitudinal speed [m/s].

Every manoeuvre is a small frozen dataclass (picklable, so it travels to Dask workers) with

- ``duration`` [s] and ``speed`` [m/s] (the target speed of the speed controller, §5.2.1),
- ``steer(t)``: road-wheel angle δ [rad] at times ``t`` [s] (vectorised),
- ``plateau``: the time window [s] in which the steering input is held constant, or ``None``;
  metrics use it for the final value M_f of rise time, overshoot and settling time (§3.3),
- ``time_grid(dt)``: the uniform simulation grid 0 … duration [s].

A positive δ steers left (counter-clockwise yaw, positive lateral acceleration).

Closed-loop manoeuvres (:class:`PathFollowing`, ``closed_loop = True``) give a target path instead of
δ(t): a driver model steers the reference model along it, and the steer it produced (the reference
run's per-sample ``steer``) drives the abstract model (:class:`bayesval.vehicles.inputs.DriveInputs`,
§4.2: the abstract model takes the reference's inputs). Their ``steer(t)`` raises a
:class:`~bayesval.errors.ParameterError`: the steer exists only once the reference has run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import ClassVar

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


def _param(default, units: str, doc: str):
    """A manoeuvre field with its units and meaning (what ``bayesval manoeuvres`` lists)."""
    return field(default=default, metadata={"units": units, "doc": doc})


@dataclass(frozen=True)
class Manoeuvre:
    """Base class: constant target speed, zero steering. Subclasses override :meth:`steer`."""

    duration: float = 17.0
    speed: float = 30.0 * KMH
    name: str = "straight"
    #: True for a manoeuvre whose steer a driver model produces during the reference run
    closed_loop: ClassVar[bool] = False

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


G = 9.81  # gravitational acceleration [m/s²], as in bayesval.vehicles.params


@dataclass(frozen=True)
class SingleSine(Manoeuvre):
    """ISO 14791 open-loop single sine-wave steer (lateral stability of heavy combinations, the
    single sine-wave test for rearward amplification): one full period of
    δ(t) = A · sin(2π f (t − t_start)) for t_start ≤ t ≤ t_start + 1/f, δ = 0 before and after, at the
    constant test speed (80 km/h by default), followed by the free response.

    ``amplitude`` A [rad] is given directly, or left out and set by :func:`resolve_target` so that the
    first unit's peak lateral acceleration reaches ``target_ay`` [m/s²] (ISO 14791 sets the steer
    amplitude by the peak lateral acceleration of the first unit; 0.15 g by default). Give one of the
    two. Metrics: ``rearward_amplification`` (lateral acceleration) and
    ``rearward_amplification_yaw_rate``.
    """

    frequency: float = _param(0.4, "Hz", "steer frequency f; the input is one full period 1/f long")
    amplitude: float | None = _param(None, "rad", "steer amplitude A (leave out to use target_ay)")
    target_ay: float | None = _param(None, "m/s^2", "peak tractor lateral acceleration that sets A "
                                     "(default 0.15 g when amplitude is left out)")
    t_start: float = _param(1.0, "s", "start of the sine period")
    duration: float = _param(10.0, "s", "end of the run (the free response follows the period)")
    speed: float = _param(80.0 * KMH, "m/s", "test speed (80 km/h)")
    name: str = "single-sine"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_positive("frequency", self.frequency)
        if self.amplitude is not None and self.target_ay is not None:
            raise ParameterError("target_ay", self.target_ay, "give amplitude or target_ay, not both")
        if self.amplitude is None:
            object.__setattr__(self, "target_ay", 0.15 * G if self.target_ay is None else self.target_ay)
            _check_positive("target_ay", self.target_ay)
        else:
            _check_finite("amplitude", self.amplitude)
        if self.t_start < 0 or self.t_start + 1.0 / self.frequency > self.duration:
            raise ParameterError("t_start", self.t_start, "the sine period [t_start, t_start + 1/f] must "
                                 f"lie in [0, duration = {self.duration:g} s]")

    @property
    def needs_resolution(self) -> bool:
        return self.amplitude is None

    def with_amplitude(self, amplitude: float) -> SingleSine:
        return replace(self, amplitude=float(amplitude), target_ay=None)

    def steer(self, t: np.ndarray) -> np.ndarray:
        if self.amplitude is None:
            raise ParameterError("amplitude", None, f"unresolved: target_ay = {self.target_ay:g} m/s^2 sets "
                                 "it with a vehicle model (resolve_target)", self.name)
        t = np.asarray(t, dtype=float)
        u = (t - self.t_start) * self.frequency
        inside = (u >= 0.0) & (u <= 1.0)
        return np.where(inside, self.amplitude * np.sin(2.0 * np.pi * np.clip(u, 0.0, 1.0)), 0.0)


@dataclass(frozen=True)
class PulseSteer(Manoeuvre):
    """PBS yaw damping (Performance-Based Standards, yaw damping coefficient): a short steer pulse at
    the test speed (100 km/h by default), then the free yaw response, whose decay gives
    ``yaw_damping_ratio``. The pulse is a raised cosine
    δ(t) = A · (1 − cos(2π (t − t_start)/width))/2 on [t_start, t_start + width]: the standard asks
    for a short pulse that excites the free oscillation; its shape does not enter the measure.
    """

    amplitude: float = _param(0.02, "rad", "peak steer angle of the pulse")
    width: float = _param(0.5, "s", "length of the pulse")
    t_start: float = _param(1.0, "s", "start of the pulse")
    duration: float = _param(15.0, "s", "end of the run (free response after the pulse)")
    speed: float = _param(100.0 * KMH, "m/s", "test speed (100 km/h)")
    name: str = "pulse-steer"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_finite("amplitude", self.amplitude)
        _check_positive("width", self.width)
        if self.t_start < 0 or self.t_start + self.width >= self.duration:
            raise ParameterError("t_start", self.t_start,
                                 "the pulse must start at >= 0 and end before duration")

    def steer(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        u = np.clip((t - self.t_start) / self.width, 0.0, 1.0)
        return self.amplitude * 0.5 * (1.0 - np.cos(2.0 * np.pi * u))


@dataclass(frozen=True)
class SteadyCircle(Manoeuvre):
    """ISO 14792 / ISO 4138 steady-state circular driving, the constant-speed method with a slowly
    (quasi-steadily) increasing steer: δ(t) = steer_rate · (t − t_start) for t ≥ t_start, at constant
    speed. Both vehicle models take a constant target speed, so of the standard's methods (constant
    radius with increasing speed, constant steer with increasing speed, constant speed with increasing
    steer) this is the one they run as specified.

    ``understeer_gradient_tractor`` is the least-squares slope of δ − L1/R against a_y1 over the
    tractor lateral accelerations ``ay_min`` … ``ay_max`` [m/s²] (δ the road-wheel angle, R = vx1/ψ̇1
    the tractor's path radius, L1 = ``wheelbase`` = l11 + l12 of Table 5.1). Under a steer ramp a
    linear vehicle's outputs lag the input by constant times, so the slope is the steady-state one.
    """

    steer_rate: float = _param(0.002, "rad/s", "rate of the slowly increasing steer")
    t_start: float = _param(1.0, "s", "start of the steer ramp")
    ay_min: float = _param(0.5, "m/s^2", "lowest tractor lateral acceleration of the gradient fit")
    ay_max: float = _param(1.5, "m/s^2", "highest tractor lateral acceleration of the gradient fit")
    wheelbase: float = _param(3.70, "m", "L1 = l11 + l12, the tractor wheelbase (Table 5.1)")
    duration: float = _param(15.0, "s", "end of the run")
    speed: float = _param(60.0 * KMH, "m/s", "constant test speed (60 km/h)")
    name: str = "steady-circle"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_finite("steer_rate", self.steer_rate)
        _check_positive("wheelbase", self.wheelbase)
        if self.t_start < 0 or self.t_start >= self.duration:
            raise ParameterError("t_start", self.t_start, "the ramp must start in [0, duration)")
        if not 0 <= self.ay_min < self.ay_max:
            raise ParameterError("ay_max", self.ay_max, f"need 0 <= ay_min ({self.ay_min:g}) < ay_max")

    def steer(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return self.steer_rate * np.maximum(t - self.t_start, 0.0)


@dataclass(frozen=True)
class PathFollowing(Manoeuvre):
    """Base class of the closed-loop manoeuvres: a driver steers the reference model so that a
    tracked point (the steer axle's midpoint, or one of its wheels) follows a target path, at the
    constant target speed.

    The path is :meth:`path`: vertices (x, y) [m] every ``path_step`` metres of arc length in the
    ground frame (x forward at t = 0, y to the left) with the origin at the tracked point at t = 0,
    the tangent angle θ [rad] and the curvature κ [1/m] at each. The driver (in the reference model,
    :func:`bayesval.vehicles.reference.kernel.driver_nb`) is a single-point preview driver in the
    path frame with PI action: course error a = θ + atan(e / l_p) − χ_T (e the path's distance to the
    left of the tracked point, l_p = max(preview_min, preview_time · vx1) the preview distance, χ_T
    the tracked point's direction of travel), steer δ = δ_ff(κ) + kp · a + ki ∫ a dt, limited to
    ±max_steer; δ_ff is the kinematic (Ackermann) steer of the path's curvature at the nearest path
    point, averaged over the preview distance at the test speed (a curvature step becomes a steer
    ramp; :func:`bayesval.vehicles.reference.packing.driver_inputs`). Sources: MacAdam (1981),
    "Application of an optimal preview control for simulation of closed-loop automobile driving",
    IEEE Trans. SMC 11(6) (the single-point preview); Hoffmann,
    Tomlin, Montemerlo & Thrun (2007), "Autonomous automobile trajectory tracking for off-road
    driving", ACC (the aim point θ + atan(e / l_p) of the Stanley controller). The integral part makes
    the steady state exact: on a straight line or a circle the tracked point ends on the path
    whatever the tyres' slip.
    """

    preview_time: float = _param(1.0, "s", "preview time of the driver: l_p = preview_time * vx1")
    preview_min: float = _param(1.0, "m", "shortest preview distance l_p of the driver")
    kp: float = _param(2.0, "1", "driver's proportional gain on the course error [rad/rad]")
    ki: float = _param(3.0, "1/s", "driver's integral gain on the course error")
    max_steer: float = _param(0.7, "rad", "largest road-wheel angle the driver applies")
    path_step: float = _param(0.1, "m", "arc-length spacing of the target path's vertices")
    closed_loop: ClassVar[bool] = True
    #: which point of the steer axle follows the path: 0 its midpoint, +1 its left wheel, -1 its right
    tracked_side: ClassVar[int] = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("preview_time", "preview_min", "max_steer", "path_step"):
            _check_positive(name, getattr(self, name))
        for name in ("kp", "ki"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ParameterError(name, value, "must be a finite number >= 0")

    def steer(self, t: np.ndarray) -> np.ndarray:
        raise ParameterError("steer", None, "a closed-loop manoeuvre has no steer input in advance: the "
                             "driver sets it during the reference run; drive the abstract model with "
                             "that run's inputs (DriveInputs.from_run, or --inputs-from)", self.name)

    def centreline(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """x, y [m], tangent angle [rad] and curvature [1/m] of the path at arc lengths ``s`` [m]
        from the tracked point's start (negative: the straight lead-in behind it)."""
        raise NotImplementedError

    @property
    def path_length(self) -> float:
        """Arc length [m] of the path ahead of the start: what the run covers, plus a margin."""
        return 1.2 * self.speed * self.duration + 20.0

    def path(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The target path's vertices every ``path_step`` m from 10 m behind the start to
        :attr:`path_length`: x, y [m], tangent angle θ [rad], curvature κ [1/m]."""
        n = int(np.ceil((self.path_length + 10.0) / self.path_step)) + 1
        return self.centreline(-10.0 + self.path_step * np.arange(n))


@dataclass(frozen=True)
class LaneChange(PathFollowing):
    """ISO 14791 single lane change (the closed-loop path-following test of the lateral stability of
    heavy combinations) at 80 km/h: the front-axle midpoint follows a lane change of lateral
    ``offset`` over the longitudinal ``length``, starting ``x_start`` metres ahead of it,
    y(x) = offset · (1 − cos(π u))/2 with u = (x − x_start)/length on [0, 1], straight before and
    after. The standard leaves the exact path to the test (lane width, transition length); this
    half-cosine transition is C¹, its peak path lateral acceleration is
    a_y = offset π² v² / (2 length²) (1.3 m/s², 0.14 g at the defaults), and it ends in a straight
    on which the transient off-tracking is measured (``high_speed_transient_offtracking``).
    """

    offset: float = _param(3.5, "m", "lateral offset of the lane change (one lane width)")
    length: float = _param(80.0, "m", "longitudinal length of the transition")
    x_start: float = _param(20.0, "m", "start of the transition ahead of the front axle's start")
    ki: float = _param(0.5, "1/s", "driver's integral gain on the course error (lower than at low "
                       "speed: at 80 km/h the course follows the steer through the yaw motion, and a "
                       "stronger integral action makes the loop oscillate)")
    duration: float = _param(12.0, "s", "end of the run (the transition ends after 4.5 s; the rest "
                             "lets the semitrailer settle on the new lane)")
    speed: float = _param(80.0 * KMH, "m/s", "test speed (80 km/h)")
    path_step: float = _param(0.5, "m", "arc-length spacing of the target path's vertices")
    name: str = "lane-change"

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_finite("offset", self.offset)
        _check_positive("length", self.length)
        if not np.isfinite(self.x_start) or self.x_start < 0:
            raise ParameterError("x_start", self.x_start, "must be a finite number >= 0")

    def centreline(self, s):
        # parametrised by x (the arc length differs from x by < 0.2 % at the defaults): the vertices
        # are x = s, closely enough spaced for the driver's linear interpolation
        x = np.asarray(s, dtype=float)
        u = np.clip((x - self.x_start) / self.length, 0.0, 1.0)
        inside = (x > self.x_start) & (x < self.x_start + self.length)
        k = np.pi / self.length
        y = self.offset * 0.5 * (1.0 - np.cos(np.pi * u))
        dy = np.where(inside, self.offset * 0.5 * k * np.sin(np.pi * u), 0.0)
        ddy = np.where(inside, self.offset * 0.5 * k * k * np.cos(np.pi * u), 0.0)
        return x, y, np.arctan(dy), ddy / (1.0 + dy * dy) ** 1.5


@dataclass(frozen=True)
class PbsLowSpeedTurn(PathFollowing):
    """PBS low-speed 90° turn (Performance-Based Standards, low-speed swept path and off-tracking):
    at 5 km/h the outer wheel of the steer axle (the right one in this left turn) follows a straight
    ``entry`` metres long, an arc of ``radius`` (12.5 m) through ``angle`` (90°) and a straight exit;
    the metric is ``peak_low_speed_offtracking``. A longer ``angle`` (up to 360°) gives a steady turn.
    """

    radius: float = _param(12.5, "m", "radius of the outer steer wheel's arc")
    angle: float = _param(90.0, "deg", "angle of the arc")
    entry: float = _param(5.0, "m", "straight before the arc")
    duration: float = _param(36.0, "s", "end of the run (the exit straight lets the semitrailer "
                             "leave the turn)")
    speed: float = _param(5.0 * KMH, "m/s", "test speed (5 km/h)")
    name: str = "pbs-low-speed-turn"
    tracked_side: ClassVar[int] = -1

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_positive("radius", self.radius)
        if not np.isfinite(self.angle) or not 0.0 < self.angle <= 360.0:
            raise ParameterError("angle", self.angle, "must lie in (0, 360] degrees")
        if not np.isfinite(self.entry) or self.entry < 0:
            raise ParameterError("entry", self.entry, "must be a finite number >= 0")

    def centreline(self, s):
        s = np.asarray(s, dtype=float)
        arc = np.radians(self.angle)
        sa = np.clip(s - self.entry, 0.0, self.radius * arc)   # arc length along the arc
        phi = sa / self.radius
        after = np.maximum(s - self.entry - self.radius * arc, 0.0)
        before = np.minimum(s - self.entry, 0.0)
        x = self.entry + before + self.radius * np.sin(phi) + after * np.cos(phi)
        y = self.radius * (1.0 - np.cos(phi)) + after * np.sin(phi)
        kappa = np.where((s > self.entry) & (s < self.entry + self.radius * arc), 1.0 / self.radius, 0.0)
        return x, y, phi, kappa


def resolve_target(manoeuvre: Manoeuvre, peak_ay1: Callable[[Manoeuvre], float]) -> Manoeuvre:
    """The manoeuvre with its amplitude set to reach its ``target_ay`` [m/s²] (ISO 14791: the steer
    amplitude is set by the first unit's peak lateral acceleration); unchanged if it needs none.

    ``peak_ay1(m)`` is the peak |a_y1| [m/s²] a vehicle model gives for manoeuvre ``m``. Two trial
    amplitudes scaled by the target, then a secant step (the response is close to linear in A).
    """
    if not getattr(manoeuvre, "needs_resolution", False):
        return manoeuvre
    target = float(manoeuvre.target_ay)
    a0 = 0.01
    p0 = float(peak_ay1(manoeuvre.with_amplitude(a0)))
    if not np.isfinite(p0) or p0 <= 0:
        raise ParameterError("target_ay", target, "the vehicle model gives no lateral acceleration to scale",
                             manoeuvre.name)
    a1 = a0 * target / p0
    p1 = float(peak_ay1(manoeuvre.with_amplitude(a1)))
    a2 = a1 + (target - p1) * (a1 - a0) / (p1 - p0) if np.isfinite(p1) and p1 != p0 else a1
    return manoeuvre.with_amplitude(a2)


MANOEUVRES: dict[str, type[Manoeuvre]] = {
    "ninety-degree-turn": NinetyDegreeTurn,
    "constant-steer": ConstantSteer,
    "step-steer": StepSteer,
    "single-sine": SingleSine,
    "pulse-steer": PulseSteer,
    "steady-circle": SteadyCircle,
    "lane-change": LaneChange,
    "pbs-low-speed-turn": PbsLowSpeedTurn,
}

#: units of the fields of the older manoeuvres, which carry no field metadata
_FIELD_UNITS = {"amplitude": "rad", "duration": "s", "speed": "m/s", "t0": "s", "t1": "s", "t2": "s",
                "t3": "s", "t_start": "s", "ramp": "s", "t_step": "s", "rise": "s"}


def parameters(name: str) -> list[tuple[str, object, str, str]]:
    """(field, default, units, meaning) of every parameter of the manoeuvre ``name``."""
    cls = MANOEUVRES[name]
    return [(f.name, f.default, f.metadata.get("units", _FIELD_UNITS.get(f.name, "")),
             f.metadata.get("doc", "")) for f in fields(cls) if f.name != "name"]


def make_manoeuvre(name: str, **kwargs) -> Manoeuvre:
    """Build a manoeuvre by its CLI/config name; ``kwargs`` override its fields (None is ignored)."""
    try:
        cls = MANOEUVRES[name]
    except KeyError:
        raise ParameterError("manoeuvre", name, f"unknown; choose one of {sorted(MANOEUVRES)}") from None
    return cls(**{k: v for k, v in kwargs.items() if v is not None})
