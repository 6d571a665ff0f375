# scatterlib sweep: Monte-Carlo light scattering in infinite homogeneous media over
# Henyey-Greenstein anisotropy g and albedo, from photon tracing to the HTML report.
#
#   snakemake                                 # default sweep (config/config.yaml), all cores
#   snakemake --configfile config/ci.yaml     # reduced CI sweep
#   snakemake --report results/report.html    # one self-contained HTML report
#   snakemake --workflow-profile profiles/slurm   # same workflow on a SLURM cluster
#
# This file is the table of contents. Every rule is one `scatterlib` command; the rule files,
# the results layout (workflow/layout.py) and the config are described in docs/workflow.md
# and config/README.md.

from snakemake.utils import min_version

min_version("8.20")


configfile: "config/config.yaml"


report: "workflow/report/workflow.rst"


# Config validation and reading, results layout, the `simulate` command line, targets.
include: "workflow/rules/common.smk"
# Chunked tracing, merging of chunks, `scatterlib inspect` of every merged file.
include: "workflow/rules/simulate.smk"
# Lobe-model fits of every pencil point.
include: "workflow/rules/fit.smk"
# Validation figures and tables against transport theory.
include: "workflow/rules/validate.smk"
# Sweep-wide summary tables and figures.
include: "workflow/rules/summarize.smk"
# Studies: error against run time, lobe-parameter uncertainty, extreme-case suite.
include: "workflow/rules/studies.smk"
# The renderer: the master's report's scenes, error against render time.
include: "workflow/rules/render.smk"
# The lobe model of the whole medium: its own sweep, the build, the cross-validation.
include: "workflow/rules/model.smk"


rule all:
    input:
        final_targets(),
        study_targets(),
        render_targets(),
        model_targets(),
    default_target: True
