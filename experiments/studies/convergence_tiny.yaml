# A few-second variant of convergence.yaml for the workflow's mechanics (tests/test_workflow.py
# runs it end to end): every case of the real study, at coarse levels and short end times.
# The Griffith and drop-weight runs stop long before their peaks, so their numbers mean nothing.
#   snakemake -j2 --configfile experiments/studies/convergence_tiny.yaml
name: convergence_tiny
description: convergence study mechanics at coarse levels and short end times (seconds)
threads: 1
cases:
  bar:
    scene: experiments/scenes/bar_impact.yaml
    set: {output.snapshots: 0, output.fields: []}
    sweep:
      bodies.bar.mesh.h: [0.01, 0.008, 0.0066667]
    convergence:
      quantities: [bar_force_plateau, bar_contact_duration, bar_wave_speed]
      reference: analytic
  bar_cfl:
    scene: experiments/scenes/bar_impact.yaml
    set: {bodies.bar.mesh.h: 0.01, output.snapshots: 0, output.fields: []}
    sweep:
      cfl: [0.2, 0.4]
    convergence:
      quantities: [bar_force_plateau, bar_contact_duration, bar_wave_speed]
      reference: analytic
  griffith:
    scene: experiments/scenes/griffith_3pb.yaml
    set: {end_time: 1.0e-4}
    sweep:
      bodies.beam.mesh.h: [0.025, 0.02]
    convergence:
      quantities: [griffith_critical_load]
      reference: analytic
  drop_weight:
    scene: experiments/scenes/drop_weight_hsc.yaml
    set:
      rigid.hammer.velocity: [0.0, 0.0, -2.64]
      bodies.beam.mesh.h_far: 0.02
      end_time: 5.0e-5
      output.snapshots: 0
      output.fields: []
    sweep:
      bodies.beam.mesh.h: [0.02, 0.015]
    convergence:
      quantities: [peak_reaction_force, peak_reaction_force_time, crack_initiation_time,
                   mean_crack_speed_50_90mm, fracture_energy_dissipated]
      reference: richardson
