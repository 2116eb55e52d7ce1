"""Benchmark: start-up of the `walker` command against the import of typer, rich and numpy.

Run: python benchmarks/bench_cli.py [--repeat 7]

Each command is a fresh interpreter (what a user waits for), timed from process start to exit;
the best of `--repeat` runs of each is kept (the machine is shared; the best run is the least
disturbed). The floor is `python -c "import typer, rich.console, numpy"`: a CLI built on them
cannot start faster. Printed as ratios to that floor, all measured in this one run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

COMMANDS = {
    "floor: import typer, rich, numpy": ["-c", "import typer, rich.console, numpy"],
    "walker --help": ["-m", "walker.cli", "--help"],
    "walker sim --list": ["-m", "walker.cli", "sim", "--list"],
    "walker --version": ["-m", "walker.cli", "--version"],
}


def best_time(args: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, *args], check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    results = {name: best_time(cmd, args.repeat) for name, cmd in COMMANDS.items()}
    floor = results["floor: import typer, rich, numpy"]
    print(f"{'command':36s} {'best (s)':>9s} {'/ floor':>8s}")
    for name, t in results.items():
        print(f"{name:36s} {t:9.3f} {t / floor:8.2f}")


if __name__ == "__main__":
    main()
