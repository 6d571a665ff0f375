# Tracing: every (scene, g, albedo) point is split into `chunks` independent random streams
# (same seed, chunk index k), each its own job; `merge` combines them with photon-weighted means
# and correctly combined standard errors; `inspect` checks the merged file and keeps its summary.


rule simulate_chunk:
    output:
        f"{OUT}/{{scene}}/g{{g}}_a{{albedo}}/chunks/chunk{{chunk}}.h5",
    input:
        scene_config_input,
    log:
        f"{OUT}/logs/simulate/{{scene}}/g{{g}}_a{{albedo}}/chunk{{chunk}}.log",
    benchmark:
        f"{OUT}/benchmarks/simulate/{{scene}}/g{{g}}_a{{albedo}}/chunk{{chunk}}.tsv"
    params:
        photons=chunk_photons,
        seed=config["seed"],
        backend=config["backend"],
        options=simulate_options,
    threads: res("simulate", "threads")
    resources:
        mem_mb=res("simulate", "mem_mb"),
        runtime=res("simulate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib simulate --scene {wildcards.scene} --g={wildcards.g}"
        " --albedo={wildcards.albedo} --photons {params.photons} --seed {params.seed}"
        " --chunk {wildcards.chunk} --backend {params.backend} --threads {threads}"
        " {params.options} -o {output} > {log} 2>&1"


rule merge:
    output:
        f"{OUT}/{{scene}}/g{{g}}_a{{albedo}}/sim.h5",
    input:
        chunk_files,
    log:
        f"{OUT}/logs/merge/{{scene}}/g{{g}}_a{{albedo}}.log",
    benchmark:
        f"{OUT}/benchmarks/merge/{{scene}}/g{{g}}_a{{albedo}}.tsv"
    threads: res("merge", "threads")
    resources:
        mem_mb=res("merge", "mem_mb"),
        runtime=res("merge", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib merge {input} -o {output} > {log} 2>&1"


rule inspect:
    output:
        f"{OUT}/{{scene}}/g{{g}}_a{{albedo}}/sim.inspect.txt",
    input:
        f"{OUT}/{{scene}}/g{{g}}_a{{albedo}}/sim.h5",
    log:
        f"{OUT}/logs/inspect/{{scene}}/g{{g}}_a{{albedo}}.log",
    benchmark:
        f"{OUT}/benchmarks/inspect/{{scene}}/g{{g}}_a{{albedo}}.tsv"
    threads: res("inspect", "threads")
    resources:
        mem_mb=res("inspect", "mem_mb"),
        runtime=res("inspect", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib inspect {input} > {output} 2> {log}"
