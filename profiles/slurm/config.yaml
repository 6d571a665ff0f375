# SLURM profile (snakemake-executor-plugin-slurm, in pyproject's `workflow` extra).
# Use it instead of the local default profile:
#   snakemake --workflow-profile profiles/slurm
# Each job becomes one sbatch submission; its `threads` become --cpus-per-task, and its
# `mem_mb` and `runtime` (minutes), declared per rule in config/config.yaml's `resources`,
# become --mem and --time. The working directory must be on a file system shared by the nodes.

executor: slurm
# Jobs queued or running at once.
jobs: 200
# Seconds to wait for output files to appear on the shared file system after a job ends.
latency-wait: 60
# Resubmit a failed job once (e.g. a node failure), then give up on it.
retries: 1
# After an interruption, redo jobs whose output may be incomplete.
rerun-incomplete: true
# Keep going with independent jobs when one fails.
keep-going: true
printshellcmds: true
show-failed-logs: true
# Defaults for any job without its own value. Uncomment and set your cluster's account and
# partition, or give them on the command line:
#   --default-resources slurm_account=ACCOUNT slurm_partition=PARTITION
# (without an account, the plugin asks sacctmgr for your default one).
default-resources:
  mem_mb: 2000
  runtime: 30
  # slurm_account: myaccount
  # slurm_partition: compute
