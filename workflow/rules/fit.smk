# Lobe models (spherical Gaussian, double exponential) fitted per (rho, z) bin of every pencil
# point, with their figures.


rule fit:
    output:
        fits=PATHS.result("fits"),
        figures=report(
            directory(PATHS.result("fit_figures")),
            patterns=["{figure}.png"],
            caption="../report/fit.rst",
            category="Lobe fits",
            subcategory="g = {g}",
            labels={"g": "{g}", "albedo": "{albedo}", "figure": "{figure}"},
        ),
    input:
        expand(rules.merge.output[0], scene="pencil", allow_missing=True),
    log:
        PATHS.log("fit"),
    benchmark:
        PATHS.benchmark("fit")
    params:
        args=fit_args,
        light=FIT_LIGHT,
    threads: res("fit", "threads")
    resources:
        mem_mb=res("fit", "mem_mb"),
        runtime=res("fit", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib fit {input:q} -o {output.fits:q} --figures {output.figures:q}"
        " --jobs {threads} {params.light} {params.args} > {log:q} 2>&1"


# The same fit of all scattered light (`--light total`, the once-scattered ridge included), for
# the summary's side-by-side comparison; only with fit.light = multiple and fit.compare_total.
rule fit_total:
    output:
        fits=PATHS.result("fits_total"),
    input:
        expand(rules.merge.output[0], scene="pencil", allow_missing=True),
    log:
        PATHS.log("fit_total"),
    benchmark:
        PATHS.benchmark("fit_total")
    params:
        args=fit_total_args,
    threads: res("fit", "threads")
    resources:
        mem_mb=res("fit", "mem_mb"),
        runtime=res("fit", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib fit {input:q} -o {output.fits:q} --jobs {threads} --light total"
        " {params.args} > {log:q} 2>&1"
