# Reduced sweep for CI (`.ci/run`): a few points, few photons, every rule exercised, in a few
# minutes including the report. Used with `snakemake --configfile config/ci.yaml`; the keys
# below replace those of config/config.yaml (lists are replaced, not extended).

# Kept apart from the default sweep's results, so the two never overwrite each other.
outdir: results/ci

pencil:
  enabled: true
  g: [0.0, 0.9]
  albedo: [0.5, 0.9]
  photons: 20_000
  # Two chunks per point, so that the merge rule is exercised.
  chunks: 2
  # Coarser spatial grid than the default (8 x 20 instead of 15 x 40 bins), so the fits are fast.
  set: {grid.n_rho: 8, grid.n_z: 20}

point:
  enabled: true
  g: [0.0, 0.9]
  albedo: [0.5, 0.9]
  photons: 20_000
  chunks: 2

fit:
  enabled: true
  args: ["--mcmc", "none"]
  # emcee at one point, on one bin and one variant, so that the MCMC path is exercised.
  mcmc_points:
    - {g: 0.9, albedo: 0.5}
  mcmc_args: ["--mcmc", "list", "--mcmc-bin", "2,7", "--mcmc-variants", "fixed"]

# The studies, reduced: the convergence table at one small photon count, implicit weighting
# only, two repeats (too few to resolve a ranking, enough for a spread), a law over half a
# decade (20 timed runs);
# the extreme grid's corners. Both backends, so the OpenCL path runs in CI too.
convergence:
  photons: 10_000
  repeats: 2
  weightings: [implicit]
  law:
    photons: [3_000, 10_000]
    repeats: 2

# Bins of the coarser CI grid above.
lobe_errors:
  photons: [20_000, 80_000]
  bins: ["0,5", "4,12"]

extremes:
  g: [-0.999, 0.999]
  albedo: [0.0, 0.9999, 1.0]
  photons: [20_000, 300, 1_000]

resources:
  convergence: {threads: 1, mem_mb: 2000, runtime: 10}

# The renderer's scenes and error-against-time study, tiny: a second or two each.
render:
  # Fixed samples per pixel (about a second each here), not `time`: the same images come out
  # of every run, so the SLURM run's can be compared with the local run's bit for bit.
  scenes:
    beam_milk: {enabled: true, time: null, spp: 2, exposure: 0}
    beam_orange: {enabled: true, time: null, spp: 32, exposure: 8}
    sphere_milk: {enabled: true, time: null, spp: 4, exposure: 0}
    sphere_orange: {enabled: true, time: null, spp: 64, exposure: 0}
    cube_apple: {enabled: true, time: null, spp: 4, exposure: 0}
    cube_orange: {enabled: true, time: null, spp: 16, exposure: 0}
    rich: {enabled: true, time: null, spp: 2, exposure: 0}
  convergence:
    reference_time: 6
    times: [0.5, 1, 2]

# The lobe model's rules on a tiny sweep (2 x 2 media, one test medium, coarse grids): every
# model rule runs; too few media for the held-out lines (they need an interior g or albedo).
model:
  enabled: true
  g: [0.0, 0.9]
  albedo: [0.5, 0.99]
  photons: 20_000
  chunks: 1
  grid: {rho_max: 3.0, z_min: -1.0, z_max: 5.0, n_rho: 6, n_z: 12}
  set: {grid.n_theta: 12, grid.n_phi: 12}
  test_points:
    - {g: 0.6, albedo: 0.8}
  # the renders against the light tracer, seconds only (the fog's g 0.8, albedo 0.95 lies in
  # the tiny model's range)
  render:
    gt_time: 4
    lt_times: [1, 2]
