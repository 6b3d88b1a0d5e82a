#!/bin/sh
# A fake service manager for the deployment tests (no systemd in the sandbox):
#   fakesvc.sh daemon-reload | enable UNIT_PATH | restart UNIT_PATH | is-active UNIT_PATH | stop UNIT_PATH
# "restart" runs the unit file's ExecStart in the background, like systemd would.
act=$1
unit=$2
echo "$act $unit" >> "$(dirname "$0")/calls.log"
stop() {
    if [ -f "$unit.pid" ]; then
        pid=$(cat "$unit.pid")
        kill "$pid" 2>/dev/null
        i=0
        while kill -0 "$pid" 2>/dev/null && [ $i -lt 50 ]; do sleep 0.1; i=$((i+1)); done
        rm -f "$unit.pid"
    fi
}
case "$act" in
    daemon-reload) exit 0 ;;
    enable) test -f "$unit" && touch "$unit.enabled" ;;
    stop) stop ;;
    restart)
        test -f "$unit" || { echo "no unit $unit" >&2; exit 5; }
        stop
        cmd=$(sed -n 's/^ExecStart=//p' "$unit")
        nohup sh -c "exec $cmd" > "$unit.log" 2>&1 < /dev/null &
        echo $! > "$unit.pid" ;;
    is-active) test -f "$unit.pid" && kill -0 "$(cat "$unit.pid")" 2>/dev/null ;;
    *) echo "unknown action $act" >&2; exit 2 ;;
esac
