"""The reference model's validity envelope: per sample, which condition it left it by, and when.

A run outside the envelope is not a failure (it completes, except a rollover, which stops it), but
its numbers are no longer those of a truck: the model has no equations for what happens next.
Four conditions, each checked at every grid point, each with a documented threshold:

- **wheel lift** (:data:`WHEEL_LIFT`): the lateral load-transfer ratio LTR = Σ(Fz,right − Fz,left) /
  ΣFz of an axle group (steer, drive, tridem) reaches ±1 (:data:`LIFT_LTR`): every wheel on one side
  of the group is off the ground. The kernel then clamps the loads, but the suspension still
  rolls the body as if the wheels touched the road (linear roll model), so roll and load transfer
  are no longer physical. (A single tridem axle may lift earlier, ``wheel_lift_time``; its two
  neighbours still carry that side.)
- **rollover** (:data:`ROLLOVER`): |roll angle| of either unit beyond ``ReferenceParams.roll_limit``
  (0.35 rad ≈ 20°); the integration stops there (failure code ``ROLLED_OVER``). At the first wheel
  lift the sprung masses of this model roll 0.005 (empty) to 0.025 rad (laden), and a laden truck
  held at 0.3 rad steer and 80 km/h beyond it reaches 0.045 rad, so 0.35 rad is far beyond any roll
  of a unit still on its wheels; the small-angle roll equations are off by 2 % (sin φ) and 6 %
  (cos φ) there.
- **tyre saturation on every axle of a unit** (:data:`TYRE_SATURATION`): every wheel position of the
  tractor (steer and drive) or of the semitrailer (all three tridem axles) is saturated, i.e. the
  local slope of its Magic-Formula curve ∂Fy/∂α has fallen to :data:`SATURATION_SLOPE` = 10 % of its
  cornering stiffness Ky at its load (:func:`bayesval.vehicles.tyres.slope_ratio_nb`); a lifted wheel
  counts as saturated. More slip then hardly gives more force, so the unit slides (plough-out,
  spin-out or trailer swing) and the single-track model's linear Ky α stands for nothing. On a curve
  with a peak (C = PCY1 > 1) the slope is 0 at the peak, and 10 % is reached before it, at 91–97 %
  of the peak force (C = 1.1–1.6); the default tyre (C = 0.548) has no peak — Fy rises toward
  D sin(Cπ/2) = 0.76 D — and reaches 10 % at tan α ≈ 0.20–0.22 (80 % of that limit) for loads of
  16–28 kN.
  Not checked with ``linear_tyres`` (a linear tyre never saturates).
- **jack-knife** (:data:`JACKKNIFE`): |articulation| beyond :data:`JACKKNIFE_ARTICULATION` = 90°,
  the semitrailer's axis across the tractor's. Real combinations reach their articulation stop
  (the cab or the chassis hits the semitrailer) about there, and the model has no contact. A
  legitimate tight manoeuvre stays well below: in a steady turn with the king pin on a 10 m radius
  (inside the EU 12.5 m turning circle) the kinematic articulation of this combination is ≈ 57°:
  asin(8.1/10) for the 8.1 m from king pin to tridem centre, plus 3° for the king pin's 0.58 m
  ahead of the drive axle.

Codes are bit flags (a sample may meet several conditions); :func:`assess` gives them with the first
time of each and one reason line per condition, earliest first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bayesval.vehicles.outputs import AXLE_GROUPS

WHEEL_LIFT = 1        #: an axle group's |LTR| reached 1
ROLLOVER = 2          #: |roll angle| beyond roll_limit (integration stopped)
TYRE_SATURATION = 4   #: every tyre of a unit saturated
JACKKNIFE = 8         #: |articulation| beyond JACKKNIFE_ARTICULATION

#: bit -> (name in flag_meanings, words in a reason)
CONDITIONS: dict[int, tuple[str, str]] = {
    WHEEL_LIFT: ("wheel_lift", "wheel lift"),
    ROLLOVER: ("rollover", "rollover"),
    TYRE_SATURATION: ("tyre_saturation", "tyre saturation"),
    JACKKNIFE: ("jackknife", "jack-knife"),
}

#: |LTR| at which a group counts as lifted: 1 up to the rounding of the clamped loads' sum
LIFT_LTR = 1.0 - 1e-9
#: (∂Fy/∂α) / Ky at and below which a tyre counts as saturated
SATURATION_SLOPE = 0.1
#: |psi1 - psi2| [rad] beyond which the combination has jack-knifed
JACKKNIFE_ARTICULATION = 0.5 * math.pi

#: the units whose tyres are checked (the axle groups of the LTR: ``outputs.AXLE_GROUPS``)
UNITS = ("tractor", "semitrailer")
#: separator of the conditions in one sample's ``validity_reason``
REASON_SEP = "; "


@dataclass(frozen=True)
class Validity:
    """Per sample (n,): ``flags`` (bits above, 0 inside the envelope), ``time`` [s] of the first
    condition (NaN: none), ``reason`` (one entry per condition met, earliest first, joined by
    :data:`REASON_SEP`; "" inside)."""

    flags: np.ndarray
    time: np.ndarray
    reason: list[str]

    def variables(self) -> dict[str, tuple]:
        """The run Dataset's per-sample variables ``validity``, ``validity_time``, ``validity_reason``."""
        return {
            "validity": ("sample", self.flags.astype(np.int8), {
                "long_name": "conditions outside the reference model's validity envelope (0: none)",
                "flag_masks": list(CONDITIONS),
                "flag_meanings": " ".join(name for name, _ in CONDITIONS.values())}),
            "validity_time": ("sample", self.time, {
                "units": "s", "long_name": "first time the run left the validity envelope, NaN if never"}),
            "validity_reason": ("sample", np.array(self.reason, dtype=object)),
        }


def first_step(mask: np.ndarray) -> np.ndarray:
    """First index along the last axis where ``mask`` (n, n_t) holds, -1 where it never does."""
    return np.where(mask.any(axis=-1), mask.argmax(axis=-1), -1)


def _at(t: np.ndarray, step: int) -> str:
    return f"at t = {t[step]:.6g} s"


def _earliest(steps: np.ndarray, names: tuple[str, ...]) -> tuple[int, list[str]]:
    """The earliest of ``steps`` (-1: never) and the names that reach it then; (-1, []) if none."""
    hit = steps >= 0
    if not hit.any():
        return -1, []
    k = int(steps[hit].min())
    return k, [name for name, s in zip(names, steps, strict=True) if s == k]


def assess(t: np.ndarray, ltr: dict[str, np.ndarray], articulation: np.ndarray, rollover_step: np.ndarray,
           saturation_step: np.ndarray, roll_limit: float) -> Validity:
    """The validity of every sample of a run.

    ``t`` (n_t,) [s]; ``ltr`` axle group -> (n, n_t) [-]; ``articulation`` (n, n_t) [rad]
    (NaN after a failure); ``rollover_step`` (n,) grid point of a rollover, -1 none;
    ``saturation_step`` (n, 2) first grid point with every tyre of the tractor / semitrailer
    saturated, -1 none; ``roll_limit`` [rad] for the reason text.
    """
    n = articulation.shape[0]
    with np.errstate(invalid="ignore"):
        lift = np.stack([first_step(np.abs(ltr[g]) >= LIFT_LTR) for g in AXLE_GROUPS], axis=1)
        jack = first_step(np.abs(articulation) > JACKKNIFE_ARTICULATION)
    flags = np.zeros(n, np.int64)
    time = np.full(n, np.nan)
    reason = []
    for i in np.flatnonzero((lift >= 0).any(1) | (rollover_step >= 0) | (saturation_step >= 0).any(1)
                            | (jack >= 0)):
        events: list[tuple[int, int, str]] = []   # (step, bit, text)
        k, groups = _earliest(lift[i], AXLE_GROUPS)
        if k >= 0:
            where = f"{' and '.join(groups)} axle group{'s' * (len(groups) > 1)}"
            events.append((k, WHEEL_LIFT, f"wheel lift: |LTR| = 1 on the {where} {_at(t, k)}"))
        if rollover_step[i] >= 0:
            k = int(rollover_step[i])
            events.append((k, ROLLOVER, f"rollover: |roll angle| > roll_limit = {roll_limit:g} rad "
                                        f"{_at(t, k)}"))
        k, units = _earliest(saturation_step[i], UNITS)
        if k >= 0:
            events.append((k, TYRE_SATURATION, f"tyre saturation on every axle of the "
                                               f"{' and the '.join(units)} (slope of Fy below "
                                               f"{SATURATION_SLOPE:g} Ky) {_at(t, k)}"))
        if jack[i] >= 0:
            k = int(jack[i])
            events.append((k, JACKKNIFE, f"jack-knife: |articulation| > "
                                         f"{math.degrees(JACKKNIFE_ARTICULATION):g}° {_at(t, k)}"))
        events.sort()
        for _, bit, _ in events:
            flags[i] |= bit
        time[i] = t[events[0][0]]
        reason.append((int(i), REASON_SEP.join(text for _, _, text in events)))
    reasons = [""] * n
    for i, text in reason:
        reasons[i] = text
    return Validity(flags, time, reasons)


def reason_lines(reason: str) -> list[str]:
    """The conditions of one sample's ``validity_reason``, one per entry (empty inside the envelope)."""
    return [r for r in str(reason).split(REASON_SEP) if r]


def counts(flags: np.ndarray) -> dict[str, int]:
    """Samples per condition (words of :data:`CONDITIONS`) of the validity ``flags`` (n,); a sample
    that met several conditions counts under each."""
    flags = np.asarray(flags).astype(np.int64)
    return {words: int(((flags & bit) != 0).sum()) for bit, (_, words) in CONDITIONS.items()}
