"""`bayesval demo` in a fresh process: wall time with its stage breakdown (target ≤ 60 s, 2 cores).

The baseline measured in the same run is the fresh-process start-up (``bayesval --help``), so the
report separates import overhead from the study itself. ``BENCH_STUDY_SAMPLES`` overrides the
sample count (default: the study's 1000).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_SECONDS = 60.0


def _bayesval() -> list[str]:
    exe = Path(sys.executable).with_name("bayesval")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "bayesval.cli"]


def main() -> dict:
    out = Path(tempfile.mkdtemp(prefix="bench-study-"))
    try:
        t = time.perf_counter()
        subprocess.run([*_bayesval(), "--help"], check=True, capture_output=True)
        startup = time.perf_counter() - t

        cmd = [*_bayesval(), "demo", "--out", str(out / "demo")]
        if os.environ.get("BENCH_STUDY_SAMPLES"):
            cmd += ["--samples", os.environ["BENCH_STUDY_SAMPLES"]]
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t
        if proc.returncode != 0:
            raise RuntimeError(
                f"bayesval demo failed ({proc.returncode}): {proc.stdout[-2000:]}{proc.stderr[-2000:]}"
            )
        doc = json.loads((out / "demo" / "results.json").read_text())
        stages = doc["run"]["wall_seconds"]
        return {
            "samples": doc["study"]["samples"],
            "wall_seconds": wall,
            "startup_seconds_baseline": startup,
            "wall_over_startup": wall / startup,
            "stages_seconds": {k: stages[k] for k in sorted(stages)},
            "target_seconds": TARGET_SECONDS,
            "within_target": wall <= TARGET_SECONDS,
            "decisions": {tc: v["decision"] for tc, v in doc["test_cases"].items()},
        }
    finally:
        shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
