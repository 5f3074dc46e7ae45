#!/usr/bin/env python3
"""Benchmark: what a controller outside the library costs. Runs the same standard therapy
on the 99 committed patients (3 days each, 2 threads) as the built-in arm, as a Python object
(`controller = "python"`) and as a child process (`controller = "external"`), and steps one
patient through `trial.Env`; prints the median of 3 runs per patient-day and per call.

    pip install ./python && python3 python/benchmarks/controllers.py
"""

import statistics
import sys
import time
from pathlib import Path

import trial

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python" / "tests"))
from test_trial import StandardTherapy  # noqa: E402  the same re-implementation the tests use

DAYS, PATIENTS, RUNS = 3, 99, 3


def scenario(arm: dict) -> dict:
    return {
        "name": "bench_controllers",
        "cohort": str(ROOT / "cohorts" / "ohsu99.csv"),
        "meals": {"source": "generate", "min_days": DAYS, "max_days": DAYS},
        "arms": [{"name": "arm", **arm}],
    }


def median_s(f) -> float:
    times = []
    for _ in range(RUNS):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    example = str(ROOT / "examples" / "standard_therapy.py")
    arms = {
        "built-in": ({"controller": "standard_therapy"}, None),
        "python": ({"controller": "python"}, {"arm": StandardTherapy()}),
        "external": ({"controller": "external", "external": {"command": ["python3", example]}}, None),
    }
    patient_days = DAYS * PATIENTS
    base = None
    for name, (arm, controllers) in arms.items():
        s = median_s(lambda: trial.run(scenario(arm), threads=2, controllers=controllers))
        base = base or s
        print(f"{name:9s} arm: {1000 * s / patient_days:8.3f} ms per patient-day "
              f"({s / base:6.1f} x built-in; {s:.2f} s for {patient_days} patient-days)")
    env = trial.Env(ROOT / "scenarios" / "smoke.toml", "vp001")

    def episode():
        env.reset()
        for _ in range(env.periods):
            env.step(0.05)

    s = median_s(episode)
    print(f"Env.step: {1e6 * s / env.periods:.1f} us per call ({env.periods} calls per episode)")


if __name__ == "__main__":
    main()
