#!/usr/bin/env bash
# Records a 5-episode OTD run with noisy cameras and reads the file with an independent reader
# (the Python `mcap` package, installed here with pip), robrl inspect, and robrl perceive
# (perception on the recorded frames, every observation checked).
#
#   scripts/check-recording.sh [OUT_DIR]      # default: out/check-recording
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/check-recording}"
mkdir -p "$out"
python3 -m pip install --quiet "mcap==1.6.0"
cargo build --release -p robrl-runtime
robrl=target/release/robrl
cat > "$out/noisy.toml" <<TOML
[world]
cameras = "noisy"
TOML
"$robrl" up --quiet --fresh --config "$out/noisy.toml" --episodes 5 --particles "${PARTICLES:-256}" \
  --sims "${SIMS:-1000}" --out "$out/run" --record "$out/run.mcap"
python3 scripts/read_recording.py "$out/run.mcap"
"$robrl" inspect "$out/run.mcap" --plot "$out/run.png"
"$robrl" perceive "$out/run.mcap"
