# Griffith check of eigen-erosion: a single-edge-notched beam (S/W = 4, a/W = 0.5) pushed slowly by a
# rigid cylinder at a prescribed velocity, on fixed rollers; no gravity. Linear-elastic fracture
# mechanics (ASTM E399 three-point-bend shape factor f(0.5) = 2.663; K_Ic = sqrt(E' G_c), plane
# strain E' = E / (1 - nu^2)) predicts the critical load
#   P_c = K_Ic B W^1.5 / (S f(a/W)) = 3.17 kN  for B = 0.05 m, W = 0.1 m, S = 0.4 m.
# experiments/validation/griffith.py runs it at three resolutions and reports P_peak / P_c.
# The loading (0.05 m/s, about 2.6 ms to P_c, ~2.6 periods of the beam's first bending mode) is slow
# enough that inertia changes the load by a few per cent.
name: griffith-3pb
description: "Quasi-static three-point bending of a notched HSC beam: eigen-erosion against LEFM"
end_time: 4.0e-3
cfl: 0.3
gravity: false
materials:
  hsc:
    density: 2368.0
    youngs_modulus: 31.0e9
    poisson_ratio: 0.2
    fracture:
      model: eigenerosion
      energy: 141.0
      region: {min: [-0.03, -0.03, -0.01], max: [0.03, 0.03, 0.11]}
bodies:
  beam:
    material: hsc
    geometry: {type: notched_beam, length: 0.44, depth: 0.10, width: 0.05, notch_depth: 0.05, notch_width: 0.002}
    mesh: {h: 0.0125}
rigid:
  hammer:
    shape: {type: cylinder, center: [0.0, 0.0, 0.125], axis: [0, 1, 0], radius: 0.025, length: 0.07}
    velocity: [0.0, 0.0, -0.05]
  support_left:
    shape: {type: cylinder, center: [-0.2, 0.0, -0.01], axis: [0, 1, 0], radius: 0.01, length: 0.07}
  support_right:
    shape: {type: cylinder, center: [0.2, 0.0, -0.01], axis: [0, 1, 0], radius: 0.01, length: 0.07}
output:
  interval: 1.0e-5
