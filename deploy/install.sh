#!/usr/bin/env bash
# Installs robrl as a systemd service: the binary, the unit, a config to edit, a system user;
# or removes it again.
#
#   deploy/install.sh --dry-run             print what would be done, change nothing (no root needed)
#   sudo deploy/install.sh [--enable]       install (and enable at boot; it is never started here)
#   deploy/install.sh --destdir DIR         stage the files under DIR (packaging, tests; no root)
#   sudo deploy/install.sh --uninstall      stop and disable the unit, remove the binary and unit
#   sudo deploy/install.sh --purge          --uninstall, and also the config and /var/lib/robrl
#
# Options:
#   --dry-run          print the commands instead of running them (also with --uninstall)
#   --enable           also `systemctl enable robrl.service`
#   --uninstall        remove what an install put in place; an edited /etc/robrl/robrl.toml and
#                      the run's data in /var/lib/robrl are kept (and said so)
#   --purge            with --uninstall (implied): remove the config and /var/lib/robrl too
#   --binary PATH      the robrl binary (default: target/release/robrl of this checkout)
#   --prefix DIR       binary goes to DIR/bin (default: /usr/local)
#   --destdir DIR      work on the files under DIR instead of / (packaging, tests): no root
#                      needed, no user is created or removed and systemctl is not run
#   -h, --help         this text
#
# Idempotent: files that are already up to date are left alone, an existing
# /etc/robrl/robrl.toml is never overwritten (the new default is put next to it as
# robrl.toml.default), an existing user is reused; uninstalling what is not installed removes
# nothing. Without root, --destdir or --dry-run it refuses before touching anything. Every
# change is printed, one line each.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(dirname "$here")"

dry_run=0
enable=0
uninstall=0
purge=0
binary="$repo/target/release/robrl"
prefix=/usr/local
unit_dir=/etc/systemd/system
config_dir=/etc/robrl
state_dir=/var/lib/robrl
user=robrl
destdir=

usage() { sed -n '2,29p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }
die() { echo "install.sh: error: $*" >&2; exit 1; }

while [ $# -gt 0 ]; do
    case "$1" in
        --dry-run) dry_run=1 ;;
        --enable) enable=1 ;;
        --uninstall) uninstall=1 ;;
        --purge) uninstall=1; purge=1 ;;
        --binary) [ $# -ge 2 ] || die "--binary needs a path"; binary="$2"; shift ;;
        --prefix) [ $# -ge 2 ] || die "--prefix needs a directory"; prefix="$2"; shift ;;
        --destdir) [ $# -ge 2 ] || die "--destdir needs a directory"; destdir="$2"; shift ;;
        -h|--help) usage; exit 0 ;;
        *) die "unknown option '$1' (see --help)" ;;
    esac
    shift
done

if [ -n "$destdir" ]; then
    [ -d "$destdir" ] || die "--destdir $destdir: not a directory"
    destdir="$(cd "$destdir" && pwd)"
fi
[ "$uninstall" -eq 0 ] || [ "$enable" -eq 0 ] || die "--enable and --uninstall exclude each other"
if [ "$uninstall" -eq 0 ]; then
    [ -f "$binary" ] && [ -x "$binary" ] \
        || die "no executable at $binary (build it: cargo build --release -p robrl-runtime)"
fi
for f in robrl.service robrl.toml; do
    [ -f "$here/$f" ] || die "missing $here/$f"
done
if [ "$dry_run" -eq 0 ] && [ -z "$destdir" ] && [ "$(id -u)" -ne 0 ]; then
    what=install; [ "$uninstall" -eq 0 ] || what=uninstall
    die "must run as root to $what (run with --dry-run to see what it would do, or --destdir DIR)"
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

# Removes the file $1 if it exists; prints what it did. Returns 0 when it removed something.
remove() {
    if [ -e "$1" ] || [ -L "$1" ]; then
        echo "removing: $1"
        run rm -f "$1"
        return 0
    fi
    echo "absent: $1"
    return 1
}

# Under --destdir, removes the directories of $1 that are empty, up to (not including) the
# destdir, so that an uninstall leaves the staging tree as it was; on the live system only
# robrl's own /etc/robrl goes, and only when empty.
prune() {
    local dir
    dir="$(dirname "$1")"
    if [ -z "$destdir" ]; then
        if [ "$dir" = "$config_dir" ] && [ -d "$dir" ] && [ -z "$(ls -A "$dir")" ]; then
            echo "removing: $dir/ (empty)"
            run rmdir "$dir"
        fi
        return 0
    fi
    while [ "$dir" != "$destdir" ] && [ "${dir#"$destdir"/}" != "$dir" ]; do
        # Under --dry-run nothing was removed: the directory still holds the file.
        if [ -d "$dir" ] && { [ -z "$(ls -A "$dir")" ] \
            || { [ "$dry_run" -eq 1 ] && [ "$(ls -A "$dir")" = "$(basename "$1")" ]; }; }; then
            echo "removing: $dir/ (empty)"
            run rmdir "$dir"
        else
            break
        fi
        set -- "$dir"
        dir="$(dirname "$dir")"
    done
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
config_src="$(mktemp)"
trap 'rm -f "$unit_src" "$config_src"' EXIT
sed "s#/usr/local/bin/robrl#$bin_path#g" "$here/robrl.service" > "$unit_src"
# The service is lifelong: its config is the default one with episodes without an end (the
# default's `episodes = 5` is for a first try on a terminal).
sed 's/^episodes = [0-9]*$/episodes = "unbounded"/' "$here/robrl.toml" > "$config_src"
grep -q '^episodes = "unbounded"$' "$config_src" \
    || die "$here/robrl.toml has no 'episodes = N' line to make unbounded"

config="$destdir$config_dir/robrl.toml"
unit="$destdir$unit_dir/robrl.service"
binary_dst="$destdir$bin_path"
state="$destdir$state_dir"

if [ "$uninstall" -eq 1 ]; then
    if [ -z "$destdir" ] && ! command -v systemctl >/dev/null 2>&1; then
        echo "skipped: systemctl not found (no systemd here): nothing to stop or disable"
    elif [ -z "$destdir" ] && [ "$dry_run" -eq 0 ] && [ ! -e "$unit" ]; then
        echo "absent: robrl.service is not installed: nothing to stop or disable"
    else
        # Stops the running service (the supervisor stops its actors) and removes it from boot.
        system systemctl disable --now robrl.service \
            || echo "warning: systemctl disable --now robrl.service failed (is systemd running?)" >&2
    fi
    remove "$binary_dst" && prune "$binary_dst"
    if remove "$unit"; then
        prune "$unit"
        system systemctl daemon-reload \
            || echo "warning: systemctl daemon-reload failed (is systemd running?)" >&2
    fi
    for f in "$config" "$config.default"; do
        if [ ! -e "$f" ]; then
            echo "absent: $f"
        elif [ "$purge" -eq 1 ] || cmp -s "$config_src" "$f"; then
            remove "$f"
        else
            echo "kept: $f (edited; --purge removes it)"
        fi
    done
    prune "$config"
    if [ ! -e "$state" ]; then
        echo "absent: $state"
    elif [ "$purge" -eq 1 ]; then
        echo "removing: $state/ (the run's data)"
        run rm -rf "$state"
        prune "$state"
    else
        echo "kept: $state/ (the run's data: journal, results, priors; --purge removes it)"
    fi
    if [ -n "$destdir" ]; then
        echo "skipped under --destdir: system user $user"
    elif id -u "$user" >/dev/null 2>&1; then
        echo "kept: system user $user (remove it with: userdel $user)"
    fi
    if [ "$dry_run" -eq 1 ]; then
        echo "dry run: nothing was changed"
    elif [ -n "$destdir" ]; then
        echo "done: removed robrl from the staging tree $destdir"
    else
        echo "done: robrl is uninstalled"
    fi
    exit 0
fi

if [ -n "$destdir" ]; then
    echo "skipped under --destdir: system user $user"
elif id -u "$user" >/dev/null 2>&1; then
    echo "unchanged: user $user"
else
    echo "creating: system user $user"
    nologin="$(command -v nologin || echo /usr/sbin/nologin)"
    system useradd --system --user-group --home-dir "$state_dir" --no-create-home \
        --shell "$nologin" "$user"
fi

put 0755 "$binary" "$binary_dst" || true
if put 0644 "$unit_src" "$unit"; then
    unit_changed=1
fi

if [ -f "$config" ] && cmp -s "$config_src" "$config"; then
    echo "unchanged: $config"
elif [ -e "$config" ]; then
    echo "kept: $config (edited; the new default goes to robrl.toml.default)"
    put 0644 "$config_src" "$config.default" || true
else
    put 0644 "$config_src" "$config" || true
fi

if [ "$unit_changed" -eq 1 ]; then
    system systemctl daemon-reload
fi
if [ "$enable" -eq 1 ]; then
    system systemctl enable robrl.service
fi

if [ "$dry_run" -eq 1 ]; then
    echo "dry run: nothing was changed"
elif [ -n "$destdir" ]; then
    echo "done: staged under $destdir: $bin_path, $unit_dir/robrl.service, $config_dir/robrl.toml"
    echo "To use it, copy the tree onto the target's / (e.g. tar -C $destdir -cf - . | tar -C / -xf -),"
    echo "then there, as root: useradd --system --user-group --home-dir $state_dir --no-create-home $user;"
    echo "systemctl daemon-reload; systemctl enable --now robrl (or run deploy/install.sh there without --destdir)."
else
    echo "done. Start with: systemctl start robrl; logs: journalctl -u robrl -f"
fi
