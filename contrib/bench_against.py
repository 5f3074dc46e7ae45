#!/usr/bin/env python3
"""The code of an earlier revision against today's, on this machine, now, back to back.

    python3 contrib/bench_against.py REV [--pairs 3] [--paper] [--repeat 3]

The machines we measure on change speed by up to a factor of two within minutes, and an
issue's figures were taken on whatever machine its author had. A figure in microseconds is
therefore only comparable with one taken beside it. This script builds REV (a commit, tag or
branch) in a git worktree, then runs `trial bench --json` of REV and of the working tree in
turn (OLD NEW OLD NEW ...), each in its own tree so that each reads its own scenarios, and
prints, for every figure both report, the medians and the median of the pairs' ratios
OLD / NEW, with their range. With --paper it also times `make paper` of each tree (its own
Makefile's commands, with its own binary) as whole processes: wall and CPU seconds.

An issue's target in absolute units then reads as a ratio: "under 4 us where the issue
measured 10.7" needs OLD / NEW >= 10.7 / 4 with OLD the code the issue measured
(docs/performance.md, "Against the issue's own code").

Both are built with `cargo build --release --locked` in the same CARGO_TARGET_DIR (or each
tree's ./target when it is unset), REV first and the working tree last, each after `cargo
clean -p trial` (the dependencies stay built), so the target directory ends holding the
working tree's build; each binary is copied out before the other is built. Needs git and
cargo; no Python package beyond the standard library.
"""

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def build(tree: Path, into: Path) -> Path:
    """Builds the release binary of `tree` and copies it to `into`. The package's own
    artifacts are cleaned first: with one target directory for two trees, cargo may find
    the other tree's build fresh and leave its binary in place (its fingerprints are by
    time, and both trees' binaries have one name)."""
    subprocess.run(["cargo", "clean", "--release", "--quiet", "-p", "trial"], cwd=tree, check=True)
    subprocess.run(["cargo", "build", "--release", "--locked", "--quiet"], cwd=tree, check=True)
    target = Path(os.environ.get("CARGO_TARGET_DIR", tree / "target"))
    shutil.copy2(target / "release" / "trial", into)
    return into


def bench(binary: Path, tree: Path, repeat: int) -> dict:
    out = subprocess.run(
        [str(binary), "bench", "--json", "--repeat", str(repeat)],
        cwd=tree,
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout)


def paper(binary: Path, tree: Path) -> tuple:
    """Wall and CPU seconds of `make paper` in `tree` with `binary` (its build step skipped)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.monotonic()
    subprocess.run(
        ["make", "-s", "-o", "build", "paper", f"TRIAL={binary}"],
        cwd=tree,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    wall = time.monotonic() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def summary(name: str, old: list, new: list) -> str:
    ratios = [o / n for o, n in zip(old, new) if n]
    if not ratios:
        return f"{name:52s} {statistics.median(old):11.4g} {statistics.median(new):11.4g}"
    return (
        f"{name:52s} {statistics.median(old):11.4g} {statistics.median(new):11.4g}"
        f"   {statistics.median(ratios):6.2f}x ({min(ratios):.2f}-{max(ratios):.2f})"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rev", help="the earlier revision (commit, tag, branch)")
    ap.add_argument("--pairs", type=int, default=3, help="OLD NEW pairs (default 3)")
    ap.add_argument("--repeat", type=int, default=3, help="trial bench --repeat (default 3)")
    ap.add_argument("--paper", action="store_true", help="also time make paper in each tree")
    args = ap.parse_args()
    if args.pairs < 1:
        ap.error("--pairs must be at least 1")

    known = subprocess.run(
        ["git", "rev-parse", "--verify", "--quiet", f"{args.rev}^{{commit}}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if known.returncode != 0:
        print(f"error: `{args.rev}` is not a commit of {ROOT}", file=sys.stderr)
        return 2

    work = Path(tempfile.mkdtemp(prefix="trial-against-"))
    old_tree = work / "tree"
    try:
        subprocess.run(
            ["git", "worktree", "add", "--detach", "--quiet", str(old_tree), args.rev],
            cwd=ROOT,
            check=True,
        )
        print(f"building {args.rev} and the working tree ...", file=sys.stderr)
        old_bin = build(old_tree, work / "trial-old")
        new_bin = build(ROOT, work / "trial-new")

        runs = {"old": [], "new": []}
        papers = {"old": [], "new": []}
        for i in range(args.pairs):
            for side, binary, tree in (("old", old_bin, old_tree), ("new", new_bin, ROOT)):
                print(f"pair {i + 1}/{args.pairs}: {side}", file=sys.stderr)
                runs[side].append(bench(binary, tree, args.repeat))
                if args.paper:
                    papers[side].append(paper(binary, tree))

        print(f"{'figure':52s} {args.rev[:11]:>11s} {'working':>11s}   old/new (range of the pairs)")
        common = [
            k
            for k, v in runs["new"][0].items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)
            and all(isinstance(r.get(k), (int, float)) for r in runs["old"] + runs["new"])
        ]
        for k in sorted(common):
            print(summary(k, [r[k] for r in runs["old"]], [r[k] for r in runs["new"]]))
        if args.paper:
            for j, what in enumerate(("make_paper_wall_s", "make_paper_cpu_s")):
                print(summary(what, [p[j] for p in papers["old"]], [p[j] for p in papers["new"]]))
    finally:
        subprocess.run(
            ["git", "worktree", "remove", "--force", str(old_tree)],
            cwd=ROOT,
            stderr=subprocess.DEVNULL,
        )
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
