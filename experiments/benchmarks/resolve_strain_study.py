"""Kept shape functions: accuracy against cost (docs/lme.md "Kept shape functions").

    python experiments/benchmarks/resolve_strain_study.py SCENE --tol 0,1e-4,1e-3 \\
        [--perturb 0,1e-4,-1e-4] [--set KEY=VALUE ...] [--threads 1] [--csv OUT.csv] [--keep DIR]
        [--reference DIR]

setting_study.py with --key lme.resolve_strain: --tol are the values, and 0 (shape functions solved
at every step, the reference scheme bit for bit) must be among them; it is the reference.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import setting_study  # noqa: E402


def main() -> None:
    argv = sys.argv[1:]
    if "--tol" in argv:
        i = argv.index("--tol")
        tol = setting_study.floats(argv[i + 1])
        if 0.0 not in tol:
            sys.exit("--tol must hold 0 (the reference: shape functions solved at every step)")
        argv[i:i + 2] = ["--values", ",".join(repr(v) for v in sorted(tol))]
    else:
        argv += ["--values", "0,1e-4,1e-3"]
    setting_study.main(argv, default_key="lme.resolve_strain", reference_name="tol 0")


if __name__ == "__main__":
    sys.exit(main())
