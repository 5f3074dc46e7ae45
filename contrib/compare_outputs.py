#!/usr/bin/env python3
"""How far apart two output directories of `trial run` are, file by file and column by column.

    python3 contrib/compare_outputs.py OLD NEW [--glucose-tolerance 1e-9]

For every CSV and Parquet file of OLD, the same file of NEW is read and every numeric column
compared cell by cell: the number of cells that differ, the largest absolute and the largest
relative difference. Text columns must be equal. Columns of
glucose in mg/dL (named `*mg_dl*`, `glucose*` or `cgm*`) must lie within the tolerance.
Exit 1 when a file, a row or a text cell differs or a glucose column is beyond the tolerance
(docs/performance.md, "Rounding allowed to change", uses it on every committed scenario).
Needs pyarrow for the Parquet files.
"""

import argparse
import csv
import math
import sys
from pathlib import Path


def is_glucose(name: str) -> bool:
    name = name.lower()
    return "mg_dl" in name or name.startswith("glucose") or name.startswith("cgm")


def number(v):
    if v is None or v == "":
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


class Difference:
    """What differs in one column: cells, the largest absolute and relative difference."""

    def __init__(self):
        self.cells, self.abs, self.rel, self.text = 0, 0.0, 0.0, None

    def numbers(self, x: float, y: float):
        if x == y or (math.isnan(x) and math.isnan(y)):
            return
        self.cells += 1
        d = abs(x - y)
        self.abs = max(self.abs, d)
        self.rel = max(self.rel, d / max(abs(x), abs(y)))


def csv_columns(a: Path, b: Path):
    """(name, Difference) for each column of two CSV files, or an error message."""
    rows = []
    for path in (a, b):
        with open(path, newline="") as f:
            rows.append(list(csv.reader(f)))
    if not rows[0] or rows[0][0] != rows[1][0]:
        return "columns differ"
    if len(rows[0]) != len(rows[1]):
        return f"{len(rows[0]) - 1} rows against {len(rows[1]) - 1}"
    out = []
    for i, name in enumerate(rows[0][0]):
        diff = Difference()
        for ra, rb in zip(rows[0][1:], rows[1][1:]):
            x, y = ra[i], rb[i]
            if x == y:
                continue
            nx, ny = number(x), number(y)
            if nx is None or ny is None:
                diff.text = f"{x!r} against {y!r}"
                break
            diff.numbers(nx, ny)
        out.append((name, diff))
    return out


def parquet_columns(a: Path, b: Path):
    """The same for two Parquet files, a column and a batch at a time (traces are large)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    fa, fb = pq.ParquetFile(a), pq.ParquetFile(b)
    if fa.schema_arrow != fb.schema_arrow:
        return "columns differ"
    if fa.metadata.num_rows != fb.metadata.num_rows:
        return f"{fa.metadata.num_rows} rows against {fb.metadata.num_rows}"
    out = []
    for field in fa.schema_arrow:
        diff = Difference()
        batches = zip(
            fa.iter_batches(batch_size=1 << 20, columns=[field.name]),
            fb.iter_batches(batch_size=1 << 20, columns=[field.name]),
        )
        numeric = pa.types.is_floating(field.type) or pa.types.is_integer(field.type)
        for ba, bb in batches:
            x, y = ba.column(0), bb.column(0)
            if x.equals(y):
                continue
            if not numeric:
                diff.text = "text differs"
                break
            x, y = pc.cast(x, pa.float64()), pc.cast(y, pa.float64())
            differ = pc.and_(
                pc.not_equal(x, y), pc.invert(pc.and_(pc.is_nan(x), pc.is_nan(y)))
            )
            differ = pc.fill_null(differ, True)
            n = pc.sum(differ).as_py() or 0
            if n == 0:
                continue
            d = pc.abs(pc.subtract(x, y))
            scale = pc.max_element_wise(pc.abs(x), pc.abs(y))
            diff.cells += n
            diff.abs = max(diff.abs, pc.max(pc.filter(d, differ)).as_py())
            diff.rel = max(
                diff.rel, pc.max(pc.filter(pc.divide(d, scale), differ)).as_py()
            )
        out.append((field.name, diff))
    return out


def compare(old: Path, new: Path, tolerance: float) -> bool:
    ok = True
    for a in sorted(old.rglob("*")):
        if a.suffix not in (".csv", ".parquet"):
            continue
        rel = a.relative_to(old)
        b = new / rel
        if not b.exists():
            print(f"{rel}: missing in {new}")
            ok = False
            continue
        columns = csv_columns(a, b) if a.suffix == ".csv" else parquet_columns(a, b)
        if isinstance(columns, str):
            print(f"{rel}: {columns}")
            ok = False
            continue
        for name, diff in columns:
            if diff.text is not None:
                print(f"{rel}: {name}: {diff.text}")
                ok = False
            elif diff.cells:
                beyond = is_glucose(name) and not diff.abs <= tolerance
                ok &= not beyond
                flag = "  BEYOND THE TOLERANCE" if beyond else ""
                print(
                    f"{rel}: {name}: {diff.cells} cells differ, at most "
                    f"{diff.abs:.3g} ({diff.rel:.3g} relative){flag}"
                )
    return ok


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("old", type=Path)
    p.add_argument("new", type=Path)
    p.add_argument("--glucose-tolerance", type=float, default=1e-9)
    args = p.parse_args()
    return 0 if compare(args.old, args.new, args.glucose_tolerance) else 1


if __name__ == "__main__":
    sys.exit(main())
