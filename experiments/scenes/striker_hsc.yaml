# The stiff case of issue 5: a deformable steel striker (E = 200 GPa) drops on the notched HSC beam of
# drop_weight_hsc.yaml instead of the rigid hammer, so that the time step is set by the steel
# (P-wave speed 5.86 km/s against the concrete's 3.81 km/s) and the contact is between deformable
# bodies of very different stiffness (6.5x) and density (3.3x). Coarse (h = 15 mm) and short: a
# stability case (experiments/validation/stability.py), not a reproduction of the experiment.
# The striker is a 60 x 90 x 300 mm steel block (12.7 kg) at the hammer's 2.64 m/s, touching the
# beam's top face at t = 0 (node-to-surface contact, docs/contact.md).
# Since the beam's mesh has nodes on the roller lines (docs/mesh.md "Contact lines") its smallest point
# (at the notch tip, point_h 9.4 mm) sets the step at this 15 mm striker: 7.37e-7 s against the steel's
# 7.68e-7 s; a 10 mm striker gives the steel's 5.1e-7 s (tests/test_deformable_contact.py).
name: striker-hsc
description: "Deformable steel striker on the notched HSC beam (contact between deformable bodies), coarse"
end_time: 3.0e-4
cfl: 0.3
gravity: true
materials:
  hsc:
    density: 2368.0
    youngs_modulus: 31.0e9
    poisson_ratio: 0.2
    fracture:
      model: eigenerosion
      energy: 141.0
      epsilon: null
      region: {min: [-0.03, -0.06, -0.01], max: [0.03, 0.06, 0.08]}
  steel:
    density: 7850.0
    youngs_modulus: 200.0e9
    poisson_ratio: 0.3
bodies:
  beam:
    material: hsc
    geometry: {type: notched_beam, length: 0.42, depth: 0.10, width: 0.10, notch_depth: 0.05, notch_width: 0.002}
    mesh: {h: 0.015, h_far: 0.02, refine_halfwidth: 0.03}
  striker:
    material: steel
    geometry: {type: box, min: [-0.03, -0.045, 0.1], max: [0.03, 0.045, 0.4]}
    mesh: {h: 0.015}
    velocity: [0.0, 0.0, -2.64]
rigid:
  support_left:
    shape: {type: cylinder, center: [-0.15, 0.0, -0.01], axis: [0, 1, 0], radius: 0.01, length: 0.12}
  support_right:
    shape: {type: cylinder, center: [0.15, 0.0, -0.01], axis: [0, 1, 0], radius: 0.01, length: 0.12}
gauges:
  - {name: g60, position: [0.010, -0.05, 0.060], direction: [1, 0, 0]}
  - {name: g70, position: [0.010, -0.05, 0.070], direction: [1, 0, 0]}
  - {name: g80, position: [0.010, -0.05, 0.080], direction: [1, 0, 0]}
  - {name: g90, position: [0.010, -0.05, 0.090], direction: [1, 0, 0]}
output:
  interval: 2.0e-6
  snapshots: 4
  fields: [displacement, failed]
