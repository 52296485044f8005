# A small unloaded box in free flight: no rigid bodies, no gravity. Momentum and kinetic energy must be
# conserved exactly and the box must translate rigidly at its initial velocity (a smoke test of the
# update and of the energy bookkeeping).
name: box-free-flight
description: "5 cm steel cube translating at (1, 0.5, -2) m/s, nothing to hit"
end_time: 5.0e-5
materials:
  steel:
    density: 7850.0
    youngs_modulus: 200.0e9
    poisson_ratio: 0.3
bodies:
  cube:
    material: steel
    geometry: {type: box, min: [0.0, 0.0, 0.0], max: [0.05, 0.05, 0.05]}
    mesh: {h: 0.01}
    velocity: [1.0, 0.5, -2.0]
output:
  snapshots: 5
  fields: [position, velocity]
