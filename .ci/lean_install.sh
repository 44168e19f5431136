#!/usr/bin/env bash
# The rig computer's install, proven: the core only (`pip install .`, no extras) in a fresh
# venv, then
#   1. none of the extras' heavy packages is installed (numba, dask, matplotlib, scipy, ...);
#   2. `ppcdm check-config` passes on the default rig the package ships, and on config/rig.yaml;
#   3. a command that needs an extra says which, in one line, exit 1;
#   4. the daemon (`ppcdm run`, from the core venv) drives the emulated rig, which runs in another
#      process from the full venv (`ppcdm plant`) on a udp_multicast bus of this run's own
#      (an interface-local IPv6 group: nothing leaves the host; a free port), for a few seconds,
#      and ends in IDLE with exit 0.
# Runs alone: .ci/lean_install.sh (needs the full venv, .venv or $FULL_VENV, for the plant).
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
full="${FULL_VENV:-$repo/.venv}"
work=$(mktemp -d "${TMPDIR:-/tmp}/ppcdm-lean.XXXXXX")
plant_pid=""
cleanup() {
    exec 3>&- 2>/dev/null || true
    if [ -n "$plant_pid" ] && kill -0 "$plant_pid" 2>/dev/null; then
        kill "$plant_pid" 2>/dev/null || true
        wait "$plant_pid" 2>/dev/null || true
    fi
    rm -rf "$work"
}
trap cleanup EXIT
fail() {
    echo "lean install: FAIL: $*" >&2
    exit 1
}

# A copy of the sources, so the build leaves nothing in the work tree.
mkdir "$work/src"
tar --exclude=__pycache__ -cf - pyproject.toml README.md ppcdm_ctrl hal sim_plant config |
    tar -xf - -C "$work/src"
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --upgrade pip
"$work/venv/bin/python" -m pip install --quiet "$work/src"
lean="$work/venv/bin"
echo "lean install: core venv $(du -sh "$work/venv" | cut -f1)"
cd "$work" # not the work tree: the installed package, not the sources, is imported

# 1. no extra's package in the core install
"$lean/python" - <<'EOF' || fail "the core install has an extra's package"
import importlib.util, sys
heavy = ["numba", "llvmlite", "dask", "distributed", "matplotlib", "scipy", "jinja2", "tqdm",
         "filterpy", "pytest"]
found = [m for m in heavy if importlib.util.find_spec(m) is not None]
print("lean install: extras' packages present:", found or "none")
sys.exit(1 if found else 0)
EOF

# 2. the rig file validates: the one the package ships (no file given) and the checkout's
"$lean/ppcdm" check-config | grep -q "/ppcdm_ctrl/_config/rig.yaml: ok (rig)$" ||
    fail "check-config of the packaged default rig"
"$lean/ppcdm" check-config "$repo/config/rig.yaml" || fail "check-config config/rig.yaml"
echo "lean install: $("$lean/ppcdm" --version), default rig $("$lean/ppcdm" check-config)"

# 3. a command that needs the simulator says so in one line, exit 1
status=0
"$lean/ppcdm" sim table4-5deg 2>"$work/sim.err" || status=$?
[ "$status" -eq 1 ] || fail "ppcdm sim without the simulator: exit $status, not 1"
[ "$(wc -l <"$work/sim.err")" -eq 1 ] && grep -q "pip install 'ppcdm\[sim\]'" "$work/sim.err" ||
    fail "ppcdm sim without the simulator said: $(cat "$work/sim.err")"
echo "lean install: $(cat "$work/sim.err")"

# 4. the daemon from the core venv, the plant from the full venv, on a bus of this run's own
port=$("$lean/python" -c 'import socket
s = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM); s.bind(("::", 0)); print(s.getsockname()[1])')
group="ff11::7070:6364"
"$lean/python" - "$repo/config/rig.yaml" "$work/rig.yaml" "$group" "$port" "$work" <<'EOF'
import sys, yaml
src, dst, group, port, work = sys.argv[1:]
cfg = yaml.safe_load(open(src))
cfg["hal"].update(backend="can", bus={"interface": "udp_multicast", "channel": group,
                                      "port": int(port), "bitrate": 1000000})
cfg["daemon"].update(duration_s=3.0, record_dir=f"{work}/rec", status_socket=f"{work}/st.sock",
                     autostart=True)  # the rig file waits for `ppcdm arm`: arm at once here
# this step proves the install, not the timing of a loaded machine (as tests/support does)
cfg["controller"]["limits"]["stale_after_s"] = 0.5
yaml.safe_dump(cfg, open(dst, "w"), sort_keys=False)
EOF
mkfifo "$work/plant.stdin"
# the plant at the daemon's SCHED_FIFO priority once up (rig.yaml daemon.realtime), as the
# demo's child takes it: a plant starved by the machine's other work answers late (measured:
# slack faults at load average 10-14 on 2 CPUs)
"$full/bin/ppcdm" plant --config "$work/rig.yaml" --scenario table4-5deg --realtime-priority 80 \
    --bus "udp_multicast:[$group]:$port" --clocking sync-wall --until-stdin-closes \
    <"$work/plant.stdin" 2>"$work/plant.log" &
plant_pid=$!
exec 3>"$work/plant.stdin" # the plant's stdin: closing it stops the plant
for _ in $(seq 1200); do # up to 120 s: the first run compiles the physics with numba
    grep -q "^ppcdm plant: .* nodes" "$work/plant.log" && break
    kill -0 "$plant_pid" 2>/dev/null || fail "the plant exited: $(cat "$work/plant.log")"
    sleep 0.1
done
grep -q "^ppcdm plant: .* nodes" "$work/plant.log" || fail "the plant did not start in 120 s"
status=0
"$lean/ppcdm" run --config "$work/rig.yaml" >"$work/daemon.log" 2>&1 || status=$?
exec 3>&-
wait "$plant_pid" || fail "the plant exited with $?: $(cat "$work/plant.log")"
plant_pid=""
grep -E "transition|loop ended|loop:" "$work/daemon.log" | sed 's/^/lean install: daemon: /'
tail -1 "$work/plant.log" | sed 's/^/lean install: plant: /'
[ "$status" -eq 0 ] || fail "ppcdm run exited $status: $(cat "$work/daemon.log")"
grep -q "PRETENSION -> ACTIVE" "$work/daemon.log" || fail "the daemon never went ACTIVE"
grep -q "loop ended in IDLE" "$work/daemon.log" || fail "the daemon did not end in IDLE"
echo "lean install: ok (core only: check-config, the extras line, the daemon over udp_multicast)"
