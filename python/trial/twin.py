"""A person's twin from Python (docs/twin.md): `fit` a UVA/Padova twin to a record, as
`trial twin fit` does, and get its posterior draws as a table and its cohort, which
`trial.run(scenario, cohort=twin.cohort)` runs."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Union

import pandas as pd

from ._trial import twin_fit as _twin_fit

# The record's columns (docs/twin.md, "The record"), in the order they are written.
_COLUMNS = ["time", "cgm_mg_dl", "cgm_mmol_l", "carbs_g", "bolus_u", "basal_u_per_h"]


@dataclass
class Twin:
    """A fitted twin: its directory, cohort files, draws and report."""

    dir: Path
    draws: pd.DataFrame
    report: str
    printed: list = field(default_factory=list)
    _keep: Any = None

    @property
    def cohort(self) -> Path:
        """The posterior draws as a UVA/Padova cohort (`trial.run(..., cohort=twin.cohort)`)."""
        return self.dir / "cohort.csv"

    @property
    def map_cohort(self) -> Path:
        """The MAP twin as a one-patient cohort."""
        return self.dir / "map.csv"

    @property
    def meals(self) -> Path:
        """The record's meals as a scenario's meal file."""
        return self.dir / "meals.csv"


def _write_record(df: pd.DataFrame, path: Path) -> None:
    unknown = [c for c in df.columns if c not in _COLUMNS]
    if unknown:
        raise ValueError(f"record: unknown column(s) {unknown}; a record has {_COLUMNS}")
    out = df[[c for c in _COLUMNS if c in df.columns]].copy()
    if pd.api.types.is_datetime64_any_dtype(out["time"]):
        out["time"] = out["time"].dt.strftime("%Y-%m-%d %H:%M:%S")
    out.to_csv(path, index=False, float_format=None)


def fit(
    record: Union[pd.DataFrame, str, os.PathLike],
    weight_kg: float,
    out: Optional[Union[str, os.PathLike]] = None,
    *,
    draws: Optional[int] = None,
    walkers: Optional[int] = None,
    burn_in: Optional[int] = None,
    iterations: Optional[int] = None,
    seed: int = 1,
    days: Optional[float] = None,
    base: Optional[str] = None,
    population: Optional[Union[str, os.PathLike]] = None,
    threads: Optional[int] = None,
) -> Twin:
    """Fits a twin to `record` (a DataFrame with the record's columns, `time` as text or
    datetimes, or a record CSV's path). `out`: the fit's directory (default: a temporary one,
    kept as long as the returned Twin). The options are `trial twin fit`'s; refused input
    raises TrialError with the command line's message."""
    keep = None
    if out is None:
        keep = tempfile.TemporaryDirectory(prefix="trial-twin-")
        out = Path(keep.name) / "fit"
    with tempfile.TemporaryDirectory(prefix="trial-record-") as tmp:
        if isinstance(record, pd.DataFrame):
            path = Path(tmp) / "record.csv"
            _write_record(record, path)
        else:
            path = Path(record)
        printed = _twin_fit(
            str(path),
            float(weight_kg),
            str(out),
            draws=draws,
            walkers=walkers,
            burn_in=burn_in,
            iterations=iterations,
            seed=seed,
            days=days,
            base=base,
            population=None if population is None else str(population),
            threads=threads,
        )
    out = Path(out)
    return Twin(
        dir=out,
        draws=pd.read_csv(out / "draws.csv"),
        report=(out / "fit.md").read_text(),
        printed=list(printed),
        _keep=keep,
    )
