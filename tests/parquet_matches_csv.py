"""Checks that every Parquet table of a run directory opens in pyarrow with the same columns
and values as its CSV twin (traces.parquet is checked for its schema and row count), and that
what users do first works: filtering by arm in pyarrow and pandas, pyarrow.compute on text
columns (text must be plain or large strings, not Arrow's string_view, which older and
some current readers cannot filter)."""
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
            "pramlintide_mcg", "carbs_g", "rescue_g", "mdd_bolus_u", "exercise_pct_vo2max"]
assert traces.column_names == expected, traces.column_names
with open(run / "patients.csv", newline="") as f:
    steps = sum(int(r["days"]) * 288 for r in csv.DictReader(f))
assert traces.num_rows == steps, (traces.num_rows, steps)
import pyarrow as pa
import pyarrow.compute as pc
for name in ["patients", "summary", "traces"]:
    path = run / f"{name}.parquet"
    table = pq.read_table(path)
    for field in table.schema:
        assert not str(field.type).startswith("string_view"), f"{name}.{field.name}: {field.type}"
    arm = table.column("arm")[0].as_py()
    filtered = pq.read_table(path, filters=[("arm", "=", arm)])
    want = sum(1 for v in table.column("arm").to_pylist() if v == arm)
    assert filtered.num_rows == want, (name, filtered.num_rows, want)
    assert pc.sum(pc.equal(table.column("arm"), arm)).as_py() == want
    try:
        import pandas as pd
    except ImportError:
        continue
    frame = pd.read_parquet(path, filters=[("arm", "=", arm)])
    assert len(frame) == want, (name, len(frame), want)
print("parquet matches csv; filters and compute work on", pa.__version__)
