# Studies beside the sweep, each with its own config section, results folder and resources:
# error against run time (`convergence:`), lobe-parameter uncertainty against photons
# (`lobe_errors:`) and the extreme-case suite (`extremes:`). Every rule is one `scatterlib`
# call; each study ends in one `scatterlib study` summary (table and figure).

# ---- error against run time: convergence/ ----


rule convergence_simulate:
    output:
        PATHS.result("convergence_run"),
    log:
        PATHS.log("convergence_simulate"),
    benchmark:
        PATHS.benchmark("convergence_simulate")
    params:
        command=convergence_command,
    # Timed: the job holds every core (timed_threads in common.smk), so no other job of the
    # run shares the machine while it is timed; on SLURM it asks for a node of its own.
    threads: timed_threads()
    resources:
        mem_mb=res("convergence", "mem_mb"),
        runtime=res("convergence", "runtime"),
        slurm_extra="--exclusive",
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "{params.command} > {log:q} 2>&1"


rule convergence_study:
    output:
        table=PATHS.result("convergence_table"),
        runs=PATHS.result("convergence_runs_table"),
        law=PATHS.result("convergence_law_table"),
        figure=report(
            PATHS.result("convergence_figure"),
            caption="../report/convergence.rst",
            category="Convergence and extreme cases",
            labels={"study": "error against trace time"},
        ),
    input:
        convergence_runs(),
    log:
        PATHS.log("convergence_study"),
    benchmark:
        PATHS.benchmark("convergence_study")
    params:
        out_dir=lambda wildcards, output: Path(output.table).parent,
    threads: res("study", "threads")
    resources:
        mem_mb=res("study", "mem_mb"),
        runtime=res("study", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib study convergence {input:q} --out-dir {params.out_dir:q} > {log:q} 2>&1"


# ---- lobe-parameter uncertainty against photons: lobe_errors/ ----


rule lobe_error_simulate:
    output:
        PATHS.result("lobe_error_sim"),
    log:
        PATHS.log("lobe_error_simulate"),
    benchmark:
        PATHS.benchmark("lobe_error_simulate")
    params:
        command=lobe_error_command,
    threads: res("lobe_error_simulate", "threads")
    resources:
        mem_mb=res("lobe_error_simulate", "mem_mb"),
        runtime=res("lobe_error_simulate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "{params.command} > {log:q} 2>&1"


rule lobe_error_fit:
    output:
        PATHS.result("lobe_error_fits"),
    input:
        rules.lobe_error_simulate.output,
    log:
        PATHS.log("lobe_error_fit"),
    benchmark:
        PATHS.benchmark("lobe_error_fit")
    params:
        bins=shlex.join(a for b in LOBE_ERRORS["bins"] for a in ("--mcmc-bin", b)),
        light=FIT_LIGHT,
    threads: res("lobe_error_fit", "threads")
    resources:
        mem_mb=res("lobe_error_fit", "mem_mb"),
        runtime=res("lobe_error_fit", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib fit {input:q} -o {output:q} --variants fixed --mcmc list {params.bins}"
        " --mcmc-variants fixed --jobs {threads} {params.light} > {log:q} 2>&1"


rule lobe_error_study:
    output:
        table=PATHS.result("lobe_error_table"),
        figure=report(
            PATHS.result("lobe_error_figure"),
            caption="../report/lobe_errors.rst",
            category="Convergence and extreme cases",
            labels={"study": "lobe-parameter uncertainty against photons"},
        ),
    input:
        expand(rules.lobe_error_fit.output[0], photons=LOBE_ERRORS["photons"]),
    log:
        PATHS.log("lobe_error_study"),
    benchmark:
        PATHS.benchmark("lobe_error_study")
    params:
        bins=shlex.join(a for b in LOBE_ERRORS["bins"] for a in ("--bin", b)),
        out_dir=lambda wildcards, output: Path(output.table).parent,
    threads: res("study", "threads")
    resources:
        mem_mb=res("study", "mem_mb"),
        runtime=res("study", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib study lobe-errors {input:q} {params.bins} --out-dir {params.out_dir:q}"
        " > {log:q} 2>&1"


# ---- extreme-case suite: extremes/ ----


rule extremes_simulate:
    output:
        PATHS.result("extreme_sim"),
    log:
        PATHS.log("extremes_simulate"),
    benchmark:
        PATHS.benchmark("extremes_simulate")
    params:
        command=extreme_command,
    threads: res("extremes_simulate", "threads")
    resources:
        mem_mb=res("extremes_simulate", "mem_mb"),
        runtime=res("extremes_simulate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "{params.command} > {log:q} 2>&1"


rule extremes_fit:
    output:
        PATHS.result("extreme_fits"),
    input:
        expand(rules.extremes_simulate.output[0], scene="pencil", allow_missing=True),
    log:
        PATHS.log("extremes_fit"),
    benchmark:
        PATHS.benchmark("extremes_fit")
    params:
        timeout=EXTREMES["timeout_s"],
        light=FIT_LIGHT,
    threads: res("extremes_fit", "threads")
    resources:
        mem_mb=res("extremes_fit", "mem_mb"),
        runtime=res("extremes_fit", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "timeout {params.timeout} scatterlib fit {input:q} -o {output:q} --mcmc none"
        " --jobs {threads} {params.light} > {log:q} 2>&1"


rule extremes_study:
    output:
        table=PATHS.result("extremes_table"),
        figure=report(
            PATHS.result("extremes_figure"),
            caption="../report/extremes.rst",
            category="Convergence and extreme cases",
            labels={"study": "extreme cases"},
        ),
    input:
        sims=extreme_runs(rules.extremes_simulate.output[0], ("pencil", "point"),
                          EXTREMES["backends"]),
        # lobe fits of the pencil runs of the first backend
        fits=extreme_runs(rules.extremes_fit.output[0], ("pencil",), EXTREMES["backends"][:1])
        if EXTREMES["fit"] else [],
    log:
        PATHS.log("extremes_study"),
    benchmark:
        PATHS.benchmark("extremes_study")
    params:
        out_dir=lambda wildcards, output: Path(output.table).parent,
    threads: res("study", "threads")
    resources:
        mem_mb=res("study", "mem_mb"),
        runtime=res("study", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib study extremes {input.sims:q} --fits {input.fits:q}"
        " --out-dir {params.out_dir:q} > {log:q} 2>&1"
