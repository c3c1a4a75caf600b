"""Run every benchmark module ``bench/bench_*.py`` (each defines ``main() -> dict``), print a summary
and write ``bench/results/<name>.json``. ``python bench/run.py NAME ...`` runs only those."""

from __future__ import annotations

import importlib.util
import json
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    wanted = set(argv)
    (HERE / "results").mkdir(exist_ok=True)
    failures = 0
    for path in sorted(HERE.glob("bench_*.py")):
        name = path.stem.removeprefix("bench_")
        if wanted and name not in wanted:
            continue
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        print(f"== {name}", flush=True)
        t0 = time.perf_counter()
        try:
            result = module.main()
        except Exception as exc:  # a failing benchmark is reported, the others still run
            failures += 1
            result = {"error": f"{type(exc).__name__}: {exc}"}
        result["_meta"] = {"wall_seconds": time.perf_counter() - t0, "python": platform.python_version(),
                           "machine": platform.machine(), "time": time.strftime("%Y-%m-%dT%H:%M:%S")}
        (HERE / "results" / f"{name}.json").write_text(json.dumps(result, indent=2, default=float))
        print(json.dumps(result, indent=2, default=float), flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
