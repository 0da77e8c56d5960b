#!/usr/bin/env bash
# The README's "Deploy on a robot" section, walked through on a machine without systemd as PID 1:
# install into a staging tree, start the service's command line the way its unit does (its
# config, working directory and runtime directory, a NOTIFY_SOCKET listener standing in for
# systemd), watch it with `robrl status`, kill -9 one actor and see the restart counted with the
# belief digest of an undisturbed run, stop it with `robrl stop`, and uninstall.
#
#   scripts/deploy-walkthrough.sh [WORKDIR]     (default: a new temporary directory)
#
# Needs target/release/robrl (cargo build --release -p robrl-runtime) and python3 for the fake
# notify socket. To keep it short it plans with 256 simulations per step and 8 episodes (the
# installed config is lifelong; the flags override it), and reuses $ROBRL_PRIOR_CACHE if set
# (the default config's prior takes about 5 minutes to train on 2 cores).
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="${1:-$(mktemp -d)}"
mkdir -p "$work"
dest="$work/dest"
mkdir -p "$dest"
robrl="$dest/usr/local/bin/robrl"
episodes=8
kill_actor=planner
say() { printf '\n$ %s\n' "$*"; }

say deploy/install.sh --destdir "$dest"
"$repo/deploy/install.sh" --destdir "$dest" --binary "$repo/target/release/robrl"

# What systemd would give the unit: its state and runtime directories and a notify socket.
state="$dest/var/lib/robrl"
export RUNTIME_DIRECTORY="$dest/run/robrl"
mkdir -p "$state" "$RUNTIME_DIRECTORY"
chmod 0750 "$RUNTIME_DIRECTORY"
export NOTIFY_SOCKET="$work/notify.sock"
export WATCHDOG_USEC=30000000
python3 - "$NOTIFY_SOCKET" > "$work/notify.log" <<'EOF' &
import socket, sys
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
s.bind(sys.argv[1])
while True:
    msg = s.recv(4096).decode()
    print(msg.replace("\n", " | "), flush=True)
EOF
listener=$!
sleep 0.5

cache=()
if [ -n "${ROBRL_PRIOR_CACHE:-}" ]; then cache=(--prior-cache "$ROBRL_PRIOR_CACHE"); fi
flags=(--sims 256 --episodes "$episodes" "${cache[@]}")

# The reference: the same run, undisturbed, in another output directory.
say robrl up --config /etc/robrl/robrl.toml "${flags[*]}" --out reference   "# undisturbed"
(cd "$state" && NOTIFY_SOCKET= "$robrl" up --quiet --config "$dest/etc/robrl/robrl.toml" \
    "${flags[@]}" --out reference 2> "$work/reference.err" | tail -3)
reference_digest="$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["belief_digest"])' \
    "$state/reference/results.json")"

say robrl up --config /etc/robrl/robrl.toml "${flags[*]}" "&   # as the unit starts it"
(cd "$state" && exec "$robrl" up --quiet --config "$dest/etc/robrl/robrl.toml" "${flags[@]}" \
    > "$work/up.out" 2> "$work/up.err") &
up=$!
until grep -q 'READY=1' "$work/notify.log" 2>/dev/null; do
    kill -0 "$up" 2>/dev/null || { cat "$work/up.err"; exit 1; }
    sleep 0.2
done
say robrl status --json
(cd "$state" && "$robrl" status --config "$dest/etc/robrl/robrl.toml" --json)
pid="$(cd "$state" && "$robrl" status --config "$dest/etc/robrl/robrl.toml" --json \
    | python3 -c "import json,sys; print([a['pid'] for a in json.load(sys.stdin)['actors'] if a['name']=='$kill_actor'][0])")"
say kill -9 "$pid" "  # the $kill_actor"
kill -9 "$pid"
sleep 3
say robrl status
(cd "$state" && "$robrl" status --config "$dest/etc/robrl/robrl.toml")
wait "$up" && code=0 || code=$?
say "# robrl up exited $code; its last lines:"
tail -4 "$work/up.out"
digest="$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["belief_digest"])' \
    "$state/out/run/results.json")"
echo "belief digest after $episodes episodes: $digest (undisturbed: $reference_digest)"
[ "$digest" = "$reference_digest" ] || { echo "DIGESTS DIFFER"; exit 1; }

say robrl up --config /etc/robrl/robrl.toml --episodes unbounded "&   # lifelong, taking the journal up"
(cd "$state" && exec "$robrl" up --quiet --config "$dest/etc/robrl/robrl.toml" --sims 256 \
    "${cache[@]}" > "$work/up2.out" 2> "$work/up2.err") &
up=$!
sleep 1
until (cd "$state" && "$robrl" status --config "$dest/etc/robrl/robrl.toml" --json 2>/dev/null) \
    | python3 -c "import json,sys; sys.exit(0 if json.load(sys.stdin)['episodes_done'] > $episodes else 1)" 2>/dev/null; do
    kill -0 "$up" 2>/dev/null || { cat "$work/up2.err"; exit 1; }
    sleep 0.5
done
say robrl stop
(cd "$state" && "$robrl" stop --config "$dest/etc/robrl/robrl.toml")
wait "$up" && code=0 || code=$?
echo "robrl up exited $code"
kill "$listener" 2>/dev/null || true
say "# what the unit's notify socket received"
cat "$work/notify.log" | sed -e 's/^/  /' | awk '!/WATCHDOG=1/ || !seen++'
echo "  ($(grep -c 'WATCHDOG=1' "$work/notify.log") WATCHDOG=1 in all)"

say deploy/install.sh --destdir "$dest" --uninstall
"$repo/deploy/install.sh" --destdir "$dest" --uninstall
