# scatterlib sweep: Monte-Carlo light scattering in infinite homogeneous media over
# Henyey-Greenstein anisotropy g and albedo, from photon tracing to the HTML report.
#
#   snakemake                                 # default sweep (config/config.yaml), all cores
#   snakemake --configfile config/ci.yaml     # reduced CI sweep
#   snakemake --report results/report.html    # one self-contained HTML report
#   snakemake --workflow-profile profiles/slurm   # same workflow on a SLURM cluster
#
# Every rule is one `scatterlib` command; see docs/workflow.md and config/README.md.

from snakemake.utils import min_version

min_version("8.20")


configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


# Config validation (stops before any job), sweep points, file names.
include: "workflow/rules/common.smk"
# Chunked tracing, merging of chunks, `scatterlib inspect` of every merged file.
include: "workflow/rules/simulate.smk"
# Lobe-model fits of every pencil point.
include: "workflow/rules/fit.smk"
# Validation figures and tables against transport theory.
include: "workflow/rules/validate.smk"
# Sweep-wide summary tables and figures.
include: "workflow/rules/summarize.smk"
# Error against run time, lobe-parameter uncertainty, extreme-case suite.
include: "workflow/rules/studies.smk"


wildcard_constraints:
    scene="pencil|point",
    g=r"-?[0-9.]+(e-?[0-9]+)?",
    albedo=r"[0-9.]+(e-?[0-9]+)?",
    chunk=r"[0-9]+",
    backend="numba|opencl",
    estimator="collision|track-length",
    weighting="implicit|analog",
    photons=r"[0-9]+",


rule all:
    input:
        final_targets(),
        study_targets(),
    default_target: True
