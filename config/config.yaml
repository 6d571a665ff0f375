# Default sweep of the scatterlib workflow (`snakemake` runs it). Every key is checked against
# workflow/schemas/config.schema.yaml before any job starts; config/README.md explains each one.

# Root directory of everything the workflow writes: results/{scene}/g{g}_a{albedo}/...,
# results/point/validation/g{g}/, results/summary/, results/logs/, results/benchmarks/.
outdir: results

# Tracer backend for `scatterlib simulate`: numba (CPU threads) or opencl.
backend: numba

# Base random seed. Chunk k of every point is traced with (seed, chunk=k): chunks are
# independent random streams, and the same config reproduces the same files bit for bit.
seed: 1

# Pencil beam (collimated, along +z, from the origin): radiance lobes, fluence, irradiance.
pencil:
  # Run this scene (its simulations, fits and pencil validation figures).
  enabled: true
  # Henyey-Greenstein anisotropy values, each in (-1, 1); one point per (g, albedo) pair.
  g: [0.0, 0.3, 0.6, 0.9]
  # Single-scattering albedos, each in [0, 1].
  albedo: [0.3, 0.5, 0.9, 0.99]
  # Photons per (g, albedo) point, summed over its chunks (underscores are allowed).
  # The cost grows with albedo: with implicit capture a photon makes ~10 collisions at
  # albedo 0.3 and ~500 at 0.99, so the albedo-0.99 points dominate the tracing time.
  photons: 2_000_000
  # Independent chunk jobs per point, merged afterwards (more chunks spread a point over more
  # cores or cluster nodes; the merged result does not depend on it beyond its random stream).
  chunks: 2
  # Optional scene/config YAML for `scatterlib simulate --config` (grid, bins, ...); null = defaults.
  scene_config: null
  # Extra `scatterlib simulate --set key=value` overrides, e.g. {grid.n_rho: 30}; {} = none.
  # order_split 4: the fluence of the light scattered 1, 2, 3 and >= 4 times (fluence_order),
  # for the validation's order-share figures (4 spatial rows, a few KB).
  set: {order_split: 4}

# Isotropic point source: fluence phi(r) and radial irradiance, for the validation figures.
point:
  enabled: true
  # The validation figures' anisotropies.
  g: [0.0, 0.5, 0.9]
  # The validation figures' albedos (those of Figure 4.2 of the master's report).
  albedo: [0.1, 0.5, 0.9, 0.99]
  photons: 1_000_000
  chunks: 2
  scene_config: null
  set: {}

# Options of every `scatterlib simulate` call.
simulate:
  # Fluence estimator: collision or track-length.
  estimator: collision
  # Absorption: implicit (capture with Russian roulette) or analog.
  weighting: implicit
  # Batches per chunk behind the standard errors; null = the tracer's default.
  batches: null
  # Cut-off radius in mfp where conservative media stop; null = the tracer's default.
  cutoff_radius: null

# `scatterlib fit` of every pencil point (lobe models, fits.h5 and figures).
fit:
  enabled: true
  # The light fitted (`scatterlib fit --light`), by the sweep, the lobe-error study and the
  # extremes: multiple = scattered twice or more (the once-scattered ridge at phi = 0, one phi
  # bin wide, left out; needs the pencil scene's order tallies, on by default), total = all
  # scattered light.
  light: multiple
  # With light multiple: also fit every point to all scattered light (fits_total.h5, no
  # figures), so that the summary's "where each model wins" maps show both lights side by side.
  # Doubles the least-squares fitting time (fit_total runs no emcee).
  compare_total: true
  # Extra arguments of every `scatterlib fit` call (see `scatterlib fit --help`). [] = emcee on
  # the default bins (a coarse sub-grid + the figure bins) at every point, ~1.5 CPU minutes at
  # g 0.9, albedo 0.5 (benchmarks/bench_fit.py --sweep-point); ["--mcmc", "none"] fits by least
  # squares only (Jacobian uncertainties), except at `mcmc_points`.
  args: []
  # Points (g, albedo) fitted with `mcmc_args` instead of `args` (e.g. emcee at the master's
  # report's case g 0.9, albedo 0.5 only, with args ["--mcmc", "none"]); [] = none.
  mcmc_points: []
  # Arguments at `mcmc_points`; [] = scatterlib fit's default emcee (coarse sub-grid + figure bins).
  mcmc_args: []

# `scatterlib validate` (point figures per g, pencil figures per point, tables).
validate:
  enabled: true
  args: []

# `scatterlib summarize` (tables and figures across the whole sweep).
summarize:
  enabled: true
  args: []

# Error against run time, for the point scene (against the exact fluence of transport
# theory) and the pencil scene (against the exact absorption moments). Every timed run holds
# all cores, so no other job runs beside it, and is repeated with independent random streams
# (repeat r = chunk r of the seed); figures show medians with their min-max range. Runs in
# results/convergence/{scene}/, figure and tables in results/convergence/study/.
convergence:
  enabled: true
  # The two reference problems (g, albedo); the point scene needs g with a converged exact
  # solution (|g| <= 0.95).
  point: {g: 0.0, albedo: 0.9}
  pencil: {g: 0.9, albedo: 0.9}
  # The figure-of-merit table: every backend x estimator x weighting at `photons`, `repeats`
  # times. A ranking is called resolved where the two FOM ranges are disjoint: with 4 repeats
  # each, two equally fast methods give disjoint ranges with probability 2/C(8,4) = 0.029.
  backends: [numba, opencl]
  estimators: [collision, track-length]
  weightings: [implicit, analog]
  photons: 1_000_000
  repeats: 4
  # The law (error against time as the photons grow): these methods at every photon count,
  # 2.5 decades; the longest runs trace ~460 M collisions, ~10 s on two idle cores (numba's
  # point scene runs at ~20 M collisions per CPU second, docs/opencl.md).
  law:
    methods:
      - {backend: numba, estimator: collision, weighting: implicit}
    photons: [31_600, 100_000, 316_000, 1_000_000, 3_160_000, 10_000_000]
    repeats: 3

# Lobe-parameter uncertainty against photons: one pencil point traced at several photon counts
# (with the `simulate:` options and the grid of `pencil:`, so the bins are the sweep's), fitted
# by least squares everywhere and by emcee in the listed bins "rho_index,z_index". Runs and fits
# in results/lobe_errors/, figure and table in results/lobe_errors/study/.
lobe_errors:
  enabled: true
  g: 0.9
  albedo: 0.5
  photons: [100_000, 400_000, 1_600_000]
  bins: ["0,15", "10,30"]

# Extreme-case suite: both scenes at each (g, albedo), each backend; lobe fits of the pencil
# runs of the first backend. Runs in results/extremes/{scene}/, table and figure in
# results/extremes/study/.
extremes:
  enabled: true
  g: [-0.999, -0.99, 0.99, 0.999]
  albedo: [0.0, 0.001, 0.999, 0.9999, 1.0]
  # Photons per albedo, in the order of `albedo` (implicit capture costs about
  # ln(0.01)/ln(albedo) collisions per photon: 46,000 at 0.9999).
  photons: [200_000, 2_000_000, 3_000, 600, 2_000]
  backends: [numba, opencl]
  # At albedo 1 nothing is absorbed: photons end at this cut-off sphere (mfp); its bias is
  # estimated by diffusion theory and reported. Other albedos use a cut-off of 1e7 mfp, so
  # nothing escapes and the exact moments apply.
  cutoff_radius_albedo1: 30.0
  # Fit the lobes of the pencil runs (no MCMC): every bin must end fitted or flagged.
  fit: true
  # Every simulation and fit is killed after this many seconds (a hang fails the run).
  timeout_s: 600
  # Coarse grids: the suite checks stability, not resolution.
  grid:
    pencil: {n_rho: 6, n_z: 8, n_theta: 12, n_phi: 8}
    point: {n_r: 20}

# The lobe model of the whole medium (`scatterlib model`, docs/lobe-model.md): a pencil sweep of
# its own over g x albedo on one grid in transport mean free paths (lengths x sigma_t' =
# 1 - albedo g), both lobe models fitted to the multiply scattered light (free axis, least
# squares), the model built from the fits (results/model/lobe_model.h5) and checked by leaving
# sweep points out and at test points outside the sweep (results/model/check/). Not part of the
# default sweep: `snakemake --configfile config/model.yaml` runs it alone (25 min on 2 cores
# for the sweep, the build and check; the renders against the light tracer another ~11 min).
model:
  enabled: false
  g: [0.0, 0.3, 0.5, 0.7, 0.8, 0.9, 0.95]
  albedo: [0.3, 0.5, 0.7, 0.9, 0.95, 0.99, 0.999]
  # Photons per point, summed over its chunks (each chunk one job: spread over a cluster).
  photons: 1_000_000
  chunks: 2
  # Tally grid in transport mean free paths (each simulation gets it divided by sigma_t');
  # the angular bins are the pencil defaults (36 x 36).
  grid: {rho_max: 6.0, z_min: -2.0, z_max: 10.0, n_rho: 12, n_z: 24}
  # Escape radius in transport mean free paths (`--cutoff-radius` x 1/sigma_t').
  cutoff_radius: 30.0
  # Extra `scatterlib simulate --set key=value` overrides, verbatim (e.g. {grid.n_theta: 18});
  # the grid above is the model's and is given in transport mfp.
  set: {}
  # Arguments of the model sweep's `scatterlib fit` calls.
  fit_args: ["--models", "sg,de", "--variants", "free", "--mcmc", "none"]
  # Points traced and fitted like the sweep's but kept out of the model, to test it between
  # the sweep's points.
  test_points:
    - {g: 0.75, albedo: 0.97}
    - {g: 0.6, albedo: 0.8}
  # The model rendered against the light tracer (`scatterlib model render-compare`): beam
  # scenes in one medium (inside the model's range), the ground truth's render seconds and the
  # light tracer's shorter runs (its error law, for the time to equal error).
  render:
    enabled: true
    scenes: [examples/scenes/model_fog_beam.yaml, examples/scenes/model_halfspace_beam.yaml]
    gt_time: 240
    lt_times: [15, 60]

# Threads, memory (MB) and wall-time limit (minutes) of each rule's jobs. Locally, threads
# share the cores given to snakemake; on SLURM they become --cpus-per-task, --mem and --time.
# The sweep's steps first, then the studies' rules, each with an entry of its own.
resources:
  simulate: {threads: 1, mem_mb: 2000, runtime: 60}
  merge: {threads: 1, mem_mb: 2000, runtime: 10}
  inspect: {threads: 1, mem_mb: 1000, runtime: 5}
  fit: {threads: 2, mem_mb: 4000, runtime: 60}
  validate: {threads: 1, mem_mb: 2000, runtime: 20}
  summarize: {threads: 1, mem_mb: 2000, runtime: 10}
  # Timed runs of the convergence study: locally they hold every core given to snakemake
  # (threads here are ignored); on a cluster these threads and a node of their own.
  convergence: {threads: 2, mem_mb: 2000, runtime: 30}
  lobe_error_simulate: {threads: 1, mem_mb: 2000, runtime: 60}
  lobe_error_fit: {threads: 2, mem_mb: 4000, runtime: 60}
  extremes_simulate: {threads: 1, mem_mb: 2000, runtime: 60}
  extremes_fit: {threads: 2, mem_mb: 4000, runtime: 60}
  # The three `scatterlib study` summaries (convergence, lobe errors, extremes).
  study: {threads: 1, mem_mb: 2000, runtime: 10}
  # The lobe model: its sweep's simulations and fits, the build and the cross-validation.
  model_simulate: {threads: 1, mem_mb: 2000, runtime: 60}
  model_fit: {threads: 1, mem_mb: 2000, runtime: 30}
  model_build: {threads: 1, mem_mb: 4000, runtime: 30}

# The renderer (`scatterlib render`, docs/render.md): the master's report's scenes, each a file
# examples/scenes/NAME.yaml (or `file`), rendered into results/render/NAME/image.h5 and a PNG
# for the report; and its RMS pixel error against render time (results/render/convergence/).
# Render times exclude the one-time compilation of the kernels (about a minute of CPU on a
# fresh clone). The default budget keeps the renderer's share of the sweep to a few minutes.
render:
  enabled: true
  # Threads, memory (MB) and wall-time limit (minutes) of every render job. One thread: a
  # render job costs its `time` in CPU seconds and runs beside the sweep's other jobs.
  threads: 1
  mem_mb: 2000
  runtime: 20
  # Per scene: `enabled`; `time` (seconds of rendering, `scatterlib render --time`) or `spp`
  # (samples per pixel; used when `time` is null); `exposure` of the PNG in stops.
  scenes:
    beam_milk: {enabled: true, time: 10, spp: null, exposure: 0}
    beam_orange: {enabled: true, time: 6, spp: null, exposure: 8}
    sphere_milk: {enabled: true, time: 10, spp: null, exposure: 0}
    sphere_orange: {enabled: true, time: 6, spp: null, exposure: 0}
    cube_apple: {enabled: true, time: 6, spp: null, exposure: 0}
    cube_orange: {enabled: true, time: 6, spp: null, exposure: 0}
    rich: {enabled: true, time: 10, spp: null, exposure: 0}
  # Error against render time: time-limited renders of `scene` (seeds 1, 2, ...) against one
  # reference render of `reference_time` seconds (seed 0).
  convergence:
    enabled: true
    scene: examples/scenes/mitsuba/sphere_dielectric.yaml
    reference_time: 30
    times: [1, 2, 4, 8]
