"""The ISO/PBS suite study (``bayesval/studies/iso_pbs_suite.toml``: 6 manoeuvres × 3 test cases)
end to end (``bayesval run``: campaign, analysis, report) against the default single-manoeuvre study
in the same run, each in a fresh process; reported as the ratio of their wall times (the machine is
shared, so absolute seconds are only indicative; target for the suite ≤ 60 s).

``BENCH_SUITE_SAMPLES`` overrides the sample count of both (default 1000).
"""

from __future__ import annotations

import importlib.resources
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_SECONDS = 60.0


def _run(study: str, out: Path, samples: int) -> float:
    exe = Path(sys.executable).with_name("bayesval")
    cmd = [str(exe), "run", study, "--out", str(out), "--samples", str(samples), "--no-progress"]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> dict:
    samples = int(os.environ.get("BENCH_SUITE_SAMPLES", "1000"))
    studies = importlib.resources.files("bayesval").joinpath("studies")
    suite = str(studies.joinpath("iso_pbs_suite.toml"))
    with tempfile.TemporaryDirectory() as tmp:
        default = _run(str(studies.joinpath("thesis_90deg_turn.toml")), Path(tmp) / "default", samples)
        suite_s = _run(suite, Path(tmp) / "suite", samples)
    return {"samples": samples, "default_study_seconds": default, "suite_seconds": suite_s,
            "suite_over_default": suite_s / default, "suite_target_seconds": TARGET_SECONDS,
            "suite_within_target": suite_s <= TARGET_SECONDS}


if __name__ == "__main__":
    print(main())
