# Common tasks. Every target builds through `cargo run --release` with the one feature set
# of the README's commands, so `cargo run`, `cargo test`, `make` and .ci/run share one build
# (in ./target, or in $CARGO_TARGET_DIR when it is set, as .ci/run does).
TRIAL := cargo run --release --quiet --

.PHONY: build test lint fmt bench smoke run cohorts golden ci paper paper-free-living report safety validate validate-plain free-living ladder figures uva-padova calibrate-a calibrate-b calibrate-d calibrate-d-free-living calibrate-w calibrate-smoke slurm-smoke fuzz-quick fuzz

build:
	cargo build --release

test:
	cargo test --release

lint:
	cargo fmt --check
	cargo clippy --release --all-targets -- -D warnings

fmt:
	cargo fmt

bench: build
	$(TRIAL) bench

smoke: build
	$(TRIAL) run scenarios/smoke.toml --out runs/smoke --traces

run: build
	$(TRIAL) run scenarios/default.toml

# Regenerate the committed cohorts (byte-identical; a test checks it).
cohorts: build
	$(TRIAL) cohort generate --n 99 --seed 2019 --out cohorts/ohsu99.csv
	$(TRIAL) cohort generate --n 274 --seed 2019 --out cohorts/ohsu274.csv
	$(TRIAL) cohort generate --n 6 --seed 7 --out cohorts/smoke.csv

# Every arm on simglucose's 30 UVA/Padova patients (runs/uva_padova_arms), and the parity day
# (runs/simglucose_parity; `python3 contrib/simglucose/parity.py` sets it beside simglucose).
uva-padova: build
	$(TRIAL) run scenarios/uva_padova_arms.toml --quiet --restart
	$(TRIAL) run scenarios/uva_padova/simglucose_parity.toml --traces --out runs/simglucose_parity --quiet --restart
	@echo "wrote runs/uva_padova_arms and runs/simglucose_parity"

# Accept a deliberate change of the smoke scenario's results.
golden:
	UPDATE_GOLDEN=1 cargo test --release --test suite cli::golden
	UPDATE_GOLDEN=1 cargo test --release --test suite golden_trace::

ci:
	bash .ci/run

# Regenerate the seed's Tables 3 and 4 with the comparison to the paper (runs/table3, runs/table4)
# at the defaults (the best setting the rule of calibration/README.md picks), and both tables
# under every committed OHSU
# calibrations: every cell's best-fit value and [min, max] over each protocol's ensemble.
CALIBRATIONS := --calibration calibration/results/protocol_a --calibration calibration/results/protocol_b --calibration calibration/results/protocol_d --calibration calibration/results/protocol_d_ohsu_world --calibration calibration/results/protocol_d_free_living
# One command for both runs, so that their common insulin-only arm runs once (src/run/shared_results.rs).
paper: build
	$(TRIAL) run scenarios/table3.toml scenarios/table4.toml --quiet --restart
	$(TRIAL) paper runs/table3 --table table3 $(CALIBRATIONS) > /dev/null
	$(TRIAL) paper runs/table4 --table table4 $(CALIBRATIONS) > /dev/null
	@echo "wrote runs/table3/table3.md and runs/table4/table4.md"

# Tables 3 and 4 in the free-living world (trial run --world free_living): at the defaults
# with protocol D-free-living's bands (runs/free_living_paper/), and in protocol W's world,
# the magnitudes fitted to Brown et al.'s pump arm (runs/free_living_w_paper/).
paper-free-living: build
	$(TRIAL) run scenarios/table3.toml scenarios/table4.toml --world free_living --runs runs/free_living_paper --quiet --restart || [ $$? -eq 1 ]
	$(TRIAL) paper runs/free_living_paper/table3 --table table3 --calibration calibration/results/protocol_d_free_living > /dev/null
	$(TRIAL) paper runs/free_living_paper/table4 --table table4 --calibration calibration/results/protocol_d_free_living > /dev/null
	$(TRIAL) run scenarios/table3.toml scenarios/table4.toml --world free_living --settings calibration/results/protocol_w/best.toml --runs runs/free_living_w_paper --quiet --restart || [ $$? -eq 1 ]
	$(TRIAL) paper runs/free_living_w_paper/table3 --table table3 > /dev/null
	$(TRIAL) paper runs/free_living_w_paper/table4 --table table4 > /dev/null
	@echo "wrote runs/free_living_paper/table{3,4}/table{3,4}.md and runs/free_living_w_paper/"

# The HTML report of Table 3's run with every committed calibration's bands (after `make paper`),
# and its first screen as docs/report.png when chromium is installed.
report: build
	$(TRIAL) report runs/table3 $(CALIBRATIONS)
	@if command -v chromium >/dev/null; then chromium --headless --no-sandbox --disable-gpu \
	  --hide-scrollbars --window-size=900,1100 --screenshot=docs/report.png \
	  "file://$(CURDIR)/runs/table3/report.html" 2>/dev/null && echo "wrote docs/report.png"; fi

# Every hazard alone on every seed arm, and the safety table (docs/hazards.md).
safety: build
	$(TRIAL) run scenarios/safety.toml --traces --quiet --restart
	$(TRIAL) safety runs/safety > /dev/null
	@echo "wrote runs/safety/safety.md"

# The clinical validation suite (validation/README.md): each trial's scenario into
# runs/<trial>, then our arms and effects beside the published ones in
# validation/results/free_living/ (committed; CI checks it is what the code gives).
# A patient the world drives to zero glucose fails (exit 1) and is left out of the table's
# n; bad input (exit 2) stops.
VALIDATION := $(filter-out validation/trials.toml,$(wildcard validation/*.toml))
validate: build
	$(TRIAL) run $(VALIDATION) --quiet --restart || [ $$? -eq 1 ]
	$(TRIAL) validate --out validation/results/free_living > /dev/null
	@echo "wrote validation/results/free_living/validation.md"
# The same suite in the plain world (trial run --world plain), for rule 6 of
# calibration/README.md: runs/plain/<trial>, and the table in validation/results/plain/.
validate-plain: build
	$(TRIAL) run $(VALIDATION) --world plain --runs runs/plain --quiet --restart || [ $$? -eq 1 ]
	$(TRIAL) validate --runs runs/plain --out validation/results/plain > /dev/null
	@echo "wrote validation/results/plain/validation.md"

# Standard therapy, the hybrid closed loop and the fully closed loops in the free-living world,
# on both populations (runs/free_living, runs/free_living_uva_padova).
free-living: build
	$(TRIAL) run scenarios/free_living.toml scenarios/uva_padova/free_living.toml --quiet --restart || [ $$? -eq 1 ]
	@echo "wrote runs/free_living and runs/free_living_uva_padova"

# The realism ladder (docs/model.md): the free-living arms in today's world, then one factor
# of the free-living world added at a time (validation/ladder/), into runs/ladder/<rung>, and
# the table of every rung.
LADDER := $(sort $(wildcard validation/ladder/[0-9]_*.toml))
ladder: build
	$(TRIAL) run validation/ladder/ladder.toml --out runs/ladder/0_today --quiet --restart || [ $$? -eq 1 ]
	for f in $(LADDER); do \
	  $(TRIAL) run validation/ladder/ladder.toml --settings $$f --out runs/ladder/$$(basename $$f .toml) --quiet --restart || [ $$? -eq 1 ] || exit 1; \
	done
	python3 contrib/ladder_table.py runs/ladder

# The committed calibrations (calibration/README.md): protocol A fixes the defaults.
calibrate-a: build
	$(TRIAL) calibrate calibration/protocol_a.toml --out calibration/results/protocol_a --restart
calibrate-b: build
	$(TRIAL) calibrate calibration/protocol_b.toml --out calibration/results/protocol_b --restart
# Protocol D (no anchors: the clinical objective), in today's world and in the OHSU
# simulator's (its CGM and circadian cycle).
calibrate-d: build
	$(TRIAL) calibrate calibration/protocol_d.toml --out calibration/results/protocol_d --restart
	$(TRIAL) calibrate calibration/protocol_d_ohsu_world.toml --out calibration/results/protocol_d_ohsu_world --restart
# Protocol D in the free-living world, on both populations.
calibrate-d-free-living: build
	$(TRIAL) calibrate calibration/protocol_d_free_living.toml --out calibration/results/protocol_d_free_living --restart
	$(TRIAL) calibrate calibration/protocol_d_uva_padova_free_living.toml --out calibration/results/protocol_d_uva_padova_free_living --restart
# Protocol W (calibration/protocol_w.toml): the free-living world's magnitudes within their
# sources' ranges, anchored on the validation suite's sensor-augmented pump arm only.
calibrate-w: build
	$(TRIAL) calibrate calibration/protocol_w.toml --out calibration/results/protocol_w --restart
calibrate-smoke: build
	$(TRIAL) calibrate calibration/smoke.toml --out runs/calibration/smoke --restart

# The figures in docs/ (needs runs/table3 with traces: make figures after make paper is not enough).
figures: build
	$(TRIAL) run scenarios/table3.toml --traces --quiet
	$(TRIAL) plot runs/table3 --figure profile --arms insulin_only,fixed_ratio_6_aware --out docs/profile_table3.svg
	$(TRIAL) plot runs/table3 --figure meal --patient vp010 --meal-min 3615 --out docs/meal_vp010.svg

# Slurm on localhost: a 4-task array of shards and the merge, checked against a local run
# (installs slurm-wlm and munge if missing; needs root).
slurm-smoke: build
	TRIAL="$$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/release/trial" contrib/slurm/smoke-test.sh

# The mutation fuzzers of every reader, 20 000 cases each (CI runs 300).
fuzz-quick:
	FUZZ_CASES=20000 cargo test --release --test suite fuzz_inputs:: -- --nocapture

# Coverage-guided fuzzing with cargo-fuzz, 60 s per target (see fuzz/README.md).
FUZZ_SECONDS ?= 60
fuzz:
	cd fuzz && ./run.sh $(FUZZ_SECONDS)
