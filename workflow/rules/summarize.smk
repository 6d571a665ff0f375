# Sweep-wide summary: where each lobe model wins as a function of g and albedo, the
# validation tables of every point gathered into one, and the pencil validations' tables of the
# fluence by scattering order (order_shares.csv, single_dominance.csv) gathered into figures of
# each order's share against g and albedo.


rule summarize:
    output:
        report(
            directory(PATHS.result("summary")),
            patterns=["{figure}.png"],
            caption="../report/summary.rst",
            category="Summary across the sweep",
            labels={"g": "all", "albedo": "all", "figure": "{figure}"},
        ),
    input:
        unpack(summary_inputs),
    log:
        PATHS.log("summarize"),
    benchmark:
        PATHS.benchmark("summarize")
    params:
        args=extra_args(SUMMARIZE),
    threads: res("summarize", "threads")
    resources:
        mem_mb=res("summarize", "mem_mb"),
        runtime=res("summarize", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib summarize --fits {input.fits:q} --validation {input.validation:q}"
        " --out-dir {output:q} {params.args} > {log:q} 2>&1"
