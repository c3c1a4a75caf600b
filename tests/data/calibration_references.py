"""Reference models with known truth for the calibration tests, built on the example plug-in
``examples/custom_reference.py:SingleTrackReference`` (the single-track model under other parameters).

- ``NoisyReference``: its runs plus independent Gaussian measurement errors of known sd per channel;
- ``LimitedReference``: a reference that cannot run steering amplitudes above ``max_steer`` [rad]
  (its runs are flagged failed there, as a model outside its validity would flag them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bayesval.campaign.plugins import load_reference_class

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "custom_reference.py"
SingleTrackReference = load_reference_class(f"{EXAMPLE}:SingleTrackReference")

#: measurement-error sd per channel (SI units)
NOISE_SD = {"yaw_rate1": 1e-3, "yaw_rate2": 1e-3, "ay1": 1e-2, "ay2": 1e-2, "articulation": 1e-3}


class NoisyReference(SingleTrackReference):
    def __init__(self, seed: int = 0, **kwargs) -> None:
        super().__init__(**kwargs)
        self.seed = int(seed)

    def simulate(self, samples, manoeuvre, dt=0.01):
        run = super().simulate(samples, manoeuvre, dt)
        rng = np.random.default_rng([self.seed, int(1000 * manoeuvre.duration)])
        for name, sd in NOISE_SD.items():
            run[name] = run[name] + rng.normal(0.0, sd, run[name].shape)
        return run


class LimitedReference(SingleTrackReference):
    def __init__(self, max_steer: float = 0.1, **kwargs) -> None:
        super().__init__(**kwargs)
        self.max_steer = float(max_steer)

    def simulate(self, samples, manoeuvre, dt=0.01):
        run = super().simulate(samples, manoeuvre, dt)
        if np.max(np.abs(run["steer"].values)) > self.max_steer:
            run["failed"][:] = True
            run["failure_reason"][:] = f"steering beyond {self.max_steer} rad is outside its validity"
        return run
