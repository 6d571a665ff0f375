# The master's report, Fig. 4.12 (a) a deformed cube of apple (Jensen et al. 2001: reduced coefficients, g = 0),
# lit by an emitting sphere, over a diffuse floor. Lengths in mm.
unit: mm
camera: {type: perspective, position: [0, -110, 55], look_at: [0, 0, 9], up: [0, 0, 1], fov: 28,
         resolution: [128, 96], spp: 64, seed: 1}
media:
  apple: {preset: "Apple"}
shapes:
  - {type: mesh, file: meshes/deformed_cube.ply, scale: 20, translate: [0, 0, 10.5], interior: apple, boundary: {ior: medium}}
  - {type: rectangle, center: [0, 0, 0], normal: [0, 0, 1], size: [400, 400], bsdf: {diffuse: 0.8}}
lights:
  - {type: sphere, center: [25, -15, 70], radius: 20, radiance: 8.0}
integrator: {type: auto}
