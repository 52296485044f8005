"""Node and material-point counts of the notched-beam mesh for candidate mesh parameters.

    python experiments/benchmarks/mesh_counts.py            # the table in docs/mesh.md
    python experiments/benchmarks/mesh_counts.py --search   # the grid searched at h = 2 mm
    python experiments/benchmarks/mesh_counts.py --fresh    # re-mesh instead of using the cache

The beam is the paper's specimen (L 0.42, D 0.10, B 0.10 m, notch depth 0.05 m) with a 2 mm
notch. The target is the paper's discretisation: 16,467 nodes and 81,129 material points with
2 mm nodal spacing near the mid-section. Mesh times are those of the original generation (they
are stored with the cached mesh), on one gmsh thread.
"""
from __future__ import annotations

import argparse
import tempfile
from types import SimpleNamespace

from otmfrac.discretise.notched_beam import mesh_notched_beam

PAPER_NODES = 16467
PAPER_POINTS = 81129
GEOMETRY = SimpleNamespace(length=0.42, depth=0.10, width=0.10, notch_depth=0.05, notch_width=0.002)

# The parameters recommended in docs/mesh.md.
PAPER_MESH = SimpleNamespace(h=0.002, h_far=0.016, refine_halfwidth=0.003)
COARSE_MESH = SimpleNamespace(h=0.008, h_far=0.020, refine_halfwidth=0.020)

COLUMNS = ("h mm", "h_far mm", "refine mm", "nodes", "points", "points/node",
           "SICN min", "SICN median", "min point_h mm", "mesh s")


def row(mesh, cache_dir) -> tuple:
    d = mesh_notched_beam(GEOMETRY, mesh, cache_dir=cache_dir)
    i = d.info
    return (f"{1e3 * mesh.h:g}", f"{1e3 * mesh.h_far:g}", f"{1e3 * mesh.refine_halfwidth:g}",
            f"{i['n_nodes']:,}", f"{i['n_points']:,}", f"{i['n_points'] / i['n_nodes']:.2f}",
            f"{i['quality_min']:.2f}", f"{i['quality_median']:.2f}", f"{1e3 * d.point_h.min():.2f}", f"{i['mesh_seconds']:.1f}")


def print_table(rows) -> None:
    print("| " + " | ".join(COLUMNS) + " |")
    print("|" + "|".join(" --- " for _ in COLUMNS) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--search", action="store_true", help="print the h = 2 mm search grid")
    parser.add_argument("--fresh", action="store_true", help="re-mesh in a temporary cache")
    parser.add_argument("--cache-dir", default=None, help="mesh cache (default: $OTMFRAC_CACHE or ~/.cache)")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        cache_dir = tmp if args.fresh else args.cache_dir
        if args.search:
            meshes = [SimpleNamespace(h=0.002, h_far=h_far, refine_halfwidth=r)
                      for r in (0.0, 0.002, 0.004, 0.006, 0.010)
                      for h_far in (0.012, 0.016, 0.020)]
        else:
            ratio = PAPER_MESH.h_far / PAPER_MESH.h
            # Same grading (h_far / h) and the same refined zone in metres at every h.
            meshes = [SimpleNamespace(h=h, h_far=ratio * h, refine_halfwidth=PAPER_MESH.refine_halfwidth)
                      for h in (0.002, 0.004, 0.006, 0.008)]
            meshes.append(COARSE_MESH)
        print(f"paper: {PAPER_NODES:,} nodes, {PAPER_POINTS:,} points, "
              f"{PAPER_POINTS / PAPER_NODES:.2f} points/node")
        print_table([row(m, cache_dir) for m in meshes])


if __name__ == "__main__":
    main()
