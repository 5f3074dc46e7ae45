"""trial from Python: in-silico trials of automated insulin and pramlintide delivery.

    import trial
    result = trial.run("scenarios/fixed_ratio.toml")
    result.summary.to_pandas()

A run goes through the same code as `trial run` and writes the same files; the tables are
read back as Arrow tables (pyarrow, memory-mapped, no CSV). `trial.Env` steps one patient
every 5 minutes with your doses; `trial.twin.fit(df, weight_kg=...)` fits a person's twin; `controllers={"arm": obj}` puts your own Python object in
the loop of an arm with `controller = "python"`. python/README.md has the details.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import pyarrow.parquet as pq

from ._trial import PROTOCOL_VERSION, Env, TrialError, metrics, settings
from ._trial import scenario_toml as _scenario_toml
from ._trial import compare as _compare
from ._trial import run as _run
from . import twin  # noqa: E402  (trial.twin.fit: a person's twin)

__all__ = [
    "PROTOCOL_VERSION",
    "Env",
    "Result",
    "Table",
    "TrialError",
    "compare",
    "load_run",
    "metrics",
    "run",
    "settings",
]


class Table:
    """A pyarrow.Table (every attribute of one) with `.to_polars()` beside `.to_pandas()`."""

    def __init__(self, arrow):
        self.arrow = arrow

    def __getattr__(self, name):
        return getattr(self.arrow, name)

    def to_polars(self):
        import polars  # optional: pip install polars

        return polars.from_arrow(self.arrow)

    def __repr__(self) -> str:
        return repr(self.arrow)


class Result:
    """A run's output directory and its tables (pyarrow.Table; `.to_pandas()` on each)."""

    def __init__(self, out: Union[str, os.PathLike], failed: int = 0, _keep=None):
        self.out = Path(out)
        self.failed = failed
        self._keep = _keep  # a temporary directory lives as long as its result

    def _table(self, name: str):
        path = self.out / f"{name}.parquet"
        if not path.exists():
            return None
        return Table(pq.read_table(path, memory_map=True))

    @property
    def summary(self):
        """One row per arm (summary.parquet)."""
        return self._table("summary")

    @property
    def patients(self):
        """One row per (arm, patient) (patients.parquet)."""
        return self._table("patients")

    @property
    def traces(self):
        """Every 5-minute period of every patient (traces.parquet), or None without traces."""
        return self._table("traces")

    def traces_of(self, arm=None, patient=None):
        """The rows of traces.parquet of one arm and/or one patient (None without traces),
        read with a filter: the file's rows are sorted by arm and patient, so only the row
        groups that hold them are decoded, and the arm, patient and hazard columns stay
        dictionary-encoded rather than a string per row."""
        path = self.out / "traces.parquet"
        if not path.exists():
            return None
        filters = [(c, "=", v) for c, v in (("arm", arm), ("patient_id", patient)) if v is not None]
        names = set(pq.read_schema(path).names)
        table = pq.read_table(
            path,
            filters=filters or None,
            read_dictionary=[c for c in ("arm", "patient_id", "hazard") if c in names],
        )
        return Table(table)

    def __repr__(self) -> str:
        return f"trial.Result({str(self.out)!r}, failed={self.failed})"


def load_run(out: Union[str, os.PathLike]) -> Result:
    """The tables of a run directory written by `trial run` or `trial.run`."""
    out = Path(out)
    if not (out / "summary.parquet").exists():
        raise TrialError(f"{out}: not a run directory (no summary.parquet)")
    return Result(out)


def compare(run, run2=None, *, arms=None, metrics=None, out=None):
    """`trial compare`: paired statistics between arms of one run (the first arm is the
    reference) or the same arms of two runs; returns (table, markdown) and writes compare.csv
    and compare.md into `out` (default: the first run's directory)."""
    import pyarrow.csv

    def path(r):
        return None if r is None else os.fspath(r.out if isinstance(r, Result) else r)

    md = _compare(path(run), path(run2), arms=arms, metrics=metrics, out=path(out))
    where = Path(path(out) or path(run))
    return Table(pyarrow.csv.read_csv(where / "compare.csv")), md


# Keys whose values are files, relative to the scenario; in a dict they are relative to the
# current directory and are made absolute before the scenario is written out.
_PATH_KEYS = {("cohort",), ("meals", "path"), ("arms", "mdd", "model")}


def run(
    scenario: Union[str, os.PathLike, Mapping[str, Any]],
    threads: Optional[int] = None,
    out: Optional[Union[str, os.PathLike]] = None,
    *,
    settings: Optional[Union[str, os.PathLike]] = None,
    cohort: Optional[Union[str, os.PathLike]] = None,
    traces: bool = False,
    resume: bool = False,
    controllers: Optional[Mapping[str, Any]] = None,
) -> Result:
    """Runs a scenario (a TOML file, or a dict of the same keys) as `trial run` does.

    out: the output directory (default: a temporary one, removed with the result).
    controllers: for each arm with `controller = "python"`, an object with `reset(message)`
    and `step(observation) -> insulin_u | (insulin_u, pramlintide_mcg) | dict`; each patient
    gets its own deep copy. Refused input raises TrialError with the command line's message.
    """
    keep = None
    if out is None:
        keep = tempfile.TemporaryDirectory(prefix="trial-run-")
        out = Path(keep.name) / "run"
    written = None
    if isinstance(scenario, Mapping):
        written = tempfile.TemporaryDirectory(prefix="trial-scenario-")
        path = Path(written.name) / "scenario.toml"
        path.write_text(_to_toml(_absolute_paths(scenario)))
        scenario = path
    try:
        return _run_file(scenario, out, keep, threads, settings, cohort, traces, resume, controllers)
    except TrialError as e:
        if written is None:
            raise
        # The file named is a temporary one, gone when this returns: name the dict instead,
        # with the TOML line the message's line number points at.
        raise TrialError(_about_dict(str(e), Path(scenario))) from None
    finally:
        if written is not None:
            written.cleanup()


def _about_dict(message: str, path: Path) -> str:
    text = path.read_text() if path.exists() else ""
    rest = message
    if message.startswith(str(path)):
        rest = message[len(str(path)):]
    line = None
    if rest.startswith(":"):
        number = rest[1:].split(":", 1)[0]
        if number.isdigit():
            line = int(number)
    about = "the scenario dict" + rest
    lines = text.splitlines()
    if line is not None and 1 <= line <= len(lines):
        about += f" (line {line} of the TOML written from it: {lines[line - 1][:80]!r})"
    return about


def _run_file(scenario, out, keep, threads, settings, cohort, traces, resume, controllers) -> Result:
    failed = _run(
        os.fspath(scenario),
        os.fspath(out),
        threads=threads,
        settings=None if settings is None else os.fspath(settings),
        cohort=None if cohort is None else os.fspath(cohort),
        traces=traces,
        resume=resume,
        controllers=dict(controllers or {}),
    )
    return Result(out, failed, keep)


def _absolute_paths(d: Mapping[str, Any], at: tuple = ()) -> dict:
    out = {}
    for k, v in d.items():
        key = at + (k,)
        if isinstance(v, Mapping):
            out[k] = _absolute_paths(v, key)
        elif isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v):
            out[k] = [_absolute_paths(x, key) for x in v]
        elif key in _PATH_KEYS and isinstance(v, (str, os.PathLike)):
            out[k] = os.path.abspath(os.fspath(v))
        else:
            out[k] = v
    return out


def _plain(v: Any, at: str) -> Any:
    """A scenario value as JSON-ready data (paths as strings); NaN, None and other types are
    refused here, with the key, rather than written."""
    if isinstance(v, bool) or isinstance(v, (int, str)):
        return v
    if isinstance(v, float):
        if not math.isfinite(v):
            raise TrialError(f"scenario dict: {at}: {v} cannot be written in a scenario")
        return v
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    if isinstance(v, Mapping):
        return {str(k): _plain(x, f"{at}.{k}" if at else str(k)) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x, f"{at}[{i}]") for i, x in enumerate(v)]
    raise TrialError(f"scenario dict: {at}: a value of type {type(v).__name__} is not TOML")


def _to_toml(d: Mapping[str, Any]) -> str:
    """A scenario dict as TOML, written by the TOML writer of the native module (keys and
    strings quoted and escaped as TOML requires)."""
    return _scenario_toml(json.dumps(_plain(d, "")))
