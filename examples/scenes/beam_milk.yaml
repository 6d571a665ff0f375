# The master's report, Fig. 4.11 (a): a half-space of regular milk (Narasimhan et al. 2006)
# lit by a beam at 45 degrees; the image is 8 mean free paths across (green channel:
# sigma_t = 20.387 /mm, 1 mfp = 0.04905 mm). The boundary has milk's refractive index, so the
# light tracer joins each scattering vertex to the camera through its refraction point.
unit: mm
camera: {type: orthographic, position: [0, 0, 1], look_at: [0, 0, 0], up: [0, 1, 0],
         width: 0.3924, resolution: [96, 96], spp: 64, seed: 1}
media:
  milk: {preset: "Regular Milk"}
shapes:
  - {type: halfspace, point: [0, 0, 0], normal: [0, 0, 1], interior: milk, boundary: {ior: medium}}
lights:
  - {type: beam, origin: [-1, 0, 1], direction: [1, 0, -1], power: 1.0}
integrator: {type: auto}
