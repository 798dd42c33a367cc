#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The batch workflow on a real Slurm: a one-node Slurm 22.05 from Debian (munged, slurmctld,
# slurmd, all on 127.0.0.1, started by hand, no accounting) runs the batch demo's cases through
# workflows/profiles/slurm with $USER unset. Checks:
#   - summary.tsv equals the local run's (timings and memory aside), fixtures byte-identical;
#   - one sbatch job per case and stage, each with the rule's --mem, --time and CPUs, all
#     COMPLETED: the broken case is recorded, not retried;
#   - a job that Slurm kills for its memory is retried with twice the memory and time;
#   - the daemons listen on 127.0.0.1 only, and are stopped (exactly those started) on exit.
# Accounting: none (accounting_storage/none). Snakemake 7.21 then follows jobs with scontrol,
# which forgets a finished job MinJobAge seconds after it ends (300 by default): MinJobAge is
# set to an hour, far above the time between two checks of one job. slurmdbd and MariaDB would
# add two daemons and a database for nothing this test needs.
# Usage: tests/workflow/slurm_cluster.sh CTFIX_BINARY
# Exit 0 pass, 1 fail, 77 skipped (not root: the daemons need it; or no snakemake).
set -euo pipefail
if [ $# -lt 1 ]; then
    echo "usage: $0 CTFIX_BINARY" >&2
    exit 2
fi
ctfix="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
py=/usr/bin/python3
if [ "$(id -u)" != 0 ]; then
    echo "SKIP: starting munged, slurmctld and slurmd needs root"
    exit 77
fi
if ! command -v snakemake >/dev/null; then
    echo "SKIP: snakemake is not installed (apt-get install snakemake)"
    exit 77
fi
fail() { echo "FAIL: $*"; keep=1; exit 1; }

# Debian's Slurm and munge, installed when missing (no daemon is started by the packages here:
# there is no init system to start them; the test starts its own).
# Also ss (iproute2) and pgrep (procps), which minimal images can lack.
missing=()
for p in munge slurmctld slurmd slurm-client iproute2 procps; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
    echo "installing ${missing[*]}"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null ||
        { DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
          DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null; } ||
        fail "could not install ${missing[*]}"
fi

tmp="$(mktemp -d /tmp/ctfix-slurm.XXXXXX)"   # short, no spaces: munge's socket path, Snakemake's cd
keep="${CTFIX_TEST_KEEP:-0}"
conf="$tmp/slurm"
mkdir -p "$conf/state" "$conf/spool" "$conf/munge"
export SLURM_CONF="$conf/slurm.conf"

# Stops exactly the daemons this test started: the PID in each PID file, if that process is
# still the daemon it was (its name, and its command line or open files naming this test's folder).
stop_daemon() {
    local pidfile="$1" name="$2" pid
    [ -f "$pidfile" ] || return 0
    pid="$(cat "$pidfile")"
    [ -n "$pid" ] && [ -d "/proc/$pid" ] || return 0
    [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$name" ] || return 0
    kill "$pid" 2>/dev/null || return 0
    for _ in $(seq 50); do [ -d "/proc/$pid" ] || return 0; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
}
cleanup() {
    local rc=$?
    if [ -f "$conf/slurmctld.pid" ]; then
        scancel --full --quiet "--user=$(id -un)" 2>/dev/null || true
        for _ in $(seq 50); do [ -z "$(squeue -h 2>/dev/null)" ] && break; sleep 0.2; done
    fi
    stop_daemon "$conf/slurmd.pid" slurmd
    stop_daemon "$conf/slurmctld.pid" slurmctld
    stop_daemon "$conf/munge/munged.pid" munged
    # A job step of this cluster left behind (slurmstepd outlives slurmd) belongs to this test.
    for pid in $(pgrep -x slurmstepd 2>/dev/null); do
        grep -qs "$conf" "/proc/$pid/environ" && kill -9 "$pid" 2>/dev/null || true
    done
    if [ "$keep" = 0 ] && [ "$rc" = 0 ]; then rm -rf "$tmp"; else echo "outputs kept in $tmp"; fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Two free TCP ports on 127.0.0.1 for slurmctld and slurmd.
read -r ctld_port slurmd_port < <("$py" -c '
import socket
s = [socket.socket() for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*(x.getsockname()[1] for x in s))')
host="$(hostname -s)"
cpus="$(nproc)"
mem_mib="$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)"
cp /etc/munge/munge.key "$conf/munge/munge.key"
chmod 400 "$conf/munge/munge.key"
cat >"$SLURM_CONF" <<EOF
# One node on localhost for tests/workflow/slurm_cluster.sh.
ClusterName=ctfixtest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$conf/munge/munge.socket
StateSaveLocation=$conf/state
SlurmdSpoolDir=$conf/spool
SlurmctldPidFile=$conf/slurmctld.pid
SlurmdPidFile=$conf/slurmd.pid
SlurmctldLogFile=$conf/slurmctld.log
SlurmdLogFile=$conf/slurmd.log
# No cgroups in a container: processes tracked through /proc, memory limits enforced by the
# accounting gatherer (sampled every second; a step over its --mem is killed).
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
JobAcctGatherType=jobacct_gather/linux
JobAcctGatherFrequency=task=1
JobAcctGatherParams=OverMemoryKill
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MinJobAge=3600
ReturnToService=2
MpiDefault=none
# Listen on the configured addresses only, not on every interface.
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
NodeName=ci1 NodeHostname=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mib State=UNKNOWN
PartitionName=ci Nodes=ci1 Default=YES MaxTime=INFINITE State=UP
EOF

munged --force --socket="$conf/munge/munge.socket" --key-file="$conf/munge/munge.key" \
    --log-file="$conf/munge/munged.log" --pid-file="$conf/munge/munged.pid" \
    --seed-file="$conf/munge/munged.seed" || fail "munged did not start"
slurmctld -i || fail "slurmctld did not start (see $conf/slurmctld.log)"
slurmd -N ci1 || fail "slurmd did not start (see $conf/slurmd.log)"
for _ in $(seq 100); do
    [ "$(sinfo -h -n ci1 -o %T 2>/dev/null)" = idle ] && break
    sleep 0.2
done
[ "$(sinfo -h -n ci1 -o %T)" = idle ] || fail "node ci1 is not idle: $(sinfo -h -n ci1 -o '%T %E')"

# Every TCP listener of the daemons is on 127.0.0.1 (munged has only its UNIX socket).
pids="$(cat "$conf/slurmctld.pid") $(cat "$conf/slurmd.pid") $(cat "$conf/munge/munged.pid")"
listeners="$(ss -Hltnp 2>/dev/null || true)"
for pid in $pids; do
    while read -r line; do
        [ -n "$line" ] || continue
        addr="$(echo "$line" | awk '{print $4}')"
        case "$addr" in 127.0.0.1:*) ;; *) fail "a daemon (pid $pid) listens on $addr: $line" ;; esac
    done < <(echo "$listeners" | grep "pid=$pid," || true)
done
echo "$listeners" | grep -q "pid=$(cat "$conf/slurmctld.pid")," || fail "slurmctld is not listening"

# The batch demo's cases, run locally and through the Slurm profile ($USER and $LOGNAME unset).
demo="$tmp/demo"
mkdir -p "$demo"
"$here/workflows/demo_cases.sh" "$demo" "$ctfix"
t0=$(date +%s)
snakemake -s "$here/workflows/Snakefile" --directory "$demo" --cores 2 \
    --config cases="$demo/cases.tsv" out="$demo/local" ctfix="$ctfix" >"$tmp/local.log" 2>&1 ||
    { tail -n 30 "$tmp/local.log"; fail "the local run failed"; }
t1=$(date +%s)
env -u USER -u LOGNAME snakemake -s "$here/workflows/Snakefile" --directory "$demo" \
    --profile "$here/workflows/profiles/slurm" \
    --config cases="$demo/cases.tsv" out="$demo/slurm" ctfix="$ctfix" >"$tmp/slurm.log" 2>&1 ||
    { tail -n 40 "$tmp/slurm.log"; fail "the Slurm run failed"; }
t2=$(date +%s)
echo "local run $((t1 - t0)) s, Slurm run $((t2 - t1)) s"

scontrol show job -o >"$tmp/jobs.txt" 2>/dev/null || true
"$py" - "$demo" "$tmp/jobs.txt" <<'PY' || fail "the Slurm run differs from the local one (above)"
import csv, os, re, sys
demo, jobs_txt = sys.argv[1], sys.argv[2]
def table(path):
    rows = list(csv.DictReader(open(path), delimiter="\t"))
    timing = {"extract_s", "fixture_s", "wall_s", "peak_rss_mib"}
    return [{k: v for k, v in r.items() if k not in timing} for r in rows]
local, slurm = table(os.path.join(demo, "local", "summary.tsv")), table(os.path.join(demo, "slurm", "summary.tsv"))
errors = []
if local != slurm:
    errors.append(f"summary.tsv differs:\n  local {local}\n  slurm {slurm}")
cases = [r["case_id"] for r in local]
if len(cases) != 5 or sum(r["status"] == "failed" for r in local) != 1:
    errors.append(f"expected 5 cases with one failed, got {local}")
for r in local:
    if r["status"] != "ok":
        continue
    for name in ("fixture.stl", "fixture.3mf"):
        a = open(os.path.join(demo, "local", r["case_id"], "fixture", name), "rb").read()
        b = open(os.path.join(demo, "slurm", r["case_id"], "fixture", name), "rb").read()
        if a != b:
            errors.append(f"{r['case_id']}/fixture/{name} differs between the runs")
# One job per case and stage, each COMPLETED, with the rule's memory, time and CPUs.
jobs = [dict(re.findall(r"(\w+)=(\S*)", line)) for line in open(jobs_txt) if line.strip()]
seen = {}
for j in jobs:
    m = re.search(r"rule_(extract|fixture)", j.get("StdOut", ""))
    wrap = j.get("Command", "")
    if not m:
        continue
    seen.setdefault(m.group(1), []).append(j)
expect = {"extract": ("1G", "01:00:00"), "fixture": ("512M", "00:20:00")}
for stage, (mem, limit) in expect.items():
    got = seen.get(stage, [])
    if len(got) != len(cases):
        errors.append(f"{len(got)} {stage} jobs for {len(cases)} cases (a retry, or a missing job)")
    for j in got:
        if j.get("JobState") != "COMPLETED":
            errors.append(f"{stage} job {j.get('JobId')} ended {j.get('JobState')}")
        if j.get("MinMemoryNode") != mem or j.get("TimeLimit") != limit or j.get("NumCPUs") != "2":
            errors.append(f"{stage} job {j.get('JobId')}: memory {j.get('MinMemoryNode')}, time {j.get('TimeLimit')}, "
                          f"CPUs {j.get('NumCPUs')}; expected {mem}, {limit}, 2")
for e in errors:
    print(e)
print(f"{sum(len(v) for v in seen.values())} sbatch jobs; summary equal: {local == slurm}")
sys.exit(1 if errors else 0)
PY

# A job over its memory: 20 MB, less than Snakemake's own job process needs. Slurm kills it;
# the retry asks for 40 MB and twice the time, and is killed too; the run then fails, and the
# failure is reported, not retried again.
mem="$tmp/memory"
mkdir -p "$mem"
grep -v "^#" "$demo/cases.tsv" | head -n 2 >"$demo/memory-cases.tsv"   # the header and long-bone
if env -u USER snakemake -s "$here/workflows/Snakefile" --directory "$mem" \
        --profile "$here/workflows/profiles/slurm" \
        --config cases="$demo/memory-cases.tsv" out="$mem/out" ctfix="$ctfix" extract_mem_mb=20 extract_runtime=3 \
        >"$tmp/memory.log" 2>&1; then
    fail "a run whose extract job is over its memory limit succeeded"
fi
scontrol show job -o >"$tmp/jobs.txt" 2>/dev/null || true
"$py" - "$mem" "$tmp/jobs.txt" <<'PY' || { tail -n 30 "$tmp/memory.log"; fail "the memory retry (above)"; }
import os, re, sys
mem, jobs_txt = sys.argv[1], sys.argv[2]
jobs = [dict(re.findall(r"(\w+)=(\S*)", line)) for line in open(jobs_txt) if line.strip()]
mine = [j for j in jobs if j.get("WorkDir") == mem and "rule_extract" in j.get("StdOut", "")]
mine.sort(key=lambda j: int(j["JobId"]))
got = [(j.get("MinMemoryNode"), j.get("TimeLimit"), j.get("JobState")) for j in mine]
print("extract attempts (memory, time, state):", got)
expected = [("20M", "00:03:00"), ("40M", "00:06:00")]
if [g[:2] for g in got] != expected or any(g[2] == "COMPLETED" for g in got):
    print(f"expected two failed attempts with {expected}")
    sys.exit(1)
killed = 0
for j in mine:
    log = j["StdOut"].replace("%j", j["JobId"])
    log = log if os.path.isabs(log) else os.path.join(mem, log)
    if os.path.exists(log) and "exceeded memory limit" in open(log, errors="replace").read():
        killed += 1
if killed != 2:
    print(f"{killed} of the 2 attempts' Slurm logs say the job exceeded its memory limit")
    sys.exit(1)
PY
grep -q "exceeded memory limit\|SLURM status is: 'FAILED'\|SLURM status is: 'OUT_OF_MEMORY'" "$tmp/memory.log" ||
    fail "Snakemake's log does not report the failed job"
echo "PASS: the Slurm profile ran the batch demo as the local run did; a job over its memory was retried with twice the memory"
