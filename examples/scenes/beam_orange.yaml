# The master's report, Fig. 4.11 (b): a half-space of orange juice powder (Narasimhan et al.
# 2006) lit by a beam at 45 degrees, 8 mean free paths across. This medium is thin: in the
# green channel sigma_t = 5.57 /m (1 mfp = 0.1795 m), albedo (0.57, 0.38, 0.22), g ~ 0.92.
unit: m
camera: {type: orthographic, position: [0, 0, 3], look_at: [0, 0, 0], up: [0, 1, 0],
         width: 1.436, resolution: [96, 96], spp: 64, seed: 1}
media:
  orange: {preset: "Orange Juice Powder"}
shapes:
  - {type: halfspace, point: [0, 0, 0], normal: [0, 0, 1], interior: orange, boundary: {ior: medium}}
lights:
  - {type: beam, origin: [-3, 0, 3], direction: [1, 0, -1], power: 1.0}
integrator: {type: auto}
