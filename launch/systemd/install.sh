#!/usr/bin/env bash
# Put hrc on a control PC as systemd services: the binary, the units (with their shared
# hardening drop-in), the configs, the shared-memory directory and the service user.
#
#   launch/systemd/install.sh                    # the simulated cell (hrc-sim-robot enabled)
#   launch/systemd/install.sh --real-robot       # the real Panda: a cell file, no simulator,
#                                                # backend "franka"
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

build="cargo build --release -p launch --bin hrc"
[ $real = 1 ] && build="$build --no-default-features --features franka"
if [ ! -x "$binary" ]; then
    echo "install.sh: no hrc binary at $binary; build it first:" >&2
    echo "  $build" >&2
    exit 1
fi
# `hrc --version` names the features it was built with.
if [ $real = 1 ] && ! "$binary" --version | grep -q franka; then
    echo "install.sh: $binary was built without the franka backend; build the control PC's" >&2
    echo "binary (no simulator) with" >&2
    echo "  $build" >&2
    exit 1
fi

etc="$root/etc"
units="$etc/systemd/system"
install -D -m 755 "$binary" "$root/usr/local/bin/hrc"
install -d -m 755 "$units/hrc-.service.d"
for u in launch/systemd/hrc*.service launch/systemd/hrc.target; do
    # The real robot's control PC has no simulator: no unit for the simulated cell.
    [ $real = 1 ] && [ "$(basename "$u")" = hrc-sim-robot.service ] && continue
    install -m 644 "$u" "$units/"
done
install -m 644 launch/systemd/hrc-.service.d/*.conf "$units/hrc-.service.d/"

# Configs: the shipped ones where none is installed yet.
install -d -m 755 "$etc/hrc"
keep() { # keep SRC DST: install SRC as DST unless DST exists
    if [ -e "$2" ]; then echo "kept $2"; else install -m 644 "$1" "$2"; fi
}
for f in launch/config/*.toml; do
    name=$(basename "$f")
    [ $real = 1 ] && [ "$name" = sim_robot.toml ] && continue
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
# The cell every process of the control PC runs with. The real robot's: the shipped bench
# cell, no simulated person in it (measure and edit yours: task, camera, tool, workspace). The
# simulated cell's: the demo scenario, and its cell as the processes' cell file (after editing
# the scenario's cell tables, write it again: hrc cell --scenario /etc/hrc/scenario.toml).
if [ $real = 1 ]; then
    keep launch/cells/bench.toml "$etc/hrc/cell.toml"
else
    keep launch/scenarios/demo.toml "$etc/hrc/scenario.toml"
    if [ -e "$etc/hrc/cell.toml" ]; then
        echo "kept $etc/hrc/cell.toml"
    else
        "$binary" cell --scenario launch/scenarios/demo.toml > "$etc/hrc/cell.toml.part"
        mv "$etc/hrc/cell.toml.part" "$etc/hrc/cell.toml"
        chmod 644 "$etc/hrc/cell.toml"
    fi
fi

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
    if [ -e "$units/hrc-sim-robot.service" ]; then
        systemctl --root="$root" disable hrc-sim-robot.service >/dev/null 2>&1 || true
    fi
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
