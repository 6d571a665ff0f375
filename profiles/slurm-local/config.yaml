# Additions to profiles/slurm for the one-machine SLURM cluster of scripts/slurm-local.sh
# (docs/workflow.md, "Trying the SLURM profile on one machine"). Use both profiles:
#   snakemake --profile profiles/slurm-local --workflow-profile profiles/slurm
# Not for a real cluster: there the plugin's defaults (sacct, first check after 40 s) are right.

# That cluster has no accounting database (slurmdbd), so sacct has nothing to report: job states
# come from squeue, which keeps finished jobs there for MinJobAge = 3600 s.
slurm-status-command: squeue
# Jobs start at once on the idle local node: first status check 5 s after submission, not 40 s.
slurm-init-seconds-before-status-checks: 5
