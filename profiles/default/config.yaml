# Local default profile: snakemake reads profiles/default automatically when run from the
# repository root (it is the default --workflow-profile). Command-line options override it.
# Use every core of this machine; jobs share them according to their `threads`.
cores: all
# Show each shell command as it runs.
printshellcmds: true
# After an interruption, redo jobs whose output may be incomplete instead of stopping.
rerun-incomplete: true
# Print the log of a failed job.
show-failed-logs: true
# Keep going with independent jobs when one fails, so one bad point does not stop the sweep.
keep-going: true
