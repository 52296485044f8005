# The drop-weight test of the seed paper (Navas, Li & Yu; experiments of Zhang, Ruiz, Yu & Tarifa,
# UCLM): a 120.6 kg hammer at 2.64 m/s (dropped from 360 mm) breaks a notched high-strength-concrete
# beam, 100 x 100 x 420 mm, span 300 mm, notch depth ratio 0.5, in three-point bending.
# Material (paper, Table 1): rho 2368 kg/m^3, E 31 GPa, G_F 141 N/m; nu 0.2 is our assumption (not
# published). Not published either, so parameters with documented defaults (README "Drop-weight scene"):
#   notch width 2 mm; tup: a rigid cylinder of radius 25 mm across the width; rollers: rigid cylinders
#   of radius 10 mm; the gauge heights 60, 70, 80, 90 mm on the front face, 10 mm from the notch plane.
# Resolution: a coarse default that runs in minutes on 2 cores. The paper's own (2 mm at the
# mid-section, 16,467 nodes / 81,129 points) is
#   --set bodies.beam.mesh.h=0.002 --set bodies.beam.mesh.h_far=0.016 --set bodies.beam.mesh.refine_halfwidth=0.003
# Symmetric half model (option, off by default): the scene is its own mirror image about the
# mid-width plane y = 0, so `symmetry: [y]` (or --set symmetry=[y]) models y <= 0 only, with the
# hammer at half its mass, and reports the full beam (docs/scene-reference.md "Symmetry"). About
# half the cost per step (docs/performance.md "Symmetric half model"); the mesh differs from the
# full one as two full meshes of slightly different h do (tests/test_symmetry.py).
# symmetry: [y]
name: drop-weight-hsc
description: "Drop-weight three-point bending of a notched HSC beam (Navas, Li & Yu), OTM + eigen-erosion"
end_time: 8.0e-4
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
      epsilon: null            # epsilon_over_h * h
      # Fracture is evaluated in a band of +-15 mm (1.5 h) about the notch plane, up to one nodal
      # spacing below the loaded face. The top h under the rigid tup is its contact zone, which a coarse
      # discretisation does not resolve: allowed to erode there (max z 0.11), the points under the tup
      # fail within 50 us of impact and the damage cascades 30 mm down before the notch crack starts
      # (measured at h = 10 mm, docs/fracture.md). Points above 90 mm still fail when the crack cuts
      # them off. At the paper's 2 mm, raise max z to 0.098.
      region: {min: [-0.015, -0.06, -0.01], max: [0.015, 0.06, 0.09]}
bodies:
  beam:
    material: hsc
    geometry: {type: notched_beam, length: 0.42, depth: 0.10, width: 0.10, notch_depth: 0.05, notch_width: 0.002}
    mesh: {h: 0.010, h_far: 0.012, refine_halfwidth: 0.02}
rigid:
  hammer:
    shape: {type: cylinder, center: [0.0, 0.0, 0.125], axis: [0, 1, 0], radius: 0.025, length: 0.12}
    mass: 120.6
    velocity: [0.0, 0.0, -2.64]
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
  snapshots: 9
  fields: [displacement, failed]
