# Shared by the launch scripts: virtual environment, ROS environment, per-run logs, process control.
# Source it; do not run it.

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="$REPO/.venv"
PY="${PYTHON:-python3}"

# Create or update the virtual environment when pyproject.toml changed since the last install.
# Arguments: the extras to install (default: test), e.g. `ensure_venv test,ns3`.
ensure_venv() {
    local extras="${1:-test}" hash stamp wanted have
    hash="$(sha256sum "$REPO/pyproject.toml" | cut -c1-16)"
    if [ ! -x "$VENV/bin/python" ]; then
        echo "[setup] creating virtual environment in $VENV" >&2
        "$PY" -m venv "$VENV" || { echo "error: '$PY -m venv' failed; install Python 3.11+ with venv" >&2; return 1; }
    fi
    # Satisfied by an install of this pyproject.toml with at least these extras.
    for stamp in "$VENV"/.installed-"$hash"-*; do
        [ -e "$stamp" ] || continue
        have=",${stamp##*-},"
        for wanted in ${extras//,/ }; do
            [[ "$have" == *",$wanted,"* ]] || continue 2
        done
        export PATH="$VENV/bin:$PATH"
        return 0
    done
    echo "[setup] installing the project with [$extras] and its pinned dependencies (first run takes minutes)" >&2
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip >&2 &&
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -e "$REPO[$extras]" >&2 ||
        { echo "error: installing dependencies failed (see above)" >&2; return 1; }
    rm -f "$VENV"/.installed-* && touch "$VENV/.installed-$hash-$extras"
    export PATH="$VENV/bin:$PATH"
}

# ROS 2 environment. Fast DDS takes its transports and discovery from config/fastdds.xml (UDP on
# the loopback interface, unicast discovery of this host only; see the file for why), or, with
# --peer HOST, from a profile generated for this host and those peers.
ros_env() {
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
    export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-0}"
    if [ -n "${EXCAVATOR_PEERS:-}" ]; then
        export FASTRTPS_DEFAULT_PROFILES_FILE="$REPO/log/fastdds-peers-$(echo "$EXCAVATOR_PEERS" | tr -c 'A-Za-z0-9.\n' '_').xml"
        mkdir -p "$REPO/log"
        peers_profile "$EXCAVATOR_PEERS" >"$FASTRTPS_DEFAULT_PROFILES_FILE"
    else
        export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$REPO/config/fastdds.xml}"
    fi
    export RCUTILS_COLORIZED_OUTPUT=0
    export PYTHONUNBUFFERED=1
}
# The profile of config/fastdds.xml, opened to other hosts: UDP on every interface, discovery by
# unicast to this host and to each peer (space-separated host names or addresses) only.
peers_profile() {
    local peer locators="<locator><udpv4><address>127.0.0.1</address></udpv4></locator>"
    for peer in $1; do locators+="<locator><udpv4><address>$peer</address></udpv4></locator>"; done
    sed -e '/<interfaceWhiteList>/d' -e '/<defaultUnicastLocatorList>/,/<\/defaultUnicastLocatorList>/d' \
        -e '/<metatrafficUnicastLocatorList>/,/<\/metatrafficUnicastLocatorList>/d' \
        -e "s#<locator><udpv4><address>127.0.0.1</address></udpv4></locator>#$locators#" "$REPO/config/fastdds.xml"
}

# Per-run log folder, shared by the scripts of one run through EXCAVATOR_RUN_ID.
run_logs() {
    export EXCAVATOR_RUN_ID="${EXCAVATOR_RUN_ID:-$(date +%Y%m%d-%H%M%S)-$$}"
    LOG_DIR="${EXCAVATOR_LOG_ROOT:-$REPO/log}/$EXCAVATOR_RUN_ID"
    mkdir -p "$LOG_DIR"
}

# Parameter files: config/excavator.yaml, then every --params-file FILE given to the script.
# Deployment across hosts: --peer HOST (repeatable) adds HOST to EXCAVATOR_PEERS, the only hosts
# discovered besides this one; --link-qos wireless makes the sensor and command streams
# best-effort with shallow queues (EXCAVATOR_LINK_QOS), as a lossy radio link needs.
PARAMS=("$REPO/config/excavator.yaml")
parse_params() {
    REST=()
    while [ $# -gt 0 ]; do
        case "$1" in
            --params-file) [ -f "${2:-}" ] || { echo "error: --params-file needs an existing file, got '${2:-}'" >&2; exit 2; }
                           PARAMS+=("$(cd "$(dirname "$2")" && pwd)/$(basename "$2")"); shift 2 ;;
            --peer) [ -n "${2:-}" ] || { echo "error: --peer needs a host name or address" >&2; exit 2; }
                    export EXCAVATOR_PEERS="${EXCAVATOR_PEERS:+$EXCAVATOR_PEERS }$2"; shift 2 ;;
            --link-qos) case "${2:-}" in reliable|wireless) export EXCAVATOR_LINK_QOS="$2" ;;
                            *) echo "error: --link-qos must be 'reliable' or 'wireless', got '${2:-}'" >&2; exit 2 ;; esac
                        shift 2 ;;
            *) REST+=("$1"); shift ;;
        esac
    done
}
ros_params_args() {
    local f
    printf '%s\n' --ros-args
    for f in "${PARAMS[@]}"; do printf '%s\n' --params-file "$f"; done
}

# Processes started by this script, stopped in reverse order on exit, Ctrl-C or error. Each runs
# in a session of its own (setsid), so a Ctrl-C reaches only this script, which then stops them
# with SIGTERM; whatever ignores that for 5 s is killed with its whole process group.
PIDS=()
NAMES=()
COMMANDS=()
RESTARTS=()
start() {
    local name="$1"; shift
    setsid "$@" >"$LOG_DIR/$name.log" 2>&1 &
    PIDS+=("$!"); NAMES+=("$name"); COMMANDS+=("$(printf '%q ' "$@")"); RESTARTS+=(0)
    echo "[$(basename "$0")] started $name (pid $!), log: $LOG_DIR/$name.log" >&2
}
# Restart process i with the command it was started with (appending to its log).
restart() {
    local i="$1"
    RESTARTS[$i]=$((RESTARTS[$i] + 1))
    # The restarted process knows it is one (a restarted velocity loop waits for the operator's release).
    eval "EXCAVATOR_RESTART_COUNT=${RESTARTS[$i]} setsid ${COMMANDS[$i]} >>\"\$LOG_DIR/\${NAMES[\$i]}.log\" 2>&1 &"
    PIDS[$i]=$!
    echo "[$(basename "$0")] restarted ${NAMES[$i]} (pid $!, restart ${RESTARTS[$i]} of $MAX_RESTARTS), log: $LOG_DIR/${NAMES[$i]}.log" >&2
}
stop_all() {
    # Every process but the first at once, then the first (the plant on the machine side), so that
    # it still sees the others' last messages.
    local rest=() i
    for ((i=${#NAMES[@]}-1; i>=1; i--)); do rest+=("${NAMES[$i]}"); done
    stop_phases "${rest[*]}" "${NAMES[0]:-}"
}
# Stop the started processes in phases: each argument is a space-separated list of names stopped
# together (SIGTERM, SIGKILL of the process group after 5 s); the next phase starts when they have
# exited. Processes not named in any phase are stopped in the last one. Shared memory is cleaned
# only after a process had to be killed (one that exits closes its own).
stop_phases() {
    local phase name i pid ticks targets killed=0 named=" $* "
    local phases=("$@")
    for i in "${!NAMES[@]}"; do
        [[ "$named" == *" ${NAMES[$i]} "* ]] || phases[${#phases[@]}-1]+=" ${NAMES[$i]}"
    done
    for phase in "${phases[@]}"; do
        targets=()
        for i in "${!NAMES[@]}"; do
            for name in $phase; do [ "${NAMES[$i]}" = "$name" ] && targets+=("$i"); done
        done
        for i in "${targets[@]+"${targets[@]}"}"; do kill -TERM "${PIDS[$i]}" 2>/dev/null; done
        for i in "${targets[@]+"${targets[@]}"}"; do
            pid="${PIDS[$i]}"
            ticks=0
            while kill -0 "$pid" 2>/dev/null && [ $ticks -lt 50 ]; do sleep 0.1; ticks=$((ticks + 1)); done
            if kill -0 "$pid" 2>/dev/null; then
                echo "[$(basename "$0")] ${NAMES[$i]} (pid $pid) ignored SIGTERM for 5 s; killing its process group" >&2
                kill -KILL -- "-$pid" 2>/dev/null
                killed=1
            fi
            wait "$pid" 2>/dev/null
        done
    done
    PIDS=(); NAMES=(); COMMANDS=(); RESTARTS=()
    [ "$killed" = 0 ] || clean_shm
}
# Remove the shared-memory segments of Fast DDS participants that died without closing them.
clean_shm() {
    "$VENV/bin/fastdds" shm clean >/dev/null 2>&1 || true
}
# Wait until every LOG_DIR/NAME.log given as NAME=TEXT contains TEXT (at most TIMEOUT s).
wait_for_logs() {
    local timeout="$1"; shift
    local deadline=$((SECONDS + timeout)) spec
    for spec in "$@"; do
        until grep -q -- "${spec#*=}" "$LOG_DIR/${spec%%=*}.log" 2>/dev/null; do
            if [ $SECONDS -ge $deadline ]; then
                echo "error: ${spec%%=*} not ready after ${timeout} s (see $LOG_DIR/${spec%%=*}.log)" >&2
                return 1
            fi
            sleep 0.2
        done
    done
}

# Supervise the started processes until a signal arrives. A process that crashes (killed by a
# signal, or exit code 1) is restarted after RESTART_DELAY_S, at most MAX_RESTARTS times, unless
# EXCAVATOR_RESTART=never; one that exits otherwise (0, or 2 for a refused configuration), or
# crashes once too often, stops the rest and ends the script with its exit code.
MAX_RESTARTS="${EXCAVATOR_MAX_RESTARTS:-5}"
RESTART_DELAY_S="${EXCAVATOR_RESTART_DELAY_S:-1}"
wait_any() {
    local i rc
    while true; do
        for i in "${!PIDS[@]}"; do
            if ! kill -0 "${PIDS[$i]}" 2>/dev/null; then
                wait "${PIDS[$i]}"; rc=$?
                if [ "${EXCAVATOR_RESTART:-on-crash}" != never ] && { [ "$rc" -gt 128 ] || [ "$rc" -eq 1 ]; } &&
                        [ "${RESTARTS[$i]}" -lt "$MAX_RESTARTS" ]; then
                    echo "[$(basename "$0")] ${NAMES[$i]} crashed (exit code $rc); restarting it in ${RESTART_DELAY_S} s" >&2
                    clean_shm
                    sleep "$RESTART_DELAY_S"
                    restart "$i"
                    continue
                fi
                echo "[$(basename "$0")] ${NAMES[$i]} exited with code $rc; stopping the rest (log: $LOG_DIR/${NAMES[$i]}.log)" >&2
                return "$rc"
            fi
        done
        sleep 0.2
    done
}
trap_stop() {
    trap 'stop_all; exit 130' INT
    trap 'stop_all; exit 143' TERM
    trap 'stop_all' EXIT
}
