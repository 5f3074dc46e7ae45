# Common tasks. The target directory lives outside the checkout so builds are reused.
export CARGO_TARGET_DIR ?= $(HOME)/.cache/trial-target
TRIAL := $(CARGO_TARGET_DIR)/release/trial

.PHONY: build test lint fmt bench smoke run cohorts golden ci paper figures slurm-smoke fuzz-quick fuzz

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
	$(TRIAL) cohort generate --n 6 --seed 7 --out cohorts/smoke.csv

# Accept a deliberate change of the smoke scenario's results.
golden:
	UPDATE_GOLDEN=1 cargo test --release --test cli golden

ci:
	bash .ci/run

# Regenerate the seed's Tables 3 and 4 with the comparison to the paper (runs/table3, runs/table4).
paper: build
	$(TRIAL) run scenarios/table3.toml --quiet
	$(TRIAL) paper runs/table3 --table table3 > /dev/null
	$(TRIAL) run scenarios/table4.toml --quiet
	$(TRIAL) paper runs/table4 --table table4 > /dev/null
	@echo "wrote runs/table3/table3.md and runs/table4/table4.md"

# The figures in docs/ (needs runs/table3 with traces: make figures after make paper is not enough).
figures: build
	$(TRIAL) run scenarios/table3.toml --traces --quiet
	$(TRIAL) plot runs/table3 --figure profile --arms insulin_only,fixed_ratio_6_aware --out docs/profile_table3.svg
	$(TRIAL) plot runs/table3 --figure meal --patient vp010 --meal-min 3615 --out docs/meal_vp010.svg

# Slurm on localhost: a 4-task array of shards and the merge, checked against a local run
# (installs slurm-wlm and munge if missing; needs root).
slurm-smoke: build
	TRIAL=$(TRIAL) contrib/slurm/smoke-test.sh

# The mutation fuzzers of every reader, 20 000 cases each (CI runs 300).
fuzz-quick:
	FUZZ_CASES=20000 cargo test --release --test fuzz_inputs -- --nocapture

# Coverage-guided fuzzing with cargo-fuzz, 60 s per target (see fuzz/README.md).
FUZZ_SECONDS ?= 60
fuzz:
	cd fuzz && ./run.sh $(FUZZ_SECONDS)
