# Mitsuba comparison (docs/render.md, "Comparison with Mitsuba 3"): a dielectric half-space
# (ior 1.33) of a Henyey-Greenstein medium (g 0.5, albedo 0.95) under a constant environment,
# seen obliquely (60 degrees from the normal) by an orthographic camera. Mitsuba gets a box
# 1000 scene sizes wide and deep in place of the half-space.
unit: mfp
camera: {type: orthographic, position: [0, -4.33, 2.5], look_at: [0, 0, 0], up: [0, 0, 1],
         width: 1.0, resolution: [8, 8], spp: 1024, seed: 1}
media:
  m: {sigma_s: 0.95, sigma_a: 0.05, g: 0.5}
shapes:
  - {type: halfspace, point: [0, 0, 0], normal: [0, 0, 1], interior: m, boundary: {ior: 1.33}}
lights:
  - {type: environment, radiance: 1.0}
integrator: {type: path}
