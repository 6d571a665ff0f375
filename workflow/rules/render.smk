# The renderer (`scatterlib render`, docs/render.md): the master's report's scenes
# (examples/scenes/NAME.yaml, config `render.scenes`) rendered into the report, and the
# renderer's RMS pixel error against render time (`render.convergence`). Every rule is one
# `scatterlib` call; paths come from workflow/layout.py, settings (RENDER) and the command
# helpers (render_command, ...) from common.smk.


rule render:
    output:
        image=PATHS.result("render_image"),
        png=report(
            PATHS.result("render_png"),
            caption="../report/render.rst",
            category="Renderer",
            subcategory="scenes of the master's report",
            labels={"scene": "{render_scene}"},
        ),
    input:
        scene=render_scene_file,
    log:
        PATHS.log("render"),
    benchmark:
        PATHS.benchmark("render")
    params:
        command=render_command,
    threads: RENDER["threads"]
    resources:
        mem_mb=RENDER["mem_mb"],
        runtime=RENDER["runtime"],
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "{params.command} > {log:q} 2>&1"


rule render_convergence_reference:
    output:
        PATHS.result("render_convergence_reference"),
    input:
        scene=RENDER["convergence"]["scene"],
    log:
        PATHS.log("render_convergence_reference"),
    benchmark:
        PATHS.benchmark("render_convergence_reference")
    params:
        # seed 0 for the reference, 1, 2, ... for the runs: independent random streams
        command=lambda wildcards, input, output, threads: render_convergence_command(
            input, output, threads, RENDER["convergence"]["reference_time"], 0),
    threads: RENDER["threads"]
    resources:
        mem_mb=RENDER["mem_mb"],
        runtime=RENDER["runtime"],
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "{params.command} > {log:q} 2>&1"


rule render_convergence_run:
    output:
        PATHS.result("render_convergence_run"),
    input:
        scene=RENDER["convergence"]["scene"],
    log:
        PATHS.log("render_convergence_run"),
    benchmark:
        PATHS.benchmark("render_convergence_run")
    params:
        command=lambda wildcards, input, output, threads: render_convergence_command(
            input, output, threads, wildcards.seconds,
            1 + render_convergence_times().index(wildcards.seconds)),
    threads: RENDER["threads"]
    resources:
        mem_mb=RENDER["mem_mb"],
        runtime=RENDER["runtime"],
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "{params.command} > {log:q} 2>&1"


rule render_convergence_study:
    output:
        table=PATHS.result("render_convergence_table"),
        figure=report(
            PATHS.result("render_convergence_figure"),
            caption="../report/render_convergence.rst",
            category="Renderer",
            subcategory="error against render time",
            labels={"study": "RMS pixel error against render time"},
        ),
    input:
        reference=rules.render_convergence_reference.output[0],
        runs=expand(rules.render_convergence_run.output[0],
                    seconds=render_convergence_times()),
    log:
        PATHS.log("render_convergence_study"),
    benchmark:
        PATHS.benchmark("render_convergence_study")
    params:
        out_dir=lambda wildcards, output: Path(output.table).parent,
    threads: res("study", "threads")
    resources:
        mem_mb=res("study", "mem_mb"),
        runtime=res("study", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib study render-convergence {input.reference:q} {input.runs:q}"
        " --out-dir {params.out_dir:q} > {log:q} 2>&1"
