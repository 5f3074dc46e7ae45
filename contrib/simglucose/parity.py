#!/usr/bin/env python3
"""Sets trial's UVA/Padova plant beside simglucose's own patient on the parity day of
scenarios/uva_padova/simglucose_parity.toml (README, "A second population").

    pip install simglucose pyarrow
    trial run scenarios/uva_padova/simglucose_parity.toml --traces --out runs/simglucose_parity
    python3 contrib/simglucose/parity.py runs/simglucose_parity/traces.parquet

Runs simglucose's T1DPatient minute by minute (its own integrator), constant basal u2ss, the
scenario's meals handed to the patient in their minute (it eats them at 5 g/min), and prints
the largest difference in plasma glucose per patient over every 5-min sample.
"""
import csv
import logging
import sys
from pathlib import Path

import pyarrow.parquet as pq
from simglucose.patient.t1dpatient import Action, T1DPatient

logging.disable(logging.CRITICAL)
ROOT = Path(__file__).resolve().parents[2]
MEALS = ROOT / "scenarios/uva_padova/parity_meals.csv"


def meals():
    with open(MEALS, newline="") as f:
        return {int(r["minutes"]): float(r["carbs_g"]) for r in csv.DictReader(f)}


def simglucose_day(name, eat):
    """Plasma glucose (mg/dL) at minutes 0, 5, ..., 1435."""
    patient = T1DPatient.withName(name)
    basal_u_per_min = patient._params.u2ss * patient._params.BW / 6000
    out = {}
    for t in range(1440):
        if t % 5 == 0:
            out[t] = float(patient.state[3] / patient._params.Vg)
        patient.step(Action(insulin=basal_u_per_min, CHO=eat.get(t, 0.0)))
    return out


def main(traces):
    table = pq.read_table(traces, columns=["patient_id", "minutes", "plasma_glucose_mg_dl"])
    ours = {}
    for pid, m, g in zip(*(table.column(c).to_pylist() for c in table.column_names)):
        ours.setdefault(pid, {})[m] = g
    eat = meals()
    worst_all = 0.0
    for pid in sorted(ours):
        ref = simglucose_day(pid, eat)
        worst, at = max((abs(ours[pid][m] - ref[m]), m) for m in ref)
        worst_all = max(worst_all, worst)
        print(f"{pid:16} largest difference {worst:.4f} mg/dL at minute {at}")
    print(f"all patients: {worst_all:.4f} mg/dL")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
