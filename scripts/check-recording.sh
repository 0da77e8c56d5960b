#!/usr/bin/env bash
# Records a 5-episode OTD run with noisy cameras and reads the file with an independent reader
# (the Python `mcap` package, installed here with pip if the system's python lacks it), robrl
# inspect, robrl replay (every action and episode digest re-derived) and robrl perceive
# (perception on the recorded frames, every observation checked).
#
#   scripts/check-recording.sh [OUT_DIR]      # default: out/check-recording
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/check-recording}"
mkdir -p "$out"
# The independent reader: the Python `mcap` package, from the system's python if it has it,
# else installed with pip into a virtual environment of the output directory.
python=python3
if ! python3 -c "import mcap" 2>/dev/null; then
  python3 -m venv "$out/venv"
  python="$out/venv/bin/python"
  "$python" -m pip install --quiet "mcap==1.6.0"
fi
cargo build --release -p robrl-runtime
robrl="${CARGO_TARGET_DIR:-target}/release/robrl"
cat > "$out/noisy.toml" <<TOML
[world]
cameras = "noisy"
TOML
"$robrl" up --quiet --fresh --config "$out/noisy.toml" --episodes 5 --particles "${PARTICLES:-256}" \
  --sims "${SIMS:-1000}" --prior-cache "${PRIOR_CACHE:-out/priors}" --out "$out/run" \
  --record "$out/run.mcap"
"$python" scripts/read_recording.py "$out/run.mcap"
"$robrl" inspect "$out/run.mcap" --plot "$out/run.png"
"$robrl" replay "$out/run.mcap"
"$robrl" perceive "$out/run.mcap"
