# The default study: the UCLM drop-weight test on a notched HSC beam at the three drop-weight
# impact speeds of Zhang et al. (Int. J. Impact Eng. 37:359, 2010), at three coarse
# discretisations, to 1 ms (past the break at every speed), so that the whole study fits in about
# 15 minutes on 2 cores.
# `snakemake -j2` at the repository root runs it; results go to results/default/.
name: default
description: drop-weight HSC beam, 3 coarse discretisations x 3 impact speeds, to 1 ms
scene: experiments/scenes/drop_weight_hsc.yaml
set:
  # Far from the notch as coarse as the coarsest swept h, so that the three spacings differ only
  # near the notch. (Before the beam mesh had nodes on the rollers' lines, 20 mm also let the
  # 10 mm rollers slip between the bottom nodes; docs/mesh.md "Contact lines".)
  bodies.beam.mesh.h_far: 0.015
  # Impact, crack initiation at the notch, the run up the ligament and the break (about 0.3 ms
  # at 2.64 m/s at these resolutions, later at the lower speeds), and the halves flying apart.
  end_time: 1.0e-3
sweep:
  bodies.beam.mesh.h: [0.015, 0.012, 0.010]   # m, nodal spacing near the notch plane
  impact_speed: [0.881, 1.76, 2.64]    # m/s
derived:
  impact_speed: {key: rigid.hammer.velocity, template: [0, 0, "-{value}"], units: m/s}
threads: 1
banthia: true
