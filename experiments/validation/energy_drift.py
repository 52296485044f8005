"""The drop-weight beam's energy balance with and without the re-lumping's loss (remap_energy).

    python experiments/validation/energy_drift.py [--end 2e-3] [--samples 40] [--threads 1] [--set KEY=VALUE ...]

Runs experiments/scenes/drop_weight_hsc.yaml (overrides as for `otmfrac run`; docs/stability.md used
h = h_far = 15 mm) and prints, at each sample, the balance's change without the term, the term, the
balance with it (all in % of the largest energy so far), the failed points and the main energies.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import otmfrac
from otmfrac import _core, runner, variables

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "drop_weight_hsc.yaml"


def total(e: dict, with_remap: bool) -> float:
    """The balance from sim.energies(), whose keys are the ENERGY_TERMS names."""
    return sum(sign * e[k] for k, sign in variables.ENERGY_TERMS.items() if with_remap or k != "remap_energy")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--end", type=float, default=2e-3, help="simulated time (s)")
    ap.add_argument("--samples", type=int, default=40)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    if not (args.end > 0 and args.samples >= 1 and args.threads >= 1):
        ap.error(f"--end {args.end}, --samples {args.samples}, --threads {args.threads}: expected positive values")
    _core.set_num_threads(args.threads)
    sim = runner.build_model(otmfrac.load_scene(SCENE, args.overrides)).sim
    sim.initialise()
    e = sim.energies()
    start = (total(e, False), total(e, True))
    largest = 0.0
    print("t (ms) | without (%) | remap_energy (%) | with (%) | failed | beam KE (J) | strain (J) | hammer KE (J) | dt (s)")
    for k in range(1, args.samples + 1):
        sim.advance(args.end * k / args.samples)
        e = sim.energies()
        largest = max(largest, max(abs(v) for v in e.values()))
        pct = 100.0 / largest
        print(f"{1e3 * sim.time:.3f} | {pct * (total(e, False) - start[0]):+.3f} | {pct * e['remap_energy']:.3f} | "
              f"{pct * (total(e, True) - start[1]):+.3f} | {int(np.count_nonzero(sim.point_failed))} | "
              f"{e['kinetic_energy']:.2f} | {e['strain_energy']:.2f} | {e['rigid_kinetic_energy']:.1f} | {sim.dt:.3g}", flush=True)


if __name__ == "__main__":
    main()
