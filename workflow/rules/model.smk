# The lobe model of the whole medium: a pencil sweep of its own on one grid in transport mean
# free paths (model.* of the config), both lobe models fitted to the multiply scattered light,
# the model built from the fits, and its cross-validation (docs/lobe-model.md).


rule model_simulate_chunk:
    output:
        PATHS.result("model_chunk"),
    log:
        PATHS.log("model_simulate_chunk"),
    benchmark:
        PATHS.benchmark("model_simulate_chunk")
    params:
        command=model_chunk_command,
    threads: res("model_simulate", "threads")
    resources:
        mem_mb=res("model_simulate", "mem_mb"),
        runtime=res("model_simulate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "{params.command} > {log:q} 2>&1"


rule model_merge:
    output:
        PATHS.result("model_sim"),
    input:
        model_chunk_files,
    log:
        PATHS.log("model_merge"),
    benchmark:
        PATHS.benchmark("model_merge")
    threads: res("merge", "threads")
    resources:
        mem_mb=res("merge", "mem_mb"),
        runtime=res("merge", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib merge {input:q} -o {output:q} > {log:q} 2>&1"


rule model_fit:
    output:
        PATHS.result("model_fits"),
    input:
        rules.model_merge.output,
    log:
        PATHS.log("model_fit"),
    benchmark:
        PATHS.benchmark("model_fit")
    params:
        args=shlex.join(["--light", "multiple"] + MODEL["fit_args"]),
    threads: res("model_fit", "threads")
    resources:
        mem_mb=res("model_fit", "mem_mb"),
        runtime=res("model_fit", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib fit {input:q} -o {output:q} --jobs {threads} {params.args} > {log:q} 2>&1"


rule model_build:
    output:
        PATHS.result("model"),
    input:
        fits=model_fit_files(),
        config=workflow.configfiles,
    log:
        PATHS.log("model_build"),
    benchmark:
        PATHS.benchmark("model_build")
    threads: res("model_build", "threads")
    resources:
        mem_mb=res("model_build", "mem_mb"),
        runtime=res("model_build", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib model build {input.fits:q} --config-file {input.config:q} -o {output:q}"
        " > {log:q} 2>&1"


rule model_check:
    output:
        report(
            directory(PATHS.result("model_check")),
            patterns=["{figure}.png"],
            caption="../report/model.rst",
            category="Lobe model",
            labels={"figure": "{figure}"},
        ),
    input:
        model=rules.model_build.output,
        fits=model_fit_files(),
        sims=model_sim_files(),
        test_fits=model_fit_files(extra=True),
        test_sims=model_sim_files(extra=True),
    log:
        PATHS.log("model_check"),
    benchmark:
        PATHS.benchmark("model_check")
    threads: res("model_build", "threads")
    resources:
        mem_mb=res("model_build", "mem_mb"),
        runtime=res("model_build", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib model check {input.model:q} --fits {input.fits:q} --sims {input.sims:q}"
        " --test-fits {input.test_fits:q} --test-sims {input.test_sims:q} -o {output:q}"
        " > {log:q} 2>&1"


rule model_render:
    output:
        report(
            directory(PATHS.result("model_render")),
            patterns=["{figure}.png"],
            caption="../report/model_render.rst",
            category="Lobe model",
            labels={"figure": "{figure}"},
        ),
    input:
        model=rules.model_build.output,
        scenes=MODEL.get("render", {}).get("scenes", []),
    log:
        PATHS.log("model_render"),
    benchmark:
        PATHS.benchmark("model_render")
    params:
        command=lambda wildcards, input, output: model_render_command(input, output),
    threads: res("model_build", "threads")
    resources:
        mem_mb=res("model_build", "mem_mb"),
        runtime=res("model_build", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "{params.command} > {log:q} 2>&1"
