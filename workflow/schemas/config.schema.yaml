$schema: "https://json-schema.org/draft/2020-12/schema"
title: scatterlib sweep configuration
description: >
  Configuration of the scatterlib Snakemake workflow (config/config.yaml, config/ci.yaml).
  Every key is documented in config/README.md. Unknown keys are errors, so a misspelt key
  stops the run before any job.
type: object
additionalProperties: false
required: [outdir, backend, seed, pencil, point, simulate, fit, validate, summarize, convergence,
  lobe_errors, extremes, resources]

$defs:
  problem:
    description: one (g, albedo) reference problem.
    type: object
    additionalProperties: false
    required: [g, albedo]
    properties:
      g: {type: number, exclusiveMinimum: -1, exclusiveMaximum: 1}
      albedo: {type: number, minimum: 0, maximum: 1}
  photon_list:
    description: photon counts, each a positive integer.
    type: array
    minItems: 1
    items: {type: integer, minimum: 1}
  g_list:
    description: Henyey-Greenstein anisotropy values, each strictly between -1 and 1.
    type: array
    minItems: 1
    uniqueItems: true
    items:
      type: number
      exclusiveMinimum: -1
      exclusiveMaximum: 1
  albedo_list:
    description: single-scattering albedo values, each in [0, 1].
    type: array
    minItems: 1
    uniqueItems: true
    items:
      type: number
      minimum: 0
      maximum: 1
  scene:
    type: object
    additionalProperties: false
    required: [enabled, g, albedo, photons, chunks]
    properties:
      enabled:
        description: run this scene at all.
        type: boolean
      g:
        $ref: "#/$defs/g_list"
      albedo:
        $ref: "#/$defs/albedo_list"
      photons:
        description: photons per (g, albedo) point, summed over all chunks.
        type: integer
        minimum: 1
      chunks:
        description: number of independent chunk jobs each point is split into.
        type: integer
        minimum: 1
        maximum: 10000
      scene_config:
        description: optional scene/config YAML passed as `scatterlib simulate --config`.
        type: [string, "null"]
        default: null
      set:
        description: extra `--set key=value` overrides for `scatterlib simulate`.
        type: object
        default: {}
        additionalProperties:
          type: [string, number, boolean]
  resource:
    type: object
    additionalProperties: false
    required: [threads, mem_mb, runtime]
    properties:
      threads:
        description: threads (cores) per job.
        type: integer
        minimum: 1
      mem_mb:
        description: memory per job in MB.
        type: integer
        minimum: 1
      runtime:
        description: wall-time limit per job in minutes.
        type: integer
        minimum: 1
  extra_args:
    description: extra command-line arguments appended verbatim to the command.
    type: array
    default: []
    items:
      type: string

properties:
  outdir:
    description: root directory of all results, logs and benchmarks.
    type: string
    minLength: 1
  backend:
    description: tracer backend.
    enum: [numba, opencl]
  seed:
    description: base random seed; chunk k of a point uses (seed, chunk=k).
    type: integer
    minimum: 0
  pencil:
    $ref: "#/$defs/scene"
  point:
    $ref: "#/$defs/scene"
  simulate:
    type: object
    additionalProperties: false
    required: [estimator, weighting]
    properties:
      estimator:
        enum: [collision, track-length]
      weighting:
        enum: [implicit, analog]
      batches:
        description: number of batch means per chunk (null = the tracer's default).
        type: [integer, "null"]
        minimum: 2
        default: null
      cutoff_radius:
        description: cut-off radius in mfp (null = the tracer's default).
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
  fit:
    type: object
    additionalProperties: false
    required: [enabled]
    properties:
      enabled:
        description: fit the lobe models to every pencil point.
        type: boolean
      light:
        description: >-
          the light the lobes are fitted to (`scatterlib fit --light`): multiple (scattered
          twice or more, the once-scattered ridge left out; needs the pencil order tallies) or
          total (all scattered light).
        enum: [multiple, total]
        default: multiple
      compare_total:
        description: >-
          with light multiple, also fit every point to all scattered light (fits_total.h5), so
          that the summary shows both model comparisons side by side.
        type: boolean
        default: true
      args:
        $ref: "#/$defs/extra_args"
      mcmc_points:
        description: pencil points fitted with `mcmc_args` instead of `args`.
        type: array
        default: []
        items:
          type: object
          additionalProperties: false
          required: [g, albedo]
          properties:
            g:
              type: number
              exclusiveMinimum: -1
              exclusiveMaximum: 1
            albedo:
              type: number
              minimum: 0
              maximum: 1
      mcmc_args:
        $ref: "#/$defs/extra_args"
  validate:
    type: object
    additionalProperties: false
    required: [enabled]
    properties:
      enabled:
        description: make the validation figures and tables.
        type: boolean
      args:
        $ref: "#/$defs/extra_args"
  summarize:
    type: object
    additionalProperties: false
    required: [enabled]
    properties:
      enabled:
        description: build the sweep-wide summary tables and figures.
        type: boolean
      args:
        $ref: "#/$defs/extra_args"
  convergence:
    description: error-against-time study.
    type: object
    additionalProperties: false
    required: [enabled, point, pencil, backends, estimators, weightings, photons, repeats, law]
    properties:
      enabled: {type: boolean}
      point: {$ref: "#/$defs/problem"}
      pencil: {$ref: "#/$defs/problem"}
      backends:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [numba, opencl]}
      estimators:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [collision, track-length]}
      weightings:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [implicit, analog]}
      photons:
        description: photons of every run of the figure-of-merit table.
        type: integer
        minimum: 1
      repeats:
        description: repeats of every run of the table (independent random streams); two or
          more, so that every FOM has a spread.
        type: integer
        minimum: 2
      law:
        description: methods traced at several photon counts (error against time).
        type: object
        additionalProperties: false
        required: [methods, photons, repeats]
        properties:
          methods:
            type: array
            uniqueItems: true
            items:
              type: object
              additionalProperties: false
              required: [backend, estimator, weighting]
              properties:
                backend: {enum: [numba, opencl]}
                estimator: {enum: [collision, track-length]}
                weighting: {enum: [implicit, analog]}
          photons:
            allOf:
              - {$ref: "#/$defs/photon_list"}
              - {minItems: 2, uniqueItems: true}
          repeats: {type: integer, minimum: 2}
  lobe_errors:
    description: lobe-parameter uncertainty against photons at one pencil point.
    type: object
    additionalProperties: false
    required: [enabled, g, albedo, photons, bins]
    properties:
      enabled: {type: boolean}
      g: {type: number, exclusiveMinimum: -1, exclusiveMaximum: 1}
      albedo: {type: number, minimum: 0, maximum: 1}
      photons: {$ref: "#/$defs/photon_list"}
      bins:
        description: bins as "rho_index,z_index" of the pencil grid.
        type: array
        minItems: 1
        items: {type: string, pattern: "^[0-9]+,[0-9]+$"}
  extremes:
    description: extreme-case suite (g near +-1, albedo 0 ... 1).
    type: object
    additionalProperties: false
    required: [enabled, g, albedo, photons, backends, cutoff_radius_albedo1, fit, timeout_s, grid]
    properties:
      enabled: {type: boolean}
      g: {$ref: "#/$defs/g_list"}
      albedo: {$ref: "#/$defs/albedo_list"}
      photons:
        description: photons per albedo, in the order of `albedo`.
        $ref: "#/$defs/photon_list"
      backends:
        type: array
        minItems: 1
        uniqueItems: true
        items: {enum: [numba, opencl]}
      cutoff_radius_albedo1: {type: number, exclusiveMinimum: 0}
      fit: {type: boolean}
      timeout_s: {type: integer, minimum: 1}
      grid:
        type: object
        additionalProperties: false
        required: [pencil, point]
        properties:
          pencil: {type: object, additionalProperties: {type: number}}
          point: {type: object, additionalProperties: {type: number}}
  render:
    description: >
      the renderer: the master's report's scenes (examples/scenes/NAME.yaml) and the
      renderer's error against render time.
    type: object
    additionalProperties: false
    required: [enabled, threads, mem_mb, runtime, scenes, convergence]
    properties:
      enabled: {type: boolean}
      threads: {type: integer, minimum: 1}
      mem_mb: {type: integer, minimum: 1}
      runtime:
        description: wall-time limit of each render job in minutes.
        type: number
        exclusiveMinimum: 0
      scenes:
        description: report scenes by name (a file examples/scenes/NAME.yaml unless `file`).
        type: object
        propertyNames: {pattern: "^[A-Za-z0-9_]+$"}
        additionalProperties:
          type: object
          additionalProperties: false
          required: [enabled]
          properties:
            enabled: {type: boolean}
            file:
              description: the scene file (default examples/scenes/NAME.yaml).
              type: string
            time:
              description: seconds of rendering (scatterlib render --time); wins over spp.
              type: [number, "null"]
              exclusiveMinimum: 0
            spp:
              description: samples per pixel when `time` is null (null = the scene's own).
              type: [integer, "null"]
              minimum: 2
            exposure:
              description: exposure of the PNG in stops.
              type: number
      convergence:
        type: object
        additionalProperties: false
        required: [enabled, scene, reference_time, times]
        properties:
          enabled: {type: boolean}
          scene:
            description: the scene file rendered for the study.
            type: string
          reference_time:
            description: seconds of the reference render.
            type: number
            exclusiveMinimum: 0
          times:
            description: seconds of each time-limited run.
            type: array
            minItems: 2
            uniqueItems: true
            items: {type: number, exclusiveMinimum: 0}
  model:
    description: the lobe model of the whole medium (config/README.md).
    type: object
    additionalProperties: false
    required: [enabled, g, albedo, photons, chunks, grid, cutoff_radius, fit_args]
    properties:
      enabled: {type: boolean}
      g:
        $ref: "#/$defs/g_list"
        minItems: 2
      albedo:
        $ref: "#/$defs/albedo_list"
        minItems: 2
      photons: {type: integer, minimum: 1}
      chunks: {type: integer, minimum: 1, maximum: 10000}
      grid:
        description: tally grid in transport mean free paths.
        type: object
        additionalProperties: false
        required: [rho_max, z_min, z_max, n_rho, n_z]
        properties:
          rho_max: {type: number, exclusiveMinimum: 0}
          z_min: {type: number, maximum: 0}
          z_max: {type: number, exclusiveMinimum: 0}
          n_rho: {type: integer, minimum: 2}
          n_z: {type: integer, minimum: 2}
      cutoff_radius:
        description: escape radius in transport mean free paths.
        type: number
        exclusiveMinimum: 0
      set:
        description: extra `--set key=value` overrides of the model sweep's simulations.
        type: object
        default: {}
        additionalProperties:
          type: [string, number, boolean]
      fit_args:
        $ref: "#/$defs/extra_args"
      test_points:
        type: array
        default: []
        items:
          $ref: "#/$defs/problem"
      render:
        type: object
        additionalProperties: false
        required: [enabled, scenes, gt_time, lt_times]
        properties:
          enabled: {type: boolean}
          scenes:
            type: array
            minItems: 1
            items: {type: string}
          gt_time: {type: number, exclusiveMinimum: 0}
          lt_times:
            type: array
            minItems: 2
            items: {type: number, exclusiveMinimum: 0}
  resources:
    description: threads, memory and wall time per rule (used locally and by SLURM).
    type: object
    additionalProperties: false
    required: [simulate, merge, inspect, fit, validate, summarize, convergence,
      lobe_error_simulate, lobe_error_fit, extremes_simulate, extremes_fit, study]
    properties:
      simulate:
        $ref: "#/$defs/resource"
      merge:
        $ref: "#/$defs/resource"
      inspect:
        $ref: "#/$defs/resource"
      fit:
        $ref: "#/$defs/resource"
      validate:
        $ref: "#/$defs/resource"
      summarize:
        $ref: "#/$defs/resource"
      convergence:
        description: the timed runs of the convergence study.
        $ref: "#/$defs/resource"
      lobe_error_simulate:
        $ref: "#/$defs/resource"
      lobe_error_fit:
        $ref: "#/$defs/resource"
      extremes_simulate:
        $ref: "#/$defs/resource"
      extremes_fit:
        $ref: "#/$defs/resource"
      study:
        description: the `scatterlib study` summaries of the three studies.
        $ref: "#/$defs/resource"
      model_simulate:
        $ref: "#/$defs/resource"
      model_fit:
        $ref: "#/$defs/resource"
      model_build:
        description: the lobe model's build and its cross-validation.
        $ref: "#/$defs/resource"
