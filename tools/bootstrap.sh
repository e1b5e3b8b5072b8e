#!/usr/bin/env bash
# The system packages of tools/system-packages.txt: as root, install the missing ones
# (apt-get update first); otherwise print one line naming them and the command that installs
# them. Missing packages never stop `make test` or `make demo` locally (the tests that need
# one skip with the reason), but under CI=true a failed install is an error (exit 1).
# LEOPOL_SYSTEM_PACKAGES: another list file (used by the tests of this script).
set -u
cd "$(dirname "$0")/.."
list=${LEOPOL_SYSTEM_PACKAGES:-tools/system-packages.txt}
ci=false
case "${CI:-}" in 1|true|TRUE|True|yes) ci=true ;; esac
[ -r "$list" ] || { echo "leopol: cannot read the system package list $list"; exit 1; }
pkgs=$(sed 's/#.*//' "$list" | xargs)
if ! command -v dpkg-query >/dev/null 2>&1; then
    echo "leopol: cannot check the system packages (no dpkg-query): the tests that need" \
         "$pkgs skip if they are missing"
    exit 0
fi
missing=""
for p in $pkgs; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "ok installed" || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "leopol: installing the missing system packages:$missing"
    export DEBIAN_FRONTEND=noninteractive
    if apt-get update -qq && apt-get install -y -qq --no-install-recommends $missing >/dev/null
    then
        exit 0
    fi
    echo "leopol: apt-get could not install$missing (output above); the tests that need them" \
         "$([ $ci = true ] && echo fail under CI=true || echo skip)"
else
    echo "leopol: missing system packages:$missing (the tests that need them" \
         "$([ $ci = true ] && echo fail under CI=true || echo skip)); install them with:" \
         "sudo apt-get install -y --no-install-recommends$missing"
fi
[ $ci = true ] && exit 1
exit 0
