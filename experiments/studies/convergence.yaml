# The convergence study (issue 5): what accuracy each discretisation buys and what it costs.
#   snakemake -j2 --configfile experiments/studies/convergence.yaml
# Results under results/convergence/: summary.csv (error against h with the observed order, and
# against wall time, per case and quantity), runs.csv, figures/convergence/<case>/, and per case
# cases/<case>/summary.csv and sweep.nc. docs/workflow.md "Convergence study" has the costs.
name: convergence
description: error against h and against wall time; bar, Griffith beam, drop-weight at 2.64 m/s
threads: 1
cases:
  # The nu = 0 bar on a rigid wall (experiments/scenes/bar_impact.yaml): the 1D solution gives the
  # plateau rho c v A = 79.2 kN, the contact 2 L / c = 79.2 us and c = sqrt(E / rho) = 5048 m/s.
  # h from 10 mm (2 spacings across the 20 mm bar) to 4 mm (5 across). Seconds per run.
  bar:
    scene: experiments/scenes/bar_impact.yaml
    set: {output.snapshots: 0, output.fields: []}
    sweep:
      bodies.bar.mesh.h: [0.01, 0.008, 0.0066667, 0.005, 0.004]   # m
    convergence:
      quantities: [bar_force_plateau, bar_contact_duration, bar_wave_speed, bar_wave_speed_between_gauges]
      reference: analytic
  # LME locality gamma (beta = gamma / h^2) at h = 5 mm: error and cost of the shape functions' width.
  bar_gamma:
    scene: experiments/scenes/bar_impact.yaml
    set: {bodies.bar.mesh.h: 0.005, output.snapshots: 0, output.fields: []}
    sweep:
      lme.gamma: [1.0, 1.4, 1.8, 2.4, 3.2]
    convergence:
      quantities: [bar_force_plateau, bar_contact_duration, bar_wave_speed, bar_wave_speed_between_gauges]
      reference: analytic
  # The time step as a fraction of the critical one at h = 5 mm.
  bar_cfl:
    scene: experiments/scenes/bar_impact.yaml
    set: {bodies.bar.mesh.h: 0.005, output.snapshots: 0, output.fields: []}
    sweep:
      cfl: [0.1, 0.2, 0.3, 0.4, 0.5]
    convergence:
      quantities: [bar_force_plateau, bar_contact_duration, bar_wave_speed, bar_wave_speed_between_gauges]
      reference: analytic
  # The slowly loaded notched beam against LEFM (experiments/scenes/griffith_3pb.yaml, P_c = 3.17 kN).
  # end_time 5 ms: at 8 mm the peak came at 3.96 ms of the scene's 4 ms (README). Uniform h.
  # ~55 min on one thread for the four levels (docs/workflow.md).
  griffith:
    scene: experiments/scenes/griffith_3pb.yaml
    set: {end_time: 5.0e-3}
    sweep:
      bodies.beam.mesh.h: [0.0125, 0.01, 0.008, 0.0067]   # m
    convergence:
      quantities: [griffith_critical_load]
      reference: analytic
  # The drop-weight scene at 2.64 m/s: no analytic answer, so the reference is the Richardson
  # extrapolation from the three finest levels (the finest run where they do not converge
  # monotonically; summary.csv's reference_kind says which). h near the notch plane is refined,
  # h_far stays at the paper's 16 mm. The scene's fracture band reaches z = 90 mm, the end of the
  # crack-speed window (above it the unresolved tup contact zone, docs/fracture.md).
  drop_weight:
    scene: experiments/scenes/drop_weight_hsc.yaml
    set:
      rigid.hammer.velocity: [0.0, 0.0, -2.64]
      bodies.beam.mesh.h_far: 0.016
      output.snapshots: 0
      output.fields: []
    sweep:
      bodies.beam.mesh.h: [0.012, 0.009, 0.0067, 0.005]   # m
    convergence:
      quantities: [peak_reaction_force, peak_reaction_force_time, crack_initiation_time,
                   mean_crack_speed_50_90mm, fracture_energy_dissipated]
      reference: richardson
