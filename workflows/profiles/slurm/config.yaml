# SPDX-License-Identifier: Apache-2.0
# Snakemake profile: run workflows/Snakefile on a Slurm cluster. docs/batch.md explains it.
#
#   snakemake -s workflows/Snakefile --profile workflows/profiles/slurm \
#       --config cases=/shared/study/cases.tsv out=/shared/study/results ctfix=/shared/bin/ctfix
#   (/shared/bin holds both ctfix, the launcher, and the ctfix-core it starts.)
#
# Written for Snakemake 7.x, the version Debian 12 ships (7.21.0): its built-in Slurm executor
# (`--slurm`, Snakemake >= 7.19) submits each job with `sbatch`, passing the rule's `threads` as
# --cpus-per-task, `resources: mem_mb` as --mem (MiB) and `resources: runtime` as --time
# (minutes); it follows the jobs with `sacct`, or with `scontrol` where accounting is off.
# Every key below is a long command-line option without `--`. Snakemake 8 removed `--slurm`:
# there, install snakemake-executor-plugin-slurm and replace `slurm: true` with
# `executor: slurm` (the resources keep their names). Tested on a one-node Slurm 22.05 from
# Debian (tests/workflow/slurm_cluster.sh).
#
# Needs: a filesystem shared by the submit host and the nodes holding the case table, the CTs,
# the output root, the working directory (.snakemake/) and the ctfix binary, and on the nodes
# the same Python interpreter as on the submit host, at the same path, with Snakemake: each job
# runs `<that interpreter> -m snakemake` (e.g. /usr/bin/python3). The summary runs on the
# submit host (a local rule).

slurm: true

# At most this many jobs queued or running at once (one job = one stage of one case).
jobs: 20

# Snakemake 7.21 checks one job's state per status check, and between two passes over its jobs
# waits 1 / this many seconds: with N jobs queued each is seen about every N seconds (here at
# most every 20 s), so a finished job's successor is submitted up to that much later. Above 1,
# Snakemake 7.21's Slurm executor silently uses 0.03 instead (one check every 33 s): 1 is the
# fastest it allows. Each check is one `sacct` call (slurmdbd) or, without accounting, one
# `scontrol` call (slurmctld). For a study of many small cases, fewer `jobs` see each job sooner;
# for long jobs more `jobs` run more at once.
max-status-checks-per-second: 1

# Account and partition of every job. Without an account, Snakemake 7.21 takes the account of
# the first job `sacct -nu $USER` lists for today (any of your projects' accounts) and checks it
# with sacctmgr; an account it cannot confirm stops the whole run. Set the account if you have
# more than one. Without a partition it uses the cluster's default (sinfo's '*').
# default-resources:
#   - slurm_account=my_project
#   - slurm_partition=cpu

# A job that Slurm kills (out of memory, node failure, time limit) is retried once with twice
# the memory and twice the time limit (the rules' mem_mb and runtime scale with the attempt
# number). A case whose ctfix run fails on its input is not a job failure: it is recorded once
# and shows up in summary.tsv.
restart-times: 1

# Keep going with the other cases when a job fails anyway.
keep-going: true

# Shared filesystems can show a node's outputs late on the submit host.
latency-wait: 60

# Jobs that were running when Snakemake was stopped are run again.
rerun-incomplete: true

# Cores for the local rule (the summary) on the submit host.
local-cores: 1

# Per-rule threads: the defaults are 2 for extract and fixture.
# set-threads:
#   - extract=8
# Memory and time: give the first attempt's values with --config (extract_mem_mb=4096
# extract_runtime=120, fixture_mem_mb=..., fixture_runtime=...), which keeps the doubling on a
# retry. `set-resources: - extract:mem_mb=4096` would replace the scaled value by a constant,
# and a retry would get the same memory again.
