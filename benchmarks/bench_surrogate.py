"""Speed of the LSTM surrogate vs the detailed building model, side by side in one run.

    python benchmarks/bench_surrogate.py [checkpoint=<surrogate.pt>] [batch_sizes=1,64] [repeats=3] [threads=1] [out=bench_surrogate.json]

Without ``checkpoint`` it uses the cached default surrogate (fitting it when missing). Times one
season (2002 h) for each batch size: BuildingModel.simulate and BuildingModel.step hour by hour
vs Surrogate.step hour by hour (carried LSTM state, the environment's way) and
Surrogate.predict_sequence (the same streaming computation in one call). See
torchdh/surrogate/bench.py.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import torch


def main(argv: list[str]) -> dict:
    args = dict(a.split("=", 1) for a in argv)
    torch.set_num_threads(int(args.get("threads", 1)))
    from torchdh.config import compose_config
    from torchdh.surrogate import load_surrogate
    from torchdh.surrogate.api import load_or_fit_surrogate
    from torchdh.surrogate.bench import speed_comparison

    cache = os.environ.get("TORCHDH_CACHE", str(Path.cwd() / ".cache" / "torchdh"))
    cfg = compose_config(config_name="fit_surrogate", overrides=[f"paths.cache_dir={cache}"])
    path = args.get("checkpoint") or load_or_fit_surrogate(cfg)
    batch_sizes = [int(b) for b in args.get("batch_sizes", "1,64").split(",")]
    result = {"checkpoint": str(path), **speed_comparison(load_surrogate(path), cfg, batch_sizes, int(args.get("repeats", 3)))}
    text = json.dumps(result, indent=2)
    Path(args.get("out", "bench_surrogate.json")).write_text(text + "\n")
    print(text)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
