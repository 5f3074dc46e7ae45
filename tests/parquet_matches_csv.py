"""Checks that every Parquet table of a run directory opens in pyarrow with the same columns
and values as its CSV twin (traces.parquet is checked for its schema and row count)."""
import csv
import math
import sys
from pathlib import Path

import pyarrow.parquet as pq

run = Path(sys.argv[1])
for name in ["patients", "summary"]:
    table = pq.read_table(run / f"{name}.parquet").to_pydict()
    with open(run / f"{name}.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    header = list(rows[0].keys())
    assert list(table.keys()) == header, f"{name}: columns {list(table.keys())} vs {header}"
    for col in header:
        values = table[col]
        assert len(values) == len(rows), f"{name}.{col}: {len(values)} rows vs {len(rows)}"
        for i, (pv, row) in enumerate(zip(values, rows)):
            cv = row[col]
            if pv is None:
                assert cv == "", f"{name}.{col}[{i}]: null vs {cv!r}"
            elif isinstance(pv, str):
                assert pv == cv, f"{name}.{col}[{i}]: {pv!r} vs {cv!r}"
            else:
                assert float(cv) == pv or (math.isnan(pv) and cv == "NaN"), f"{name}.{col}[{i}]: {pv!r} vs {cv!r}"
traces = pq.read_table(run / "traces.parquet")
expected = ["arm", "patient_id", "minutes", "cgm_mg_dl", "plasma_glucose_mg_dl", "insulin_u",
            "pramlintide_mcg", "carbs_g", "rescue_g", "mdd_bolus_u"]
assert traces.column_names == expected, traces.column_names
with open(run / "patients.csv", newline="") as f:
    steps = sum(int(r["days"]) * 288 for r in csv.DictReader(f))
assert traces.num_rows == steps, (traces.num_rows, steps)
print("parquet matches csv")
