#!/usr/bin/env bash
# Put hrc on a control PC as systemd services: the binary, the units (with their shared
# hardening drop-in), the configs, the shared-memory directory and the service user.
#
#   launch/systemd/install.sh                    # the simulated cell (hrc-sim-robot enabled)
#   launch/systemd/install.sh --real-robot       # the real Panda: no simulator, backend "franka"
#   launch/systemd/install.sh --root DIR         # into DIR instead of / (packaging, tests)
#   launch/systemd/install.sh --binary PATH      # another binary than target/release/hrc
#
# Configs already in /etc/hrc are kept (an engineer's edits are never overwritten). Then:
#   sudo systemctl start hrc.target; journalctl -u 'hrc-*' -f
set -euo pipefail
cd "$(dirname "$0")/../.."

root=/
real=0
binary=target/release/hrc
while [ $# -gt 0 ]; do
    case "$1" in
        --root) root="$2"; shift 2 ;;
        --real-robot) real=1; shift ;;
        --binary) binary="$2"; shift 2 ;;
        -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
        *) echo "install.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done

if [ ! -x "$binary" ]; then
    echo "install.sh: no hrc binary at $binary; build it first:" >&2
    echo "  cargo build --release -p launch --bin hrc$([ $real = 1 ] && echo ' --features franka')" >&2
    exit 1
fi
if [ $real = 1 ] && ! "$binary" node --help | grep -q fake_panda; then
    echo "install.sh: $binary was built without the franka backend; build it with" >&2
    echo "  cargo build --release -p launch --bin hrc --features franka" >&2
    exit 1
fi

etc="$root/etc"
units="$etc/systemd/system"
install -D -m 755 "$binary" "$root/usr/local/bin/hrc"
install -d -m 755 "$units/hrc-.service.d"
install -m 644 launch/systemd/hrc*.service launch/systemd/hrc.target "$units/"
install -m 644 launch/systemd/hrc-.service.d/*.conf "$units/hrc-.service.d/"

# Configs: the shipped ones where none is installed yet.
install -d -m 755 "$etc/hrc"
keep() { # keep SRC DST: install SRC as DST unless DST exists
    if [ -e "$2" ]; then echo "kept $2"; else install -m 644 "$1" "$2"; fi
}
for f in launch/config/*.toml; do
    name=$(basename "$f")
    if [ $real = 1 ] && [ "$name" = robot_bridge.toml ]; then
        if [ ! -e "$etc/hrc/$name" ]; then
            sed 's/^backend = "sim"/backend = "franka"/' "$f" > "$etc/hrc/$name"
            chmod 644 "$etc/hrc/$name"
        elif ! grep -q '^backend = "franka"' "$etc/hrc/$name"; then
            echo "install.sh: $etc/hrc/$name keeps its backend; set backend = \"franka\" for the robot" >&2
        fi
    else
        keep "$f" "$etc/hrc/$name"
    fi
done
keep launch/scenarios/demo.toml "$etc/hrc/scenario.toml"

# The iceoryx2 directory the units share (their /tmp is otherwise read-only).
install -d -m 755 "$etc/tmpfiles.d"
cat > "$etc/tmpfiles.d/hrc.conf" <<'EOF'
# hrc: the iceoryx2 directory shared by the hrc units (launch/systemd/install.sh).
d /tmp/iceoryx2 0770 hrc hrc -
EOF

# The service user.
if [ "$root" = / ]; then
    id hrc >/dev/null 2>&1 || useradd --system --user-group --no-create-home \
        --home-dir /var/lib/hrc --shell /usr/sbin/nologin hrc
elif [ -e "$etc/passwd" ]; then
    grep -q '^hrc:' "$etc/passwd" || useradd --root "$root" --system --user-group \
        --no-create-home --home-dir /var/lib/hrc --shell /usr/sbin/nologin hrc
else
    echo "install.sh: no $etc/passwd: create the system user 'hrc' on the target"
fi

# Enable: the target, and the simulated cell only for the simulated cell.
systemctl --root="$root" enable hrc.target >/dev/null 2>&1 ||
    systemctl --root="$root" enable hrc.target
if [ $real = 1 ]; then
    systemctl --root="$root" disable hrc-sim-robot.service >/dev/null 2>&1 || true
else
    systemctl --root="$root" enable hrc-sim-robot.service >/dev/null 2>&1 ||
        systemctl --root="$root" enable hrc-sim-robot.service
fi
if [ "$root" = / ]; then
    systemd-tmpfiles --create /etc/tmpfiles.d/hrc.conf
    systemctl daemon-reload
    echo "installed; start with: sudo systemctl start hrc.target"
else
    echo "installed into $root"
fi
