"""Benchmark of `walker identify` (SPEC 4): 63 demonstrations of 20 s at 100 Hz.

Writes 7 movements x 3 speeds x 3 repetitions (the thesis' protocol, 5.3) as CSV into a temporary
folder, then times, in-process and best of several runs:

- `walker identify DIR --json` end to end through the CLI (load + fit + validate + JSON);
- the phases: loading the CSV files, and `identify` (pre-processing, both equalisation modes
  per movement, stacked fits, validation of every recording);
- the core least squares (`fit_first_order`) on the stacked design, in samples per second.

Run: `python benchmarks/bench_identify.py [--repeats N]`. Target: under 2 s end to end.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from walker.learn.identification import (
    ANGULAR_MOVEMENTS,
    LINEAR_MOVEMENTS,
    fit_first_order,
    identify,
    prepare_recording,
)
from walker.learn.recordings import load_recordings, write_csv
from walker.learn.synthetic_recordings import synthesize_set

MOVEMENTS = LINEAR_MOVEMENTS + ANGULAR_MOVEMENTS + ("l_curve_left",)
TARGET_S = 1.5


def best_of(repeats: int, fn: Callable[[], object]) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    from typer.testing import CliRunner

    from walker.cli.app import app

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        recs = synthesize_set(MOVEMENTS, np.random.default_rng(2021), repetitions=3,
                              duration_s=20.0, rate_hz=100.0)
        for rec in recs:
            write_csv(rec, folder / rec.path.name)
        n_samples = sum(r.n_samples for r in recs)
        print(f"{len(recs)} recordings, {n_samples} samples ({n_samples / len(recs):.0f} each)")

        runner = CliRunner()

        def cli() -> dict:
            result = runner.invoke(app, ["identify", str(folder), "--json"])
            if result.exit_code != 0:
                raise SystemExit(f"walker identify failed: {result.output}")
            return json.loads(result.stdout)

        t_cli, data = best_of(args.repeats, cli)
        t_load, loaded = best_of(args.repeats, lambda: load_recordings([folder], min_samples=51))
        t_fit, _ = best_of(args.repeats, lambda: identify(loaded.recordings))  # type: ignore[union-attr]

        design = np.vstack([prepare_recording(r).design("linear")
                            for r in loaded.recordings  # type: ignore[union-attr]
                            if r.movement in LINEAR_MOVEMENTS])
        reps = max(args.repeats, 20)
        t_ls, _ = best_of(reps, lambda: fit_first_order(design[:, 0], design[:, 1], design[:, 2]))

    lin, ang = data["linear"], data["angular"]  # type: ignore[index]
    print(f"identified: m = {lin['mass_kg']:.2f} kg, b_l = {lin['damping_ns_per_m']:.2f} N·s/m, "
          f"J = {ang['inertia_kgm2']:.3f} kg·m², b_a = {ang['damping_nms']:.3f} N·m·s "
          "(true 24.03, 33.33, 4.15, 9.34)")
    print(f"walker identify --json, end to end (in-process): {t_cli:.3f} s "
          f"(target < {TARGET_S:g} s: {'met' if t_cli < TARGET_S else 'NOT met'})")
    print(f"  load {len(recs)} CSV files:                     {t_load:.3f} s "
          f"({n_samples / t_load / 1e6:.2f} M samples/s)")
    print(f"  identify (prepare, fits, validation):     {t_fit:.3f} s "
          f"({n_samples / t_fit / 1e6:.2f} M samples/s)")
    print(f"core least squares on {design.shape[0]} stacked samples: {t_ls * 1e3:.2f} ms "
          f"({design.shape[0] / t_ls / 1e6:.1f} M samples/s)")


if __name__ == "__main__":
    main()
