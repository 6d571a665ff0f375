# A laser beam in fog (or diluted milk), seen from a camera inside the medium: a grey
# Henyey-Greenstein medium, albedo 0.95, g 0.8, lengths in mean free paths. The beam starts
# at the origin (a fibre tip) and points along +z; the "unbounded" medium is a sphere of
# 60 mfp radius with an index-matched boundary (light reaching it is lost: about e^-60/5.3
# of the diffuse light, diffusion length 5.3 mfp). The model integrator renders it from the
# diffusion field; `integrator: {type: light}` gives the light tracer's ground truth.
unit: mfp
# The camera is orthographic (its image plane, 10 mfp wide, lies in the fog 5 mfp from the
# beam's origin, looking back at it at 53 degrees from the beam): a perspective camera inside
# a medium gives the light tracer infinite variance (vertices next to the pinhole splat
# 1/d^2), so it could not give a ground truth.
camera: {type: orthographic, position: [4, 0, 6], look_at: [0, 0, 3], up: [0, 0, 1],
         width: 10, resolution: [64, 64], spp: 64, seed: 1}
media:
  fog: {sigma_s: 0.95, sigma_a: 0.05, g: 0.8}
shapes:
  - {type: sphere, center: [0, 0, 0], radius: 60, interior: fog, boundary: {ior: 1.0}}
lights:
  - {type: beam, origin: [0, 0, 0], direction: [0, 0, 1], power: 1.0}
integrator: {type: model, field: diffusion, gather: ray, samples: 1, nodes: 24}
