"""`otmfrac ARGS` with another build of the extension module, for full-run A/B comparisons of kernel builds.

    python experiments/benchmarks/run_with_core.py PATH/_core...so run experiments/scenes/drop_weight_hsc.yaml ...

The build is loaded as otmfrac._core before the package imports its own (paper_scene_bench.load_core),
and the command refuses to run if any other module answers to that name. Putting a copy of the package
first on PYTHONPATH does not do this when otmfrac is installed in editable mode: the editable
install's import hook finds the installed package (and its module) first, so both sides of such a
comparison ran the same build (session 26 found its first full-run pairs so). A benchmark tool: it
asserts nothing about the results.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paper_scene_bench  # noqa: E402  (beside this file)


def main() -> int:
    if len(sys.argv) < 3 or not Path(sys.argv[1]).is_file():
        sys.exit(f"usage: {Path(sys.argv[0]).name} PATH/_core...so OTMFRAC-ARGS...; "
                 f"got {sys.argv[1:2]!r}: expected an existing extension module first")
    paper_scene_bench.load_core(sys.argv[1])
    import otmfrac

    if Path(otmfrac._core.__file__).resolve() != Path(sys.argv[1]).resolve():
        sys.exit(f"otmfrac._core is {otmfrac._core.__file__}, not {sys.argv[1]}: refusing to time the wrong build")
    from otmfrac.cli import main as otmfrac_main

    return otmfrac_main(sys.argv[2:])


if __name__ == "__main__":
    sys.exit(main())
