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
  set: {}

# Isotropic point source: fluence phi(r) and radial irradiance, for the validation figures.
point:
  enabled: true
  # The validation figures' anisotropies.
  g: [0.0, 0.5, 0.9]
  # The validation figures' albedos (the seed report's Figure 4.2).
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
  # Extra arguments of every `scatterlib fit` call (see `scatterlib fit --help`). emcee on the
  # default bins takes ~8 CPU minutes per point, so the default sweep fits by least squares
  # only (with Jacobian uncertainties) everywhere except at `mcmc_points`.
  args: ["--mcmc", "none"]
  # Points (g, albedo) fitted with `mcmc_args` instead of `args`: the seed report's case.
  mcmc_points:
    - {g: 0.9, albedo: 0.5}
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

# Threads, memory (MB) and wall-time limit (minutes) of each rule's jobs. Locally, threads
# share the cores given to snakemake; on SLURM they become --cpus-per-task, --mem and --time.
resources:
  simulate: {threads: 1, mem_mb: 2000, runtime: 60}
  merge: {threads: 1, mem_mb: 2000, runtime: 10}
  inspect: {threads: 1, mem_mb: 1000, runtime: 5}
  fit: {threads: 2, mem_mb: 4000, runtime: 60}
  validate: {threads: 1, mem_mb: 2000, runtime: 20}
  summarize: {threads: 1, mem_mb: 2000, runtime: 10}
