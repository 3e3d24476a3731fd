#!/usr/bin/env bash
# Put hrc on a control PC as systemd services: the binary, the units (with their shared
# hardening drop-in), the configs, the shared-memory directory and the service user.
#
#   launch/systemd/install.sh                    # the simulated cell (hrc-sim-robot enabled)
#   launch/systemd/install.sh --real-robot       # the real Panda: a cell file, no simulator,
#                                                # backend "franka"
#   launch/systemd/install.sh --root DIR         # into DIR instead of / (packaging, tests)
#   launch/systemd/install.sh --binary PATH      # another binary than target/release/hrc
#   launch/systemd/install.sh --cameras N        # N cameras: perception's own (camera 0) and
#                                                # hrc-camera@1 … @N-1 (/etc/hrc/cameraK.toml)
#
# A cell on two machines (docs/pipeline.md, "Two machines"):
#   launch/systemd/install.sh --control-pc [--real-robot]   # the robot's PC: no perception
#                               # here; the gateway (gateway_control.toml) brings its estimate
#   launch/systemd/install.sh --vision-pc [--cameras N]     # the cameras' PC: perception, the
#                               # gateway (gateway_vision.toml), the camera processes
#
# Configs already in /etc/hrc are kept (an engineer's edits are never overwritten). Then:
#   sudo systemctl start hrc.target; journalctl -u 'hrc-*' -f
set -euo pipefail
cd "$(dirname "$0")/../.."

root=/
real=0
machine=one       # one: the whole cell here; control, vision: one of two machines
cameras=1
binary=target/release/hrc
while [ $# -gt 0 ]; do
    case "$1" in
        --root) root="$2"; shift 2 ;;
        --real-robot) real=1; shift ;;
        --control-pc) machine=control; shift ;;
        --vision-pc) machine=vision; shift ;;
        --cameras)
            cameras="$2"; shift 2
            case "$cameras" in
                [1-8]) ;;
                *) echo "install.sh: --cameras '$cameras': a count from 1 to 8" >&2; exit 2 ;;
            esac ;;
        --binary) binary="$2"; shift 2 ;;
        -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
        *) echo "install.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done

if [ $machine = vision ] && [ $real = 1 ]; then
    echo "install.sh: --vision-pc runs no robot; --real-robot is for the control PC" >&2
    exit 2
fi
if [ $machine = control ] && [ "$cameras" != 1 ]; then
    echo "install.sh: --cameras is for the machine the cameras are on (the vision PC)" >&2
    exit 2
fi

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
# The processes of this machine: every one for the whole cell; the robot's side or the
# cameras' side of a two-machine cell. The real robot's control PC has no simulator.
case $machine in
    one) services="hrc-recorder hrc-perception hrc-planner hrc-robot-bridge hrc-sim-robot hrc-gateway hrc-camera@" ;;
    control) services="hrc-recorder hrc-planner hrc-robot-bridge hrc-sim-robot hrc-gateway" ;;
    vision) services="hrc-perception hrc-gateway hrc-camera@" ;;
esac
wanted=""
for s in $services; do
    [ $real = 1 ] && [ $s = hrc-sim-robot ] && continue
    install -m 644 "launch/systemd/$s.service" "$units/"
    # The target wants what always runs here; the simulator and the cameras are enabled
    # instead, and the gateway of one machine (a spare) only by hand.
    case $machine:$s in
        *:hrc-sim-robot | *:hrc-camera@ | one:hrc-gateway) ;;
        *) wanted="$wanted $s.service" ;;
    esac
done
sed "s/^Wants=.*/Wants=${wanted# }/" launch/systemd/hrc.target > "$units/hrc.target"
chmod 644 "$units/hrc.target"
install -m 644 launch/systemd/hrc-.service.d/*.conf "$units/hrc-.service.d/"

# Configs: the shipped ones where none is installed yet.
install -d -m 755 "$etc/hrc"
keep() { # keep SRC DST: install SRC as DST unless DST exists
    if [ -e "$2" ]; then echo "kept $2"; else install -m 644 "$1" "$2"; fi
}
for f in launch/config/*.toml; do
    name=$(basename "$f")
    [ $real = 1 ] && [ "$name" = sim_robot.toml ] && continue
    case $machine:$name in
        # The vision PC: the configs of its processes only.
        vision:perception.toml) ;;
        vision:gateway_vision.toml) keep "$f" "$etc/hrc/gateway.toml"; continue ;;
        one:camera.toml | vision:camera.toml)
            for k in $(seq 1 $((cameras - 1))); do keep "$f" "$etc/hrc/camera$k.toml"; done
            continue ;;
        vision:*) continue ;;
        # Each machine's gateway: its side's forwards as gateway.toml.
        control:gateway_control.toml) keep "$f" "$etc/hrc/gateway.toml"; continue ;;
        control:gateway_vision.toml) continue ;;
    esac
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
if [ $real = 1 ] || [ $machine = vision ]; then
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
for k in $(seq 1 $((cameras - 1))); do
    systemctl --root="$root" enable "hrc-camera@$k.service" >/dev/null 2>&1 ||
        systemctl --root="$root" enable "hrc-camera@$k.service"
done
if [ $real = 1 ] || [ $machine = vision ]; then
    if [ -e "$units/hrc-sim-robot.service" ]; then
        systemctl --root="$root" disable hrc-sim-robot.service >/dev/null 2>&1 || true
    fi
else
    systemctl --root="$root" enable hrc-sim-robot.service >/dev/null 2>&1 ||
        systemctl --root="$root" enable hrc-sim-robot.service
fi
case $machine in
    control) echo "two machines: set the vision PC's address in $etc/hrc/gateway.toml ([zenoh] connect or listen)" ;;
    vision) echo "two machines: copy the control PC's /etc/hrc/cell.toml to $etc/hrc/cell.toml and set its address in $etc/hrc/gateway.toml" ;;
esac
if [ "$root" = / ]; then
    systemd-tmpfiles --create /etc/tmpfiles.d/hrc.conf
    systemctl daemon-reload
    echo "installed; start with: sudo systemctl start hrc.target"
else
    echo "installed into $root"
fi
