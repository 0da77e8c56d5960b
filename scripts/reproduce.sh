#!/usr/bin/env bash
# Reproduces every figure of the README (release build; about an hour on 2 cores, most of it
# training the six prior ensembles, which are cached in out/priors for later runs).
# Usage: scripts/reproduce.sh [OUT]   (default OUT=out/paper)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/paper}
cargo build --release -p robrl-runtime
# Run a private copy, so rebuilding the workspace meanwhile cannot change a running campaign.
R=$(mktemp -d)/robrl
cp ./target/release/robrl "$R"
Q=--quiet
# The paper's figures are the paper's planner (docs/planning.md), the default; P names it anyway.
P="--planner paper"

# Issue 3: the paper's learning curves (pomcp-true alongside as the dotted upper bound).
for order in 0,2,1 0,1,2; do
  $R experiment $Q $P --domain otd --agent factored,pomcp-true --truth $order --runs 5 --episodes 10 --out $OUT/otd-$order
done
# Ablation (the same prior training budget for every variant) and the imperfect observation model.
$R experiment $Q $P --domain otd --agent factored,baddr,trans,obs,pomcp-true --truth 0,2,1 --runs 5 --episodes 10 --out $OUT/ablation
$R experiment $Q $P --domain otd --agent factored,pomcp-true --truth 0,2,1 --runs 5 --episodes 10 \
  --p-correct 0.85 --prior-p-correct 0.5 --out $OUT/imperfect
for speeds in 10,20 20,10; do
  $R experiment $Q $P --domain std --agent factored,pomcp-true --truth $speeds --runs 5 --episodes 20 --out $OUT/std-$speeds
done
# Experimental (not the paper's method): rewards as evidence in the belief update.
for speeds in 10,20 20,10; do
  $R experiment $Q $P --domain std --agent factored --truth $speeds --runs 3 --episodes 20 --reward-evidence \
    --jobs 1 --out $OUT/std-reward-$speeds
done
# Experimental (a deviation from docs/spec.md section 3): the humans' clocks in the state; 4096 simulations
# (the clocks prior trains once, about 17 minutes on 2 cores; each truth about 17 minutes).
for speeds in 10,20 20,10; do
  $R experiment $Q $P --domain std --agent factored --truth $speeds --runs 5 --episodes 20 --human-clocks \
    --sims 4096 --out $OUT/std-clocks-$speeds
done

# Issue 2: the upper bound and the sanity check.
for order in 0,1,2 0,2,1 1,0,2 1,2,0 2,0,1 2,1,0; do
  $R experiment $Q $P --domain otd --agent pomcp-true --truth $order --runs 1 --episodes 20 --sims 1024 --out $OUT/pomcp-true/otd-$order
done
for sims in 1024 4096 16384; do
  for speeds in 10,20 20,10; do
    $R experiment $Q $P --domain std --agent pomcp-true --truth $speeds --runs 1 --episodes 20 --sims $sims --out $OUT/pomcp-true/std-$speeds-$sims
  done
done
$R experiment $Q --domain otd --agent random --runs 1 --episodes 500 --out $OUT/random-otd

# Issue 15: exact optima, and pomcp-true with both planners on every STD pair and OTD 3 and 4 tools.
$R optimum --domain std --all > $OUT/optimum-std.txt
for speeds in 10,20 20,10 10,30 30,10 20,30 30,20 10,10 20,20 30,30; do
  for planner in paper guided; do
    $R experiment $Q --domain std --agent pomcp-true --truth $speeds --runs 1 --episodes 20 --sims 4096 \
      --planner $planner --out $OUT/planning/std-$speeds-$planner
  done
done
for tools in 3 4; do
  $R experiment $Q --domain otd --tools $tools --agent pomcp-true --runs 1 --episodes 20 --sims 4096 \
    --planner guided --out $OUT/planning/otd-$tools-guided
done

# Issue 4: the multi-process runtime against the in-process run, and in deadline mode.
$R up --quiet --domain otd --truth 0,2,1 --episodes 10 --sims 1024 --out $OUT/runtime/up-sims1024
$R experiment $Q $P --domain otd --agent factored --truth 0,2,1 --runs 1 --episodes 10 --sims 1024 --seed 0 \
  --out $OUT/runtime/experiment-sims1024
$R up --quiet --domain otd --truth 0,2,1 --episodes 10 --out $OUT/runtime/up-deadline

# Issue 14: the performance table (every section; keys in docs/bench.md).
$R bench --json --prior-cache out/priors --dir $OUT/bench-scratch > $OUT/bench.json
