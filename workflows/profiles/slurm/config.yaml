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
# (minutes); it polls `sacct`. Every key below is a long command-line option without `--`.
# Snakemake 8 removed `--slurm`: there, install snakemake-executor-plugin-slurm and replace
# `slurm: true` with `executor: slurm` (the resources keep their names).
#
# Needs: a filesystem shared by the submit host and the nodes holding the case table, the CTs,
# the output root, the working directory (.snakemake/) and the ctfix binary, and Snakemake
# installed on the nodes (the job script runs `python3 -m snakemake` there). The summary runs on
# the submit host (a local rule).

slurm: true

# At most this many jobs queued or running at once (one job = one stage of one case).
jobs: 50

# Account and partition of every job. Snakemake guesses the account with sacctmgr and otherwise
# lets sbatch use the cluster's default partition; uncomment to set them.
# default-resources:
#   - slurm_account=my_project
#   - slurm_partition=cpu

# A job that Slurm kills (out of memory, node failure, time limit) is retried once with twice
# the memory (the rules' mem_mb scales with the attempt number). A case whose ctfix run fails
# on its input is not a job failure: it is recorded and shows up in summary.tsv.
restart-times: 1

# Keep going with the other cases when a job fails anyway.
keep-going: true

# Shared filesystems can show a node's outputs late on the submit host.
latency-wait: 60

# Jobs that were running when Snakemake was stopped are run again.
rerun-incomplete: true

# Be gentle with slurmctld.
max-status-checks-per-second: 1

# Cores for the local rule (the summary) on the submit host.
local-cores: 1

# Per-rule overrides of the Snakefile's threads and resources, e.g. for large scans (the
# defaults are 2 threads, 1024 MB, 60 min for extract; 2 threads, 512 MB, 20 min for fixture):
# set-threads:
#   - extract=8
# set-resources:
#   - extract:mem_mb=4096
#   - extract:runtime=120
