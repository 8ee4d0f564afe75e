"""Dataset benchmarks: collection throughput and sampler cost per batch (``make bench``)."""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from covert_hunt.config import EnvConfig
from covert_hunt.data.collect import collect, fit_normalisers
from covert_hunt.data.samplers import TrajectoryWindows, Transitions
from covert_hunt.data.schema import read_dataset, write_dataset


def main() -> None:
    cfg = EnvConfig()
    start = time.perf_counter()
    arrays, episodes, attrs = collect(cfg, "mixed", 64, seed=0, target="scripted")
    wall = time.perf_counter() - start
    n = arrays["actions"].shape[0]
    print(f"collect mixed, 64 episodes (scripted evader): {wall:.1f} s, {n / wall:,.0f} transitions/s")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.h5"
        t0 = time.perf_counter()
        write_dataset(path, arrays, episodes, attrs, fit_normalisers(arrays))
        t1 = time.perf_counter()
        ds = read_dataset(path)
        t2 = time.perf_counter()
        print(f"write {t1 - t0:.2f} s, read + verify {t2 - t1:.2f} s, {path.stat().st_size / 1e6:.1f} MB "
              f"for {n:,} transitions")
    rng = np.random.default_rng(0)
    for name, sampler in (("TrajectoryWindows(H=40), batch 32", TrajectoryWindows(ds, horizon=40)),
                          ("Transitions, batch 256", Transitions(ds))):
        batch = 32 if "Windows" in name else 256
        times = []
        for _ in range(5):
            t = time.perf_counter()
            for _ in range(200):
                sampler.sample(batch, rng)
            times.append((time.perf_counter() - t) / 200)
        print(f"{name:38s} {statistics.median(times) * 1e6:8.1f} us per batch (median of 5 x 200)")


if __name__ == "__main__":
    main()
