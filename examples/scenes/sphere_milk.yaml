# The master's report, Fig. 4.12 (c) a sphere of regular milk, 2 cm across (about 400 mean free paths),
# lit by an emitting sphere, over a diffuse floor. Lengths in mm.
unit: mm
camera: {type: perspective, position: [0, -110, 55], look_at: [0, 0, 9], up: [0, 0, 1], fov: 28,
         resolution: [128, 96], spp: 64, seed: 1}
media:
  milk: {preset: "Regular Milk"}
shapes:
  - {type: sphere, center: [0, 0, 10.001], radius: 10, interior: milk, boundary: {ior: medium}}
  - {type: rectangle, center: [0, 0, 0], normal: [0, 0, 1], size: [400, 400], bsdf: {diffuse: 0.8}}
lights:
  - {type: sphere, center: [25, -15, 70], radius: 20, radiance: 8.0}
integrator: {type: auto}
