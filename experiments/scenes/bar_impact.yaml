# A steel-like bar with nu = 0 hits a fixed rigid plane end-on (the classical rod-impact problem).
# With nu = 0 the bar is in uniaxial strain = uniaxial stress, so the 1D solution holds exactly:
# c = sqrt(E / rho) = 5048 m/s, contact lasts 2 L / c = 79.2 us with a constant force
# rho c v A = 7850 * 5048 * 5 * 4e-4 = 79.3 kN, and the bar leaves at 5 m/s (elastic rebound).
# end_time ~ 2.5 L / c leaves time to see the bar fly off after the rebound.
name: bar-impact
description: "nu = 0 steel bar, 0.2 m x 0.02 m x 0.02 m along z, 5 m/s onto a fixed rigid plane at z = 0"
end_time: 1.0e-4
cfl: 0.3
gravity: false
materials:
  steel:
    density: 7850.0          # kg/m^3
    youngs_modulus: 200.0e9  # Pa
    poisson_ratio: 0.0       # uniaxial: the 1D bar theory is exact
bodies:
  bar:
    material: steel
    geometry: {type: box, min: [-0.01, -0.01, 0.0], max: [0.01, 0.01, 0.2]}   # starts touching z = 0
    mesh: {h: 0.005}
    velocity: [0.0, 0.0, -5.0]
rigid:
  wall:
    shape: {type: plane, point: [0.0, 0.0, 0.0], normal: [0.0, 0.0, 1.0]}   # solid below z = 0, fixed
gauges:
  - {name: mid, position: [0.01, 0.0, 0.1], direction: [0.0, 0.0, 1.0]}    # side face at mid-length
  # A quarter from each end: the front's time of flight between them is the bulk wave speed, without
  # the contact's launch of the front (analysis/convergence.py bar_wave_speed_between_gauges).
  - {name: near, position: [0.01, 0.0, 0.05], direction: [0.0, 0.0, 1.0]}
  - {name: far, position: [0.01, 0.0, 0.15], direction: [0.0, 0.0, 1.0]}
output:
  interval: 5.0e-7
  snapshots: 10
  fields: [displacement, velocity]
