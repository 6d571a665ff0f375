# A richer scene in the spirit of the master's report's Fig. 4.13: milk, apple, marble and
# ketchup on a floor before a wall, lit by a sphere light and a rectangle light. Lengths in mm.
unit: mm
camera: {type: perspective, position: [0, -150, 60], look_at: [0, 0, 12], up: [0, 0, 1], fov: 40,
         resolution: [160, 100], spp: 64, seed: 1}
media:
  milk: {preset: "Regular Milk"}
  apple: {preset: "Apple"}
  marble: {preset: "Marble"}
  ketchup: {preset: "Ketchup"}
  skin: {preset: "Skin1"}
shapes:
  - {type: sphere, center: [-32, 5, 14.001], radius: 14, interior: milk, boundary: {ior: medium}}
  - {type: mesh, file: meshes/deformed_cube.ply, scale: 20, rotation: [0, 0, 25], translate: [2, 12, 10.5],
     interior: apple, boundary: {ior: medium}}
  - {type: box, center: [34, 0, 9.001], size: [22, 22, 18], rotation: [0, 0, -20], interior: marble,
     boundary: {ior: medium}}
  - {type: sphere, center: [10, -28, 6.001], radius: 6, interior: ketchup, boundary: {ior: medium}}
  - {type: sphere, center: [-8, -35, 5.001], radius: 5, interior: skin, boundary: {ior: medium}}
  - {type: rectangle, center: [0, 0, 0], normal: [0, 0, 1], size: [400, 400], bsdf: {diffuse: [0.7, 0.7, 0.65]}}
  - {type: rectangle, center: [0, 60, 100], normal: [0, -1, 0], size: [400, 200], up: [0, 0, 1],
     bsdf: {diffuse: [0.5, 0.55, 0.7]}}
lights:
  - {type: sphere, center: [40, -50, 90], radius: 18, radiance: 10.0}
  - {type: rectangle, center: [-70, -40, 80], normal: [0.6, 0.3, -0.74], size: [60, 60], radiance: 3.0}
integrator: {type: auto}
