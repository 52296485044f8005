"""Contact gaps and mesh counts of the drop-weight scene at the resolutions in use (docs/mesh.md).

    python experiments/benchmarks/contact_gaps.py            # the gaps table in docs/mesh.md
    python experiments/benchmarks/contact_gaps.py --paper    # also the 2 mm meshes (full and half)
    python experiments/benchmarks/contact_gaps.py --no-lines # the meshes without contact lines (before)

For each resolution the runner's own model is built (runner.build_model: the mesh the run would use,
from the cache when present) and its recorded contact gaps (`contact_gap_NAME`, the nodes' smallest
clearance from each touching rigid cylinder) are printed with the node and point counts and the
mesh quality (gmsh minSICN and gamma) and the smallest point_h (which bounds the time step).
"""
from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import otmfrac
from otmfrac import runner

SCENE = Path(__file__).resolve().parents[2] / "experiments" / "scenes" / "drop_weight_hsc.yaml"
PAPER = ["bodies.beam.mesh.h=0.002", "bodies.beam.mesh.h_far=0.016", "bodies.beam.mesh.refine_halfwidth=0.003"]

# (label, --set overrides): the scene's default, the default study's three (h_far 15 mm), the paper's.
CASES = [("scene default h 10 / h_far 12", []),
         ("study h 15 / h_far 15", ["bodies.beam.mesh.h=0.015", "bodies.beam.mesh.h_far=0.015"]),
         ("study h 12 / h_far 15", ["bodies.beam.mesh.h=0.012", "bodies.beam.mesh.h_far=0.015"]),
         ("study h 10 / h_far 15", ["bodies.beam.mesh.h=0.010", "bodies.beam.mesh.h_far=0.015"]),
         ("study h 10 / h_far 15, half", ["bodies.beam.mesh.h=0.010", "bodies.beam.mesh.h_far=0.015",
                                          "symmetry=[y]"])]
PAPER_CASES = [("paper h 2 / h_far 16", PAPER), ("paper h 2 / h_far 16, half", PAPER + ["symmetry=[y]"])]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--paper", action="store_true", help="also the paper's 2 mm meshes (about 10 s each to mesh)")
    parser.add_argument("--no-lines", action="store_true", help="mesh without the contact lines (the old recipe)")
    args = parser.parse_args()
    if args.no_lines:
        runner.contact_lines = lambda *_: []
    cases = CASES + (PAPER_CASES if args.paper else [])
    print("| mesh | nodes | points | SICN min | SICN median | gamma min | min point_h mm | "
          "gap support_left mm | gap support_right mm | gap hammer mm |")
    print("|" + " --- |" * 10)
    for label, overrides in cases:
        scene = otmfrac.load_scene(SCENE, overrides)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the large gaps are what is measured here
            model = runner.build_model(scene)
        info = model.info
        gaps = [f"{1e3 * info[f'contact_gap_{n}']:.3g}" for n in ("support_left", "support_right", "hammer")]
        print(f"| {label} | {info['n_nodes']:,} | {info['n_points']:,} | {info['quality_min']:.2f} | "
              f"{info['quality_median']:.2f} | {info['gamma_min']:.2f} | {1e3 * model.disc.point_h.min():.3g} | "
              + " | ".join(gaps) + " |")


if __name__ == "__main__":
    main()
