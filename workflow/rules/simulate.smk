# Tracing: every (scene, g, albedo) point is split into `chunks` independent random streams
# (same seed, chunk index k), each its own job; `merge` combines them with photon-weighted means
# and correctly combined standard errors; `inspect` checks the merged file and keeps its summary.


rule simulate_chunk:
    output:
        PATHS.result("chunk"),
    input:
        scene_config_input,
    log:
        PATHS.log("simulate_chunk"),
    benchmark:
        PATHS.benchmark("simulate_chunk")
    params:
        command=chunk_command,
    threads: res("simulate", "threads")
    resources:
        mem_mb=res("simulate", "mem_mb"),
        runtime=res("simulate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "{params.command} > {log:q} 2>&1"


rule merge:
    output:
        PATHS.result("sim"),
    input:
        chunk_files,
    log:
        PATHS.log("merge"),
    benchmark:
        PATHS.benchmark("merge")
    threads: res("merge", "threads")
    resources:
        mem_mb=res("merge", "mem_mb"),
        runtime=res("merge", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib merge {input:q} -o {output:q} > {log:q} 2>&1"


rule inspect:
    output:
        PATHS.result("inspect"),
    input:
        rules.merge.output,
    log:
        PATHS.log("inspect"),
    benchmark:
        PATHS.benchmark("inspect")
    threads: res("inspect", "threads")
    resources:
        mem_mb=res("inspect", "mem_mb"),
        runtime=res("inspect", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib inspect {input:q} > {output:q} 2> {log:q}"
