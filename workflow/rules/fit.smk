# Lobe models (spherical Gaussian, double exponential) fitted per (rho, z) bin of every pencil
# point, with their figures.


rule fit:
    output:
        fits=f"{OUT}/pencil/g{{g}}_a{{albedo}}/fits.h5",
        figures=report(
            directory(f"{OUT}/pencil/g{{g}}_a{{albedo}}/fit_figures"),
            patterns=["{figure}.png"],
            caption="../report/fit.rst",
            category="Lobe fits",
            subcategory="g = {g}",
            labels={"g": "{g}", "albedo": "{albedo}", "figure": "{figure}"},
        ),
    input:
        f"{OUT}/pencil/g{{g}}_a{{albedo}}/sim.h5",
    log:
        f"{OUT}/logs/fit/pencil/g{{g}}_a{{albedo}}.log",
    benchmark:
        f"{OUT}/benchmarks/fit/pencil/g{{g}}_a{{albedo}}.tsv"
    params:
        args=fit_args,
    threads: res("fit", "threads")
    resources:
        mem_mb=res("fit", "mem_mb"),
        runtime=res("fit", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib fit {input} -o {output.fits} --figures {output.figures}"
        " --jobs {threads} {params.args} > {log} 2>&1"
