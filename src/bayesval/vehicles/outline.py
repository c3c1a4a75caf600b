"""The body outline of the tractor-semitrailer and the paths of its corners, from the outputs every run
has (:mod:`bayesval.vehicles.outputs`), for the PBS low-speed metrics (:mod:`bayesval.metrics`).

Headings
    ψ1(t) = ∫₀ᵗ ``yaw_rate1`` dt with ψ1(0) = 0 (x is forward at t = 0), by the cumulative Simpson
    rule on the run's grid (:func:`unit_headings`), and ψ2 = ψ1 − ``articulation``. On the 0.01 s grid
    its largest error against the single-track model's ψ1 (an adaptive DOP853 integration of the same
    right-hand side) is 1.3e-8 rad in a 90° turn at 5 km/h and 4e-9 rad in ``constant-steer``; the
    cumulative trapezoid's is 8e-7 … 9e-7 rad (``tests/test_pbs_metrics.py``).

Points (ground frame, x forward at t = 0, y to the left; e_i = (cos ψi, sin ψi) the unit's axis,
n_i = (−sin ψi, cos ψi) its left normal; ``side`` = +1 in a left turn, −1 in a right turn, the sign of
ψ1 where |ψ1| is largest, so the outer side is −side · n)
    steer axle's outer wheel   F − side · (steer_track / 2) · n1, F = (``x_front_axle``, ``y_front_axle``)
    tractor front outer corner F + front_overhang · e1 − side · (tractor_width / 2) · n1
    semitrailer rear outer corner  R − rear_overhang · e2 − side · (semitrailer_width / 2) · n2,
                               R = (``x_rear_axle``, ``y_rear_axle``), the rearmost axle's midpoint
    semitrailer inner side     R + s · e2 + side · (semitrailer_width / 2) · n2 for s from −rear_overhang
                               to the king pin, at most :data:`SIDE_SPACING` apart; the king pin's
                               distance ahead of R is where the two units' axes meet (:func:`hitch_distance`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np
from scipy.integrate import cumulative_simpson

from bayesval.errors import ParameterError
from bayesval.vehicles import validation

#: largest spacing [m] of the points along the semitrailer's inner side (the swept path's inner edge)
SIDE_SPACING = 0.2

@dataclass(frozen=True)
class BodyOutline:
    """The plan-view outline of the combination that the PBS low-speed metrics trace [m].

    Defaults: a European tractor-semitrailer at the limits of Directive 96/53/EC (as amended by (EU)
    2015/719), Annex I: 2.55 m width (1.2), 16.50 m overall length and 12.00 m from the king pin to
    the rear of the semitrailer (1.6). With Table 5.1's geometry (king pin l11 + lc12 = 3.12 m behind
    the front axle, rearmost axle lc21 + l23 = 9.40 m behind the king pin) these give the rear
    overhang 12.00 − 9.40 = 2.60 m behind the rearmost axle and the front overhang
    16.50 − 12.00 − 3.12 = 1.38 m ahead of the front axle (European cab-over tractors: about 1.4 m).
    The steer-axle track 2.05 m is the reference model's ``track11`` (wheel centres, Fancher et al.
    1986); PBS traces the outer wall of the outer steer tyre, for which set the width over the steer
    tyres (the track plus one section width, ≈ 2.44 m with 385/65 R22.5 tyres).

    Every field must be a finite number (overhangs ≥ 0, widths > 0), and the steer track may not
    exceed the tractor width (the front corner is outboard of the steer wheels).
    """

    front_overhang: float = 1.38
    tractor_width: float = 2.55
    steer_track: float = 2.05
    rear_overhang: float = 2.60
    semitrailer_width: float = 2.55

    def __post_init__(self) -> None:
        for f in fields(self):
            overhang = f.name.endswith("overhang")
            value = validation.checked_number(f.name, getattr(self, f.name), units="m", minimum=0.0,
                                              inclusive=overhang)
            object.__setattr__(self, f.name, value)
        if self.steer_track > self.tractor_width:
            raise ParameterError("steer_track", self.steer_track,
                                 f"may not exceed tractor_width = {self.tractor_width:g} m")

    def with_overrides(self, source: str | None = None, **overrides: float) -> BodyOutline:
        """A copy with some fields replaced; unknown names and inadmissible values raise
        :class:`ParameterError` naming ``source``."""
        return validation.with_overrides(self, source, overrides)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def unit_headings(t: np.ndarray, yaw_rate1: np.ndarray, articulation: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(ψ1, ψ2) [rad], (n, N): ψ1 = ∫ ψ̇1 dt from ψ1(0) = 0 by the cumulative Simpson rule on the grid
    ``t`` [s], ψ2 = ψ1 − φ (module docstring). NaN from the first NaN of ``yaw_rate1`` on."""
    r = np.atleast_2d(np.asarray(yaw_rate1, dtype=float))
    t = np.asarray(t, dtype=float)
    h = np.diff(t)
    uniform = h.size > 0 and np.allclose(h, h[0], rtol=1e-9, atol=0.0)
    # a uniform grid takes scipy's equal-interval rule: the same integral, several times faster
    psi1 = (cumulative_simpson(r, dx=float(h[0]), axis=-1, initial=0.0) if uniform
            else cumulative_simpson(r, x=t, axis=-1, initial=0.0))
    return psi1, psi1 - np.atleast_2d(np.asarray(articulation, dtype=float))


def turn_side(psi1: np.ndarray) -> np.ndarray:
    """+1 (left turn) or −1 (right turn) per row: the sign of ψ1 where |ψ1| is largest (+1 if ψ1 ≡ 0)."""
    k = np.argmax(np.nan_to_num(np.abs(psi1), nan=-1.0), axis=-1)
    return np.where(psi1[np.arange(psi1.shape[0]), k] < 0, -1.0, 1.0)


def hitch_distance(x_front, y_front, x_rear, y_rear, psi1, psi2, min_sin: float = 0.01) -> np.ndarray:
    """Distance [m] of the king pin ahead of the rearmost semitrailer axle, per row: where the axes of
    the two units meet, F − a e1 = R + b e2, so b = ((F − R) × e1) / sin φ, at the grid time with the
    largest |sin φ|; 0 where |sin φ| stays below ``min_sin`` (straight running, where the side's
    points all lie alike) or the row has NaN."""
    s = np.sin(psi1 - psi2)
    k = np.argmax(np.nan_to_num(np.abs(s), nan=-1.0), axis=-1)
    rows = np.arange(s.shape[0])
    dx = x_front[rows, k] - x_rear[rows, k]
    dy = y_front[rows, k] - y_rear[rows, k]
    sk = s[rows, k]
    with np.errstate(invalid="ignore", divide="ignore"):
        b = (dx * np.sin(psi1[rows, k]) - dy * np.cos(psi1[rows, k])) / sk
    return np.where(np.abs(sk) >= min_sin, b, 0.0)


@dataclass(frozen=True)
class OutlinePaths:
    """The traced points of one batch of runs [m], (n, N) each: the steer axle's outer wheel, the
    tractor's front outer corner, the semitrailer's rear outer corner, and the line of the semitrailer's
    inner side (``inner_base_x/y``, its point abreast of the rearmost axle) with the offsets ``side_s``
    (n, m) of its traced points along the semitrailer axis (:meth:`inner`). ``e1_start``/``e1_end``
    (n, 2): the tractor's axis at the first and last time; ``side`` (n,) as :func:`turn_side`;
    ``psi2`` (n, N)."""

    wheel_x: np.ndarray
    wheel_y: np.ndarray
    front_x: np.ndarray
    front_y: np.ndarray
    rear_x: np.ndarray
    rear_y: np.ndarray
    inner_base_x: np.ndarray
    inner_base_y: np.ndarray
    side_s: np.ndarray
    e1_start: np.ndarray
    e1_end: np.ndarray
    side: np.ndarray
    psi2: np.ndarray


def outline_paths(t: np.ndarray, run_vars: dict[str, np.ndarray], outline: BodyOutline) -> OutlinePaths:
    """The paths of the outline's points (module docstring) from a run's ``yaw_rate1``,
    ``articulation``, ``x/y_front_axle`` and ``x/y_rear_axle`` (n, N) in ``run_vars``."""
    xf, yf, xr, yr = (np.atleast_2d(np.asarray(run_vars[k], dtype=float))
                      for k in ("x_front_axle", "y_front_axle", "x_rear_axle", "y_rear_axle"))
    psi1, psi2 = unit_headings(t, run_vars["yaw_rate1"], run_vars["articulation"])
    side = turn_side(psi1)[:, None]
    c1, s1, c2, s2 = np.cos(psi1), np.sin(psi1), np.cos(psi2), np.sin(psi2)
    half_track, half1 = 0.5 * outline.steer_track, 0.5 * outline.tractor_width
    half2 = 0.5 * outline.semitrailer_width
    f, r = outline.front_overhang, outline.rear_overhang
    # outer side: −side · n = side · (sin ψ, −cos ψ)
    wheel_x, wheel_y = xf + side * half_track * s1, yf - side * half_track * c1
    front_x, front_y = xf + f * c1 + side * half1 * s1, yf + f * s1 - side * half1 * c1
    rear_x, rear_y = xr - r * c2 + side * half2 * s2, yr - r * s2 - side * half2 * c2
    # inner side: R + s e2 + side · half2 · n2, from the rear end to the king pin, s = 0 included
    b = np.nan_to_num(hitch_distance(xf, yf, xr, yr, psi1, psi2), nan=0.0)
    n_back = max(int(np.ceil(r / SIDE_SPACING)), 1)
    n_ahead = max(int(np.ceil(float(np.max(np.abs(b), initial=0.0)) / SIDE_SPACING)), 1)
    u = np.concatenate([np.linspace(-1.0, 0.0, n_back + 1)[:-1], np.linspace(0.0, 1.0, n_ahead + 1)])
    s = np.where(u[None, :] < 0, u[None, :] * r, u[None, :] * np.maximum(b, 0.0)[:, None])  # (n, m)
    return OutlinePaths(wheel_x=wheel_x, wheel_y=wheel_y, front_x=front_x, front_y=front_y, rear_x=rear_x,
                        rear_y=rear_y, inner_base_x=xr - side * half2 * s2,
                        inner_base_y=yr + side * half2 * c2, side_s=s,
                        e1_start=np.stack([c1[:, 0], s1[:, 0]], axis=-1),
                        e1_end=np.stack([c1[:, -1], s1[:, -1]], axis=-1), side=side[:, 0], psi2=psi2)
