# A beam at normal incidence on an index-matched half-space (z < 0) of a grey
# Henyey-Greenstein medium, albedo 0.99, g 0.8 (milk-like, lengths in mean free paths),
# seen obliquely (45 degrees) from outside. The model integrator's field is the pencil beam
# of the infinite medium: it ignores the boundary (docs/render.md measures the cost);
# `integrator: {type: light}` gives the light tracer's ground truth.
unit: mfp
camera: {type: perspective, position: [0, -8, 8], look_at: [0, 0, -1], up: [0, 0, 1],
         fov: 50, resolution: [64, 64], spp: 64, seed: 1}
media:
  milk: {sigma_s: 0.99, sigma_a: 0.01, g: 0.8}
shapes:
  - {type: halfspace, point: [0, 0, 0], normal: [0, 0, 1], interior: milk, boundary: {ior: 1.0}}
lights:
  - {type: beam, origin: [0, 0, 5], direction: [0, 0, -1], power: 1.0}
integrator: {type: model, field: diffusion, gather: ray, samples: 1, nodes: 24}
