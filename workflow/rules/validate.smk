# Validation against transport theory: point-scene fluence r^2 phi(r) of every albedo at one g
# against diffusion, Grosjean, d'Eon and the exact solution; pencil-scene irradiance and
# fluence against diffusion; tables of relative errors and chi^2/dof.


rule validate_point:
    output:
        report(
            directory(PATHS.result("point_validation")),
            patterns=["{figure}.png"],
            caption="../report/validate_point.rst",
            category="Validation (point source)",
            subcategory="g = {g}",
            labels={"g": "{g}", "albedo": "all", "figure": "{figure}"},
        ),
    input:
        point_files_for_g,
    log:
        PATHS.log("validate_point"),
    benchmark:
        PATHS.benchmark("validate_point")
    params:
        args=extra_args(VALIDATE),
    threads: res("validate", "threads")
    resources:
        mem_mb=res("validate", "mem_mb"),
        runtime=res("validate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib validate {input:q} --out-dir {output:q} {params.args} > {log:q} 2>&1"


rule validate_pencil:
    output:
        report(
            directory(PATHS.result("pencil_validation")),
            patterns=["{figure}.png"],
            caption="../report/validate_pencil.rst",
            category="Validation (pencil beam)",
            subcategory="g = {g}",
            labels={"g": "{g}", "albedo": "{albedo}", "figure": "{figure}"},
        ),
    input:
        expand(rules.merge.output[0], scene="pencil", allow_missing=True),
    log:
        PATHS.log("validate_pencil"),
    benchmark:
        PATHS.benchmark("validate_pencil")
    params:
        args=extra_args(VALIDATE),
    threads: res("validate", "threads")
    resources:
        mem_mb=res("validate", "mem_mb"),
        runtime=res("validate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib validate {input:q} --out-dir {output:q} {params.args} > {log:q} 2>&1"
