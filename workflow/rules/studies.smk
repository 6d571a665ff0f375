# Issue 7 studies: error against run time (convergence), lobe-parameter uncertainty against
# photons, and the extreme-case suite. Every rule is one `scatterlib` call; the configuration
# is in the `convergence:` and `extremes:` sections of the config file; helpers in common.smk.


rule convergence_simulate:
    output:
        f"{OUT}/convergence/{{scene}}/{{backend}}_{{estimator}}_{{weighting}}_n{{photons}}.h5",
    log:
        f"{OUT}/logs/convergence/{{scene}}/{{backend}}_{{estimator}}_{{weighting}}_n{{photons}}.log",
    benchmark:
        f"{OUT}/benchmarks/convergence/{{scene}}/{{backend}}_{{estimator}}_{{weighting}}_n{{photons}}.tsv"
    params:
        g=lambda wc: fmt(CV[wc.scene]["g"]),
        albedo=lambda wc: fmt(CV[wc.scene]["albedo"]),
        seed=config["seed"],
        # the pencil's radiance is not what this study measures: two direction bins suffice
        grid=lambda wc: "--set grid.n_theta=2 --set grid.n_phi=2" if wc.scene == "pencil" else "",
    threads: res("convergence", "threads")
    resources:
        mem_mb=res("convergence", "mem_mb"),
        runtime=res("convergence", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib simulate --scene {wildcards.scene} --g={params.g} --albedo={params.albedo}"
        " --photons {wildcards.photons} --seed {params.seed} --backend {wildcards.backend}"
        " --estimator {wildcards.estimator} --weighting {wildcards.weighting}"
        " --threads {threads} {params.grid} -o {output} > {log} 2>&1"


rule convergence_study:
    output:
        table=f"{OUT}/convergence/study/figure_of_merit.csv",
        runs=f"{OUT}/convergence/study/convergence_runs.csv",
        figure=report(
            f"{OUT}/convergence/study/convergence.png",
            caption="../report/convergence.rst",
            category="Convergence and extreme cases",
            labels={"study": "error against trace time"},
        ),
    input:
        convergence_runs(),
    log:
        f"{OUT}/logs/convergence/study.log",
    benchmark:
        f"{OUT}/benchmarks/convergence/study.tsv"
    threads: 1
    resources:
        mem_mb=res("summarize", "mem_mb"),
        runtime=res("summarize", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib study convergence {input} --out-dir $(dirname {output.table}) > {log} 2>&1"


rule lobe_error_simulate:
    output:
        f"{OUT}/convergence/lobes/sim_n{{photons}}.h5",
    log:
        f"{OUT}/logs/convergence/lobes/sim_n{{photons}}.log",
    benchmark:
        f"{OUT}/benchmarks/convergence/lobes/sim_n{{photons}}.tsv"
    params:
        g=fmt(CV["lobes"]["g"]),
        albedo=fmt(CV["lobes"]["albedo"]),
        seed=config["seed"],
        backend=config["backend"],
        options=simulate_options(SimpleNamespace(scene="pencil")),
    threads: res("simulate", "threads")
    resources:
        mem_mb=res("simulate", "mem_mb"),
        runtime=res("simulate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib simulate --scene pencil --g={params.g} --albedo={params.albedo}"
        " --photons {wildcards.photons} --seed {params.seed} --backend {params.backend}"
        " --threads {threads} {params.options} -o {output} > {log} 2>&1"


rule lobe_error_fit:
    output:
        f"{OUT}/convergence/lobes/fits_n{{photons}}.h5",
    input:
        f"{OUT}/convergence/lobes/sim_n{{photons}}.h5",
    log:
        f"{OUT}/logs/convergence/lobes/fit_n{{photons}}.log",
    benchmark:
        f"{OUT}/benchmarks/convergence/lobes/fit_n{{photons}}.tsv"
    params:
        bins=" ".join(f"--mcmc-bin {b}" for b in CV["lobes"]["bins"]),
    threads: res("fit", "threads")
    resources:
        mem_mb=res("fit", "mem_mb"),
        runtime=res("fit", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib fit {input} -o {output} --variants fixed --mcmc list {params.bins}"
        " --mcmc-variants fixed --jobs {threads} > {log} 2>&1"


rule lobe_error_study:
    output:
        table=f"{OUT}/convergence/lobe_errors/lobe_errors.csv",
        figure=report(
            f"{OUT}/convergence/lobe_errors/lobe_errors.png",
            caption="../report/lobe_errors.rst",
            category="Convergence and extreme cases",
            labels={"study": "lobe-parameter uncertainty against photons"},
        ),
    input:
        lobe_error_fits(),
    log:
        f"{OUT}/logs/convergence/lobe_errors.log",
    benchmark:
        f"{OUT}/benchmarks/convergence/lobe_errors.tsv"
    params:
        bins=" ".join(f"--bin {b}" for b in CV["lobes"]["bins"]),
    threads: 1
    resources:
        mem_mb=res("summarize", "mem_mb"),
        runtime=res("summarize", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib study lobe-errors {input} {params.bins} --out-dir $(dirname {output.table})"
        " > {log} 2>&1"


rule extremes_simulate:
    output:
        f"{OUT}/extremes/{{scene}}/g{{g}}_a{{albedo}}_{{backend}}.h5",
    log:
        f"{OUT}/logs/extremes/{{scene}}/g{{g}}_a{{albedo}}_{{backend}}.log",
    benchmark:
        f"{OUT}/benchmarks/extremes/{{scene}}/g{{g}}_a{{albedo}}_{{backend}}.tsv"
    params:
        options=extreme_options,
        seed=config["seed"],
        timeout=EX["timeout_s"],
    threads: res("simulate", "threads")
    resources:
        mem_mb=res("simulate", "mem_mb"),
        runtime=res("simulate", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "timeout {params.timeout} scatterlib simulate --scene {wildcards.scene} --g={wildcards.g}"
        " --albedo={wildcards.albedo} --seed {params.seed} --backend {wildcards.backend}"
        " --threads {threads} {params.options} -o {output} > {log} 2>&1"


rule extremes_fit:
    output:
        f"{OUT}/extremes/pencil/g{{g}}_a{{albedo}}_{{backend}}.fits.h5",
    input:
        f"{OUT}/extremes/pencil/g{{g}}_a{{albedo}}_{{backend}}.h5",
    log:
        f"{OUT}/logs/extremes/pencil/g{{g}}_a{{albedo}}_{{backend}}.fit.log",
    benchmark:
        f"{OUT}/benchmarks/extremes/pencil/g{{g}}_a{{albedo}}_{{backend}}.fit.tsv"
    params:
        timeout=EX["timeout_s"],
    threads: res("fit", "threads")
    resources:
        mem_mb=res("fit", "mem_mb"),
        runtime=res("fit", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "timeout {params.timeout} scatterlib fit {input} -o {output} --mcmc none"
        " --jobs {threads} > {log} 2>&1"


rule extremes_study:
    output:
        table=f"{OUT}/extremes/study/extremes.csv",
        figure=report(
            f"{OUT}/extremes/study/extremes.png",
            caption="../report/extremes.rst",
            category="Convergence and extreme cases",
            labels={"study": "extreme cases"},
        ),
    input:
        sims=extreme_sims(),
        fits=extreme_fits(),
    log:
        f"{OUT}/logs/extremes/study.log",
    benchmark:
        f"{OUT}/benchmarks/extremes/study.tsv"
    threads: 1
    resources:
        mem_mb=res("summarize", "mem_mb"),
        runtime=res("summarize", "runtime"),
    conda:
        "../envs/scatterlib.yaml"
    shell:
        "scatterlib study extremes {input.sims} --fits {input.fits}"
        " --out-dir $(dirname {output.table})"
        " > {log} 2>&1"
