# A smoke-test study: the bar impact scene at 2 spacings x 2 speeds, each run a few seconds.
#   snakemake -j2 --configfile experiments/studies/tiny.yaml
name: tiny
description: bar impact, 2 spacings x 2 speeds (seconds per run)
scene: experiments/scenes/bar_impact.yaml
set: {}
sweep:
  bodies.bar.mesh.h: [0.01, 0.0066667]  # m: 2 and 3 cells across the 20 mm bar (coarse, fast)
  impact_speed: [2.5, 5.0]             # m/s
derived:
  impact_speed: {key: bodies.bar.velocity, template: [0, 0, "-{value}"], units: m/s}
threads: 1
# The bar has no hammer and no supports: no Banthia analysis.
banthia: false
