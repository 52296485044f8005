# Snakemake profile for a Slurm cluster (needs the optional dependency otmfrac[slurm], i.e.
# snakemake-executor-plugin-slurm). Usage, from the repository root on the login node:
#   snakemake --profile profiles/slurm [--configfile experiments/studies/NAME.yaml]
# Account and partition are site-specific: give them on the command line,
#   --default-resources slurm_account=ACCOUNT slurm_partition=PARTITION
# (this replaces the defaults below, so repeat mem_mb/runtime there if you change them), or edit
# the commented lines. See docs/workflow.md.
executor: slurm
jobs: 50                  # jobs queued at once
latency-wait: 60          # s, shared file systems show new files late
retries: 1                # a second attempt gets twice the memory and time (resources scale with attempt)
rerun-incomplete: true
printshellcmds: true
keep-going: true          # one unstable run (exit 3) should not stop the other runs
default-resources:
  mem_mb: 2000            # rules without their own estimate; simulate sizes itself from estimate_sizes
  runtime: 60             # minutes
  # slurm_account: "my_account"
  # slurm_partition: "compute"
