# Mitsuba comparison (docs/render.md, "Comparison with Mitsuba 3"): a rotated box of the
# chromatic preset Skin1 (Jensen et al. 2001: reduced coefficients, g = 0, ior 1.3) on a
# diffuse floor under a constant environment (Mitsuba: volpathmis, spectral MIS), lengths in mm.
unit: mm
camera: {type: perspective, position: [0, -40, 25], look_at: [0, 0, 4], up: [0, 0, 1], fov: 30,
         resolution: [32, 24], spp: 256, seed: 1}
media:
  skin: {preset: "Skin1"}
shapes:
  - {type: box, center: [0, 0, 5.001], size: [12, 12, 10], rotation: [0, 0, 30], interior: skin,
     boundary: {ior: medium}}
  - {type: rectangle, center: [0, 0, 0], normal: [0, 0, 1], size: [80, 80], bsdf: {diffuse: 0.5}}
lights:
  - {type: environment, radiance: 1.0}
integrator: {type: path}
