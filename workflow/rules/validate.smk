# Validation against transport theory: point-scene fluence r^2 phi(r) of every albedo at one g
# against diffusion, Grosjean, d'Eon and the exact solution; pencil-scene irradiance and
# fluence against diffusion; tables of relative errors and chi^2/dof.


rule validate_point:
    output:
        report(
            directory(f"{OUT}/point/validation/g{{g}}"),
            patterns=["{figure}.png"],
            caption="../report/validate_point.rst",
            category="Validation (point source)",
            subcategory="g = {g}",
            labels={"g": "{g}", "albedo": "all", "figure": "{figure}"},
        ),
    input:
        point_files_for_g,
    log:
        f"{OUT}/logs/validate/point/g{{g}}.log",
    benchmark:
        f"{OUT}/benchmarks/validate/point/g{{g}}.tsv"
    params:
        args=extra_args("validate"),
    threads: res("validate", "threads")
    resources:
        mem_mb=res("validate", "mem_mb"),
        runtime=res("validate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib validate {input} --out-dir {output} {params.args} > {log} 2>&1"


rule validate_pencil:
    output:
        report(
            directory(f"{OUT}/pencil/g{{g}}_a{{albedo}}/validation"),
            patterns=["{figure}.png"],
            caption="../report/validate_pencil.rst",
            category="Validation (pencil beam)",
            subcategory="g = {g}",
            labels={"g": "{g}", "albedo": "{albedo}", "figure": "{figure}"},
        ),
    input:
        f"{OUT}/pencil/g{{g}}_a{{albedo}}/sim.h5",
    log:
        f"{OUT}/logs/validate/pencil/g{{g}}_a{{albedo}}.log",
    benchmark:
        f"{OUT}/benchmarks/validate/pencil/g{{g}}_a{{albedo}}.tsv"
    params:
        args=extra_args("validate"),
    threads: res("validate", "threads")
    resources:
        mem_mb=res("validate", "mem_mb"),
        runtime=res("validate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib validate {input} --out-dir {output} {params.args} > {log} 2>&1"
