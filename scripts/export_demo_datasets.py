"""Write the relative differences d of the default study's campaign to ``tests/data/demo_d.npz``.

The numerical tests of the hypothesis package run on these 24 datasets (3 test cases × 8 metrics,
1000 samples each) so that they do not change when the vehicle models do (e.g. a recalibration).
Keys: ``"<TC>/<metric>"`` (usable d of that metric) and ``payload_fraction``.

    python scripts/export_demo_datasets.py CAMPAIGN_DIR [OUT.npz]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from bayesval.campaign import load_campaign


def main(campaign_dir: str, out: str = "tests/data/demo_d.npz") -> None:
    ds = load_campaign(campaign_dir)
    arrays = {}
    for tc in ds["test_case"].values:
        for metric in ds["metric"].values:
            d = np.asarray(ds["d"].sel(test_case=tc, metric=metric).values, dtype=float)
            arrays[f"{tc}/{metric}"] = d[np.isfinite(d)]
    arrays["payload_fraction"] = np.asarray(ds["payload_fraction"].values, dtype=float)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **arrays)
    print(f"wrote {out}: {len(arrays) - 1} datasets")


if __name__ == "__main__":
    main(*sys.argv[1:])
