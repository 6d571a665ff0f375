unit: mfp            # or mm, cm, m: lengths of the scene; coefficients are per unit
camera: {type: orthographic, position: [0, 0, 5], look_at: [0, 0, 0], up: [0, 1, 0], width: 1.0, resolution: [8, 8], spp: 4096, seed: 1}
media:
  m: {sigma_s: 0.9, sigma_a: 0.1, g: 0.0}          # scalars or [r, g, b]; or {preset: "Regular Milk", scale: 1.0}
shapes:
  - {type: halfspace, point: [0, 0, 0], normal: [0, 0, 1], interior: m, boundary: {ior: 1.0}}
lights:
  - {type: environment, radiance: 1.0}
integrator: {type: path}                           # path | light | auto
