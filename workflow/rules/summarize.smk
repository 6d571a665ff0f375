# Sweep-wide summary: where each lobe model wins as a function of g and albedo, and the
# validation tables of every point gathered into one.


rule summarize:
    output:
        report(
            directory(f"{OUT}/summary"),
            patterns=["{figure}.png"],
            caption="../report/summary.rst",
            category="Summary across the sweep",
            labels={"g": "all", "albedo": "all", "figure": "{figure}"},
        ),
    input:
        unpack(summary_inputs),
    log:
        f"{OUT}/logs/summarize/summary.log",
    benchmark:
        f"{OUT}/benchmarks/summarize/summary.tsv"
    params:
        args=extra_args("summarize"),
    threads: res("summarize", "threads")
    resources:
        mem_mb=res("summarize", "mem_mb"),
        runtime=res("summarize", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib summarize --fits {input.fits} --validation {input.validation}"
        " --out-dir {output} {params.args} > {log} 2>&1"
