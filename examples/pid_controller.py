#!/usr/bin/env python3
"""A PID controller of your own, in the loop of `trial` (python/README.md): no meal
announcements, insulin relative to the patient's basal rate, run on the 99 committed OHSU
patients with insulin only and with pramlintide co-formulated at the paper's 6:1 and at 9:1.

    pip install ./python && python3 examples/pid_controller.py [--max-days 12]

The gains are an illustration, not a tuned controller."""

import sys
from pathlib import Path

import trial


class Pid:
    def __init__(self, kp=0.02, ki=0.00005, kd=0.5, target_mg_dl=120.0):
        self.kp, self.ki, self.kd, self.target = kp, ki, kd, target_mg_dl

    def reset(self, message):
        self.basal_u = message["patient"]["basal_u_per_h"] * 5 / 60.0  # per 5-min period
        self.integral, self.last = 0.0, None

    def step(self, obs):
        cgm = obs["cgm_mg_dl"]
        error = cgm - self.target
        self.integral = min(max(self.integral + 5 * error, -20000.0), 20000.0)  # mg/dL x min
        slope = 0.0 if self.last is None else (cgm - self.last) / 5  # mg/dL per min
        self.last = cgm
        factor = 1 + self.kp * error + self.ki * self.integral + self.kd * slope
        return max(0.0, self.basal_u * factor) if cgm >= 80 else 0.0  # units this period


def scenario(max_days: int) -> dict:
    root = Path(__file__).resolve().parents[1]
    arm = {"controller": "python", "announce": {"fraction": 0.0}}
    pram = lambda ratio: {"pramlintide": {"delivery": "fixed_ratio", "mcg_per_u": ratio}}
    return {
        "name": "pid",
        "cohort": str(root / "cohorts" / "ohsu99.csv"),
        "meals": {"source": "generate", "min_days": min(3, max_days), "max_days": max_days},
        "arms": [
            {"name": "pid_insulin_only", **arm},
            {"name": "pid_pram_6", **arm, **pram(6.0)},
            {"name": "pid_pram_9", **arm, **pram(9.0)},
        ],
    }


def main() -> None:
    max_days = int(sys.argv[sys.argv.index("--max-days") + 1]) if "--max-days" in sys.argv else 12
    pid = Pid()
    result = trial.run(scenario(max_days), controllers={a: pid for a in
                       ["pid_insulin_only", "pid_pram_6", "pid_pram_9"]})
    columns = ["arm", "n_patients", "n_failed", "pct_70_180_mean", "pct_below_70_mean", "mean_mg_dl_mean"]
    print(result.summary.select(columns).to_pandas().to_string(index=False))


if __name__ == "__main__":
    main()
