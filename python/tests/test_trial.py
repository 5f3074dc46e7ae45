"""The Python package against the command line: same tables byte for byte, the step API
against a CLI trace, Python controllers as arms, and bad input as exceptions or failed rows.

Needs the `trial` binary of the same build (TRIAL_BIN, else $CARGO_TARGET_DIR/release/trial,
else target/release/trial); .ci/run sets TRIAL_BIN."""

import copy
import math
import os
import subprocess
from pathlib import Path

import pyarrow.parquet as pq
import pytest

import trial

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "scenarios" / "smoke.toml"
SMOKE_MPC = ROOT / "scenarios" / "smoke_mpc.toml"
TABLES = ["summary.csv", "patients.csv", "summary.parquet", "patients.parquet"]


def trial_bin() -> str:
    if "TRIAL_BIN" in os.environ:
        return os.environ["TRIAL_BIN"]
    target = os.environ.get("CARGO_TARGET_DIR", str(ROOT / "target"))
    return str(Path(target) / "release" / "trial")


def cli_run(scenario, out, *extra):
    subprocess.run([trial_bin(), "run", str(scenario), "--out", str(out), "-q", *extra], check=True)


def test_the_package_imports_its_native_module():
    assert trial.PROTOCOL_VERSION == 1
    assert callable(trial._trial.run)


def test_a_run_writes_the_command_lines_bytes(tmp_path):
    cli_run(SMOKE_MPC, tmp_path / "cli", "--traces")
    result = trial.run(SMOKE_MPC, out=tmp_path / "py", traces=True)
    for name in TABLES + ["traces.parquet"]:
        assert (tmp_path / "cli" / name).read_bytes() == (tmp_path / "py" / name).read_bytes(), name
    assert result.failed == 0
    patients = result.patients.to_pandas()
    assert result.summary.num_rows == patients["arm"].nunique() > 3
    assert patients["status"].eq("ok").all()
    # A dict of the same keys is the same scenario.
    import tomllib

    spec = tomllib.loads(SMOKE.read_text())
    spec["cohort"] = str(ROOT / "cohorts" / "smoke.csv")
    cli_run(SMOKE, tmp_path / "cli_smoke")
    trial.run(spec, out=tmp_path / "dict")
    for name in TABLES:
        assert (tmp_path / "cli_smoke" / name).read_bytes() == (tmp_path / "dict" / name).read_bytes(), name


def test_traces_of_one_arm_and_patient_are_those_rows_of_the_whole_table(tmp_path):
    result = trial.run(SMOKE_MPC, out=tmp_path / "py", traces=True)
    whole = result.traces.to_pandas()
    arm, patient = whole["arm"].iloc[-1], whole["patient_id"].iloc[-1]
    one = result.traces_of(arm=arm, patient=patient).to_pandas()
    want = whole[(whole["arm"] == arm) & (whole["patient_id"] == patient)].reset_index(drop=True)
    assert len(one) == len(want) > 0
    assert one["minutes"].tolist() == want["minutes"].tolist()
    assert one["cgm_mg_dl"].equals(want["cgm_mg_dl"])
    by_arm = result.traces_of(arm=arm).to_pandas()
    assert set(by_arm["arm"]) == {arm} and len(by_arm) == (whole["arm"] == arm).sum()
    assert result.traces_of().num_rows == len(whole)


def test_env_stepped_with_a_cli_traces_doses_reproduces_its_glucose(tmp_path):
    cli_run(SMOKE_MPC, tmp_path / "cli", "--traces")
    t = pq.read_table(tmp_path / "cli" / "traces.parquet").to_pandas()
    worst, periods = 0.0, 0
    for (arm, patient), rows in t.groupby(["arm", "patient_id"], sort=False):
        if patient not in ("vp001", "vp002"):
            continue
        env = trial.Env(SMOKE_MPC, patient, arm=arm)
        obs = env.reset()
        for row in rows.itertuples():
            assert obs is not None
            worst = max(worst, abs(obs["cgm_mg_dl"] - row.cgm_mg_dl))
            obs, info, done = env.step(row.insulin_u, row.pramlintide_mcg)
            worst = max(worst, abs(info["plasma_glucose_mg_dl"] - row.plasma_glucose_mg_dl))
            assert info["insulin_u"] == row.insulin_u
            periods += 1
        assert done and obs is None
    assert periods > 1000
    assert worst <= 1e-9, worst


class StandardTherapy:
    """The built-in standard therapy, operation for operation (examples/standard_therapy.py)."""

    def __init__(self, correction=False):
        self.correction = correction

    def reset(self, message):
        self.patient = message["patient"]

    def step(self, obs):
        basal = self.patient["basal_u_per_h"] * 5 / 60.0
        bolus = sum(m["carbs_g"] for m in obs["announced"]) / self.patient["icr_g_per_u"]
        if self.correction and obs["announced"]:
            bolus += max((obs["cgm_mg_dl"] - 120.0) / self.patient["cf_mg_dl_per_u"], 0.0)
        return basal + bolus


def arms_scenario(*arms):
    # The default (free-living) world, with one basal rate and ratio all day as the Python
    # standard therapy keeps them (the world's pump therapy otherwise follows the intraday
    # sensitivity profile).
    return {
        "name": "python_arms",
        "seed": 7,
        "cohort": str(ROOT / "cohorts" / "smoke.csv"),
        "meals": {"source": "generate", "min_days": 3, "max_days": 3},
        "sensor": {"kind": "dexcom_g6"},
        "variability": {"therapy_follows_profile": False},
        "arms": list(arms),
    }


ANNOUNCE = {"fraction": 0.7, "delay_min": 20}


def rows(result, arm):
    p = result.patients.to_pandas()
    return p[p["arm"] == arm].drop(columns=["arm"]).reset_index(drop=True)


def test_python_and_external_standard_therapy_reproduce_the_built_in_arm(tmp_path):
    spec = arms_scenario(
        {"name": "built_in", "controller": "standard_therapy",
         "standard_therapy": {"correction": True}, "announce": ANNOUNCE},
        {"name": "python", "controller": "python", "announce": ANNOUNCE},
        {"name": "external", "controller": "external", "announce": ANNOUNCE,
         "external": {"command": ["python3", str(ROOT / "examples" / "standard_therapy.py"),
                                  "--correction"]}},
    )
    result = trial.run(spec, controllers={"python": StandardTherapy(correction=True)}, threads=2)
    assert result.failed == 0
    built_in = rows(result, "built_in")
    assert built_in.equals(rows(result, "python"))
    assert built_in.equals(rows(result, "external"))


class Answers:
    """A controller that answers `answer` at every step (or raises it)."""

    def __init__(self, answer):
        self.answer = answer

    def reset(self, message):
        pass

    def step(self, obs):
        if isinstance(self.answer, Exception):
            raise self.answer
        return self.answer


@pytest.mark.parametrize(
    "answer, reason",
    [
        (math.nan, "insulin_u = NaN"),
        (-1.0, "insulin_u = -1"),
        ((0.1, -2.0), "pramlintide_mcg = -2"),
        ("lots", "`lots` is not a number"),
        ({"pramlintide_mcg": 1.0}, "no `insulin_u`"),
        (ValueError("my controller is broken"), "ValueError: my controller is broken"),
    ],
)
def test_a_bad_python_controller_fails_its_patients_with_the_reason(answer, reason):
    spec = arms_scenario(
        {"name": "fine", "controller": "standard_therapy"},
        {"name": "bad", "controller": "python"},
    )
    result = trial.run(spec, controllers={"bad": Answers(answer)})
    p = result.patients.to_pandas()
    assert (p[p["arm"] == "fine"]["status"] == "ok").all()
    bad = p[p["arm"] == "bad"]
    assert len(bad) == 6 and (bad["status"] == "failed").all()
    assert bad["error"].str.contains("python controller", regex=False).all()
    assert bad["error"].str.contains(reason, regex=False).all(), bad["error"].iloc[0]
    assert result.failed == 6


def test_bad_input_raises_the_command_lines_message(tmp_path):
    spec = arms_scenario({"name": "a", "controller": "standard_therapy"})
    bad = copy.deepcopy(spec)
    bad["rescue"] = {"thresold_mg_dl": 60}
    with pytest.raises(trial.TrialError, match=r"the scenario dict:\d+:\d+: field `rescue.thresold_mg_dl`"):
        trial.run(bad)
    bad = copy.deepcopy(spec)
    bad["meals"]["min_days"] = "three"
    with pytest.raises(trial.TrialError, match=r"the scenario dict:\d+"):
        trial.run(bad)
    with pytest.raises(trial.TrialError, match="not an arm with controller"):
        trial.run(spec, controllers={"nope": StandardTherapy()})
    hosted = arms_scenario({"name": "mine", "controller": "python"})
    with pytest.raises(trial.TrialError, match="controllers="):
        trial.run(hosted)
    with pytest.raises(trial.TrialError, match="does not exist"):
        trial.run(tmp_path / "missing.toml")
    with pytest.raises(trial.TrialError, match="not in the cohort"):
        trial.Env(SMOKE, "nobody")
    env = trial.Env(SMOKE, "vp001")
    with pytest.raises(trial.TrialError, match="reset"):
        env.step(0.1)
    env.reset()
    with pytest.raises(trial.TrialError, match="finite and >= 0"):
        env.step(float("nan"))


def test_settings_metrics_and_load_run(tmp_path):
    keys = {s["key"]: s for s in trial.settings()}
    assert keys["mpc.insulin_weight"]["scope"] == "arm"
    assert keys["rescue.threshold_mg_dl"]["default"] == "70.0"
    m = trial.metrics([100.0] * 12 + [200.0] * 12)
    assert m["pct_70_180"] == pytest.approx(50.0)
    assert m["mean_mg_dl"] == pytest.approx(150.0)
    cli_run(SMOKE, tmp_path / "cli")
    loaded = trial.load_run(tmp_path / "cli")
    assert loaded.summary.num_rows == 3 and loaded.traces is None
    with pytest.raises(trial.TrialError, match="not a run directory"):
        trial.load_run(tmp_path)


def test_the_gymnasium_wrapper_steps_a_patient():
    # gymnasium is optional for users; .ci/run installs it and sets TRIAL_REQUIRE_GYMNASIUM,
    # so there this test fails rather than skips.
    if not os.environ.get("TRIAL_REQUIRE_GYMNASIUM"):
        pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    from trial.gym import TrialGym

    env = TrialGym(SMOKE, patient="vp001")
    check_env(env, skip_render_check=True)
    obs, _ = env.reset()
    assert env.observation_space.contains(obs)
    total, steps, terminated = 0.0, 0, False
    while not terminated:
        obs, r, terminated, truncated, info = env.step(env.action_space.low + 0.05)
        total += r
        steps += 1
    assert steps == trial.Env(SMOKE, "vp001").periods
    assert -steps <= total <= steps


def test_the_pid_example_runs_on_the_99_patients_and_both_ratios():
    example = ROOT / "examples" / "pid_controller.py"
    out = subprocess.run(
        ["python3", str(example), "--max-days", "3"], check=True, capture_output=True, text=True
    ).stdout
    lines = out.strip().splitlines()
    assert lines[0].split()[:3] == ["arm", "n_patients", "n_failed"]
    rows = [l.split() for l in lines[1:]]
    assert [r[0] for r in rows] == ["pid_insulin_only", "pid_pram_6", "pid_pram_9"]
    assert all(r[1] == "99" and r[2] == "0" for r in rows), out


def test_compare_to_polars_and_insulin_on_board(tmp_path):
    result = trial.run(SMOKE, out=tmp_path / "run")
    table, md = trial.compare(result, arms=["announced", "unannounced"])
    assert "unannounced" in md and table.num_rows > 0
    assert (tmp_path / "run" / "compare.md").read_text() == md
    if os.environ.get("TRIAL_REQUIRE_POLARS") or __import__("importlib").util.find_spec("polars"):
        frame = result.summary.to_polars()
        assert frame.height == 3
    with pytest.raises(trial.TrialError, match="no arm `nope`"):
        trial.compare(result, arms=["announced", "nope"])
    # Insulin on board above basal: a 1-U bolus on top of basal, then its decay.
    env = trial.Env(SMOKE, "vp001")
    env.reset()
    basal = 1.0559084575006483 * 5 / 60  # vp001 of cohorts/smoke.csv, U per period
    iob = [env.step(basal + (1.0 if k == 10 else 0.0))[1]["insulin_on_board_u"] for k in range(40)]
    assert abs(iob[5]) < 0.1 and iob[10] > 0.8 and iob[11] > iob[39] > 0.2


def test_env_steps_a_uva_padova_patient_too():
    scenario = ROOT / "scenarios" / "uva_padova_arms.toml"
    first = (ROOT / "cohorts" / "uva_padova_30.csv").read_text().splitlines()[1].split(",")[0]
    env = trial.Env(scenario, first)
    obs = env.reset()
    for _ in range(24):
        obs, info, done = env.step(0.05)
        assert math.isfinite(info["plasma_glucose_mg_dl"]) and info["plasma_glucose_mg_dl"] > 0
    assert 40 <= obs["cgm_mg_dl"] <= 400  # the scenario's Dexcom G6 model clips to 40-400


def test_the_agp_of_the_committed_trace_equals_numpy(tmp_path):
    """`trial plot --figure agp --numbers` on tests/golden/agp_trace.csv (18 days, some
    readings missing): every bin's percentiles equal numpy's (linear interpolation) to 1e-9."""
    np = pytest.importorskip("numpy")
    trace = ROOT / "tests" / "golden" / "agp_trace.csv"
    numbers = tmp_path / "agp.csv"
    subprocess.run([trial_bin(), "plot", str(trace), "--figure", "agp", "--out",
                    str(tmp_path / "agp.svg"), "--numbers", str(numbers)], check=True)
    data = np.genfromtxt(trace, delimiter=",", skip_header=1)
    minutes, glucose = data[:, 0], data[:, 1]
    kept = ~np.isnan(glucose)
    bins = ((minutes[kept] % 1440) // 5).astype(int)
    table = np.genfromtxt(numbers, delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert len(table) == 288
    for name, q in [("p05_mg_dl", 5), ("p25_mg_dl", 25), ("p50_mg_dl", 50),
                    ("p75_mg_dl", 75), ("p95_mg_dl", 95)]:
        want = np.array([np.percentile(glucose[kept][bins == b], q) for b in range(288)])
        assert np.max(np.abs(table[name] - want)) <= 1e-9, name


def test_metrics_take_nan_as_a_gap_and_refuse_what_is_no_reading():
    # pandas' missing value is NaN: a gap, as None is and as an empty cell is in a CGM file.
    with_nan = trial.metrics([120.0, 130.0, float("nan")])
    with_none = trial.metrics([120.0, 130.0, None])
    assert with_nan == with_none
    assert with_nan["pct_70_180"] == pytest.approx(100.0)
    assert with_nan["mean_mg_dl"] == pytest.approx(125.0)
    for bad, why in [(True, "is a bool"), (float("inf"), "is outside"), (5000.0, "is outside"),
                     ("high", "is not a number")]:
        with pytest.raises(trial.TrialError, match=why):
            trial.metrics([120.0, bad])


def test_a_bool_is_not_a_dose():
    spec = arms_scenario({"name": "bad", "controller": "python"})
    result = trial.run(spec, controllers={"bad": Answers(True)})
    p = result.patients.to_pandas()
    assert (p["status"] == "failed").all()
    assert p["error"].str.contains("`True` is a bool, not a number of units", regex=False).all()


def test_a_scenario_dict_is_written_by_a_toml_writer_and_its_errors_name_the_dict():
    # A key with a quote and a string with a newline: TOML as TOML requires, never a syntax
    # error or an injected table.
    spec = arms_scenario({"name": "a", "controller": "standard_therapy"})
    spec["meals"]['sou"rce'] = "x"
    with pytest.raises(trial.TrialError) as e:
        trial.run(spec)
    message = str(e.value)
    assert message.startswith("the scenario dict"), message
    assert 'sou"rce' in message and "unknown field" in message, message
    assert "trial-scenario-" not in message, message
    spec = arms_scenario({"name": "a", "controller": "standard_therapy"})
    spec["name"] = "two\nlines\n[rescue]\nenabled = false"
    with pytest.raises(trial.TrialError) as e:
        trial.run(spec)
    assert "name" in str(e.value) and "the scenario dict" in str(e.value), str(e.value)
    with pytest.raises(trial.TrialError, match="cannot be written"):
        trial.run({**arms_scenario(), "seed": float("nan")})


INTERRUPTED = """
import os, signal, sys, threading, time
import trial

class Slow:
    def reset(self, message):
        pass
    def step(self, obs):
        time.sleep(0.002)
        return 0.0

spec = {"name": "slow", "seed": 7, "cohort": sys.argv[1],
        "meals": {"source": "generate", "min_days": 3, "max_days": 3},
        "arms": [{"name": "slow", "controller": "python"}]}
threading.Timer(1.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
t0 = time.monotonic()
try:
    trial.run(spec, out=sys.argv[2], controllers={"slow": Slow()}, threads=2)
    print("finished")
except KeyboardInterrupt:
    print("interrupted after", time.monotonic() - t0 - 1.5)
result = trial.run(spec, out=sys.argv[2], controllers={"slow": Slow()}, threads=2, resume=True)
print("resumed", result.failed)
"""


def test_ctrl_c_stops_a_run_within_a_second_and_leaves_a_resumable_journal(tmp_path):
    script = tmp_path / "interrupted.py"
    script.write_text(INTERRUPTED)
    out = subprocess.run(
        ["python3", str(script), str(ROOT / "cohorts" / "smoke.csv"), str(tmp_path / "out")],
        capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("interrupted after"), out.stdout
    assert float(lines[0].split()[-1]) < 1.0, out.stdout
    assert lines[1] == "resumed 0", out.stdout


def test_the_gymnasium_wrapper_survives_a_sensor_dropout_and_honours_its_seed(tmp_path):
    if not os.environ.get("TRIAL_REQUIRE_GYMNASIUM"):
        pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    from trial.gym import TrialGym

    scenario = tmp_path / "dropout.toml"
    scenario.write_text(
        SMOKE.read_text().replace('cohort = "../cohorts/smoke.csv"',
                                  f'cohort = "{ROOT / "cohorts" / "smoke.csv"}"')
        + '\n[[hazards]]\nkind = "sensor_dropout"\nstart_min = 600\nduration_min = 60\n'
    )
    env = TrialGym(scenario, patient="vp001")
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=3)
    dropouts, terminated = 0, False
    while not terminated:
        obs, r, terminated, truncated, info = env.step(env.action_space.low + 0.05)
        assert env.observation_space.contains(obs) or terminated
        if info.get("cgm_dropout"):
            dropouts += 1
            assert r == 0.0
    assert dropouts == 12
    # The same seed, the same episode; another seed, other meals.
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    assert (first == again).all()
    traces = {}
    for seed in (3, 4):
        env.reset(seed=seed)
        carbs = []
        for _ in range(288):
            obs, *_ = env.step(env.action_space.low)
            carbs.append(float(obs[2]))
        traces[seed] = carbs
    assert traces[3] != traces[4]


def test_env_takes_the_arms_pramlintide_plan_and_insulin_on_board_curve(tmp_path):
    # Before: every Env delivered pramlintide as if the arm were independent, and reported
    # insulin on board by linear_4h whatever the arm's MPC counted.
    scenario = tmp_path / "arms.toml"
    scenario.write_text(
        SMOKE.read_text().replace('cohort = "../cohorts/smoke.csv"',
                                  f'cohort = "{ROOT / "cohorts" / "smoke.csv"}"')
        + '\n[[arms]]\nname = "ratio"\ncontroller = "standard_therapy"\n'
          '[arms.pramlintide]\ndelivery = "fixed_ratio"\nmcg_per_u = 6.0\n'
        + '\n[[arms]]\nname = "ohsu_iob"\ncontroller = "mpc"\n[arms.mpc]\niob_curve = "ohsu_2022"\n'
        + '\n[[arms]]\nname = "linear_iob"\ncontroller = "mpc"\n'
    )
    env = trial.Env(scenario, "vp001", arm="ratio")
    env.reset()
    _, info, _ = env.step(insulin_u=1.0, pramlintide_mcg=0.0)
    assert info["insulin_u"] > 0
    assert info["pramlintide_mcg"] == pytest.approx(6.0 * info["insulin_u"])
    on_board = {}
    for arm in ("ohsu_iob", "linear_iob"):
        env = trial.Env(scenario, "vp001", arm=arm)
        env.reset()
        for _ in range(12):
            _, info, _ = env.step(insulin_u=0.5)
        on_board[arm] = info["insulin_on_board_u"]
    assert on_board["ohsu_iob"] != pytest.approx(on_board["linear_iob"]), on_board


def test_numpy_bools_pandas_na_and_misspelt_reply_keys():
    import numpy as np
    assert trial.metrics([120.0, 130.0, __import__("pandas").NA]) == trial.metrics([120.0, 130.0, None])
    with pytest.raises(trial.TrialError, match="is a bool"):
        trial.metrics([120.0, np.bool_(True)])
    spec = arms_scenario({"name": "np_bool", "controller": "python"},
                         {"name": "typo", "controller": "python"})
    result = trial.run(spec, controllers={"np_bool": Answers(np.bool_(True)),
                                          "typo": Answers({"insulin_u": 0.1, "pramlintide_mg": 1.0})})
    p = result.patients.to_pandas()
    assert (p["status"] == "failed").all()
    assert p[p["arm"] == "np_bool"]["error"].str.contains("is a bool", regex=False).all()
    assert p[p["arm"] == "typo"]["error"].str.contains("`pramlintide_mg`", regex=False).all()


def test_the_gymnasium_wrapper_refuses_a_malformed_action_and_takes_any_seed():
    if not os.environ.get("TRIAL_REQUIRE_GYMNASIUM"):
        pytest.importorskip("gymnasium")
    from trial.gym import TrialGym

    env = TrialGym(SMOKE, patient="vp001")
    env.reset(seed=2**64 + 3)
    with pytest.raises(ValueError, match="shape"):
        env.step([0.05])
    obs, r, terminated, truncated, info = env.step([0.05, 0.0])
    assert not terminated


# --- trial.twin.fit --------------------------------------------------------------------

SYNTHETIC_DAY = ROOT / "tests" / "twin" / "synthetic_uva_day.csv"
SHORT = dict(walkers=8, burn_in=20, iterations=40, draws=10, base="adult#001")


def test_twin_fit_from_a_dataframe_writes_what_the_command_line_writes(tmp_path):
    import pandas as pd

    df = pd.read_csv(SYNTHETIC_DAY)
    df["time"] = pd.to_datetime(df["time"])  # datetimes are written back in the record's layout
    twin = trial.twin.fit(df, weight_kg=75, out=tmp_path / "py", **SHORT)
    assert list(twin.draws.columns)[:2] == ["patient_id", "insulin_sensitivity_x"]
    assert len(twin.draws) == 10
    assert "Twin of" in twin.report
    cli = tmp_path / "cli"
    subprocess.run(
        [trial_bin(), "twin", "fit", str(SYNTHETIC_DAY), "--weight", "75", "--base", "adult#001",
         "--walkers", "8", "--burn-in", "20", "--iterations", "40", "--draws", "10",
         "--out", str(cli)],
        check=True, capture_output=True,
    )
    for name in ["cohort.csv", "draws.csv", "fit.csv", "meals.csv"]:
        assert (twin.dir / name).read_bytes() == (cli / name).read_bytes(), name
    # The twin's cohort runs through trial.run.
    result = trial.run(ROOT / "scenarios" / "twin_example.toml", cohort=twin.cohort)
    assert result.patients.num_rows == 10 * 3


def test_twin_fit_refuses_a_record_without_basal_with_the_command_lines_message(tmp_path):
    import pandas as pd

    df = pd.read_csv(SYNTHETIC_DAY).drop(columns=["basal_u_per_h"])
    with pytest.raises(trial.TrialError, match="basal_u_per_h"):
        trial.twin.fit(df, weight_kg=75, out=tmp_path / "fit", **SHORT)
    assert not (tmp_path / "fit").exists()
    with pytest.raises(ValueError, match="unknown column"):
        trial.twin.fit(df.assign(glucose=1), weight_kg=75, **SHORT)
