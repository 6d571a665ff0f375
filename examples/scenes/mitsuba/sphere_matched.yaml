# Mitsuba comparison (docs/render.md, "Comparison with Mitsuba 3"): a sphere of a grey
# Henyey-Greenstein medium (sigma_t 2.2 per unit, albedo 0.91, g 0.3) with
# an index-matched boundary (Mitsuba: the null BSDF),
# resting on a diffuse floor under a sphere light, perspective camera.
unit: mfp
camera: {type: perspective, position: [0, -6, 3], look_at: [0, 0, 0.8], up: [0, 0, 1], fov: 40,
         resolution: [32, 24], spp: 256, seed: 1}
media:
  m: {sigma_s: 2.0, sigma_a: 0.2, g: 0.3}
shapes:
  - {type: sphere, center: [0, 0, 1.001], radius: 1.0, interior: m, boundary: {ior: 1.0}}
  - {type: rectangle, center: [0, 0, 0], normal: [0, 0, 1], size: [12, 12], bsdf: {diffuse: [0.7, 0.6, 0.5]}}
lights:
  - {type: sphere, center: [2.0, -1.5, 4.0], radius: 1.0, radiance: 4.0}
integrator: {type: path}
