#!/usr/bin/env bash
# Installs robrl as a systemd service: the binary, the unit, a config to edit, a system user.
#
#   deploy/install.sh --dry-run          print what would be done, change nothing (no root needed)
#   sudo deploy/install.sh [--enable]    install (and enable at boot; it is never started here)
#
# Options:
#   --dry-run          print the commands instead of running them
#   --enable           also `systemctl enable robrl.service`
#   --binary PATH      the robrl binary (default: target/release/robrl of this checkout)
#   --prefix DIR       binary goes to DIR/bin (default: /usr/local)
#   --destdir DIR      stage every file under DIR (packaging, tests): no root needed, and no
#                      user is created and systemctl is not run
#   -h, --help         this text
#
# Idempotent: files that are already up to date are left alone, an existing
# /etc/robrl/robrl.toml is never overwritten (the new default is put next to it as
# robrl.toml.default), an existing user is reused. Without root and without --dry-run it refuses
# before touching anything.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"

dry_run=0
enable=0
binary="$repo/target/release/robrl"
prefix=/usr/local
unit_dir=/etc/systemd/system
config_dir=/etc/robrl
user=robrl
destdir=

usage() { sed -n '2,19p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }
die() { echo "install.sh: error: $*" >&2; exit 1; }

while [ $# -gt 0 ]; do
    case "$1" in
        --dry-run) dry_run=1 ;;
        --enable) enable=1 ;;
        --binary) [ $# -ge 2 ] || die "--binary needs a path"; binary="$2"; shift ;;
        --prefix) [ $# -ge 2 ] || die "--prefix needs a directory"; prefix="$2"; shift ;;
        --destdir) [ $# -ge 2 ] || die "--destdir needs a directory"; destdir="$2"; shift ;;
        -h|--help) usage; exit 0 ;;
        *) die "unknown option '$1' (see --help)" ;;
    esac
    shift
done

[ -f "$binary" ] && [ -x "$binary" ] \
    || die "no executable at $binary (build it: cargo build --release -p robrl-runtime)"
for f in robrl.service robrl.toml; do
    [ -f "$here/$f" ] || die "missing $here/$f"
done
if [ "$dry_run" -eq 0 ] && [ -z "$destdir" ] && [ "$(id -u)" -ne 0 ]; then
    die "must run as root to install (run with --dry-run to see what it would do)"
fi

# Runs a command, or prints it under --dry-run.
run() {
    if [ "$dry_run" -eq 1 ]; then
        printf '+'; printf ' %q' "$@"; printf '\n'
    else
        "$@"
    fi
}

# Installs $2 as $3 with mode $1 unless $3 already has the same content; prints what it did.
# Returns 0 when it changed something.
put() {
    local mode="$1" src="$2" dst="$3"
    if [ -f "$dst" ] && cmp -s "$src" "$dst"; then
        echo "unchanged: $dst"
        return 1
    fi
    echo "installing: $dst"
    run install -D -m "$mode" "$src" "$dst"
    return 0
}

bin_path="$prefix/bin/robrl"
unit_changed=0
# Commands that act on the live system (not on files) are skipped when staging.
system() {
    if [ -n "$destdir" ]; then
        echo "skipped under --destdir: $*"
    else
        run "$@"
    fi
}

# The unit names /usr/local/bin/robrl; follow --prefix.
unit_src="$(mktemp)"
trap 'rm -f "$unit_src"' EXIT
sed "s#/usr/local/bin/robrl#$bin_path#g" "$here/robrl.service" > "$unit_src"

if [ -n "$destdir" ]; then
    echo "skipped under --destdir: system user $user"
elif id -u "$user" >/dev/null 2>&1; then
    echo "unchanged: user $user"
else
    echo "creating: system user $user"
    nologin="$(command -v nologin || echo /usr/sbin/nologin)"
    system useradd --system --user-group --home-dir /var/lib/robrl --no-create-home \
        --shell "$nologin" "$user"
fi

put 0755 "$binary" "$destdir$bin_path" || true
if put 0644 "$unit_src" "$destdir$unit_dir/robrl.service"; then
    unit_changed=1
fi

config="$destdir$config_dir/robrl.toml"
if [ -f "$config" ] && cmp -s "$here/robrl.toml" "$config"; then
    echo "unchanged: $config"
elif [ -e "$config" ]; then
    echo "kept: $config (edited; the new default goes to robrl.toml.default)"
    put 0644 "$here/robrl.toml" "$config.default" || true
else
    put 0644 "$here/robrl.toml" "$config" || true
fi

if [ "$unit_changed" -eq 1 ]; then
    system systemctl daemon-reload
fi
if [ "$enable" -eq 1 ]; then
    system systemctl enable robrl.service
fi

if [ "$dry_run" -eq 1 ]; then
    echo "dry run: nothing was changed"
else
    echo "done. Start with: systemctl start robrl; logs: journalctl -u robrl -f"
fi
