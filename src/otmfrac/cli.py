"""The `otmfrac` command: run, check, export-vtk.

Exit status: 0 done; 1 an unexpected failure; 2 invalid input (scene, arguments, result file);
3 the run went numerically unstable; 130 interrupted. A failed or interrupted run leaves no file at
the output path (io.write_result is atomic and is only reached when the run completed).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Sequence

import yaml

from . import __version__
from .errors import InstabilityError, ResultFileError, SceneError

EXIT_OK, EXIT_FAILURE, EXIT_INPUT, EXIT_UNSTABLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class _ArgumentError(Exception):
    def __init__(self, status: int, message: str = ""):
        super().__init__(message)
        self.status = status


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors by exception, so main() returns a status instead of exiting."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.print_usage(sys.stderr)
        raise _ArgumentError(EXIT_INPUT, f"{self.prog}: error: {message}")

    def exit(self, status: int = 0, message: str | None = None):
        if message:
            print(message, file=sys.stderr, end="")
        raise _ArgumentError(status)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a positive integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"got {value}; expected a positive integer")
    return value


def _parser() -> _Parser:
    parser = _Parser(prog="otmfrac", description="OTM simulation of dynamic fracture with eigen-erosion")
    parser.add_argument("--version", action="version", version=f"otmfrac {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = commands.add_parser("run", help="run a scene and write its netCDF result")
    run.add_argument("scene", help="scene file (YAML)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scene key (dotted path; VALUE is YAML); repeatable")
    run.add_argument("-o", "--output", help="result file (default: <scene name>.nc)")
    run.add_argument("--threads", type=_positive_int, default=None, help="OpenMP threads (default: all)")
    run.add_argument("--quiet", action="store_true", help="no progress output")

    check = commands.add_parser("check", help="validate a scene and print it resolved, with its sizes")
    check.add_argument("scene", help="scene file (YAML)")
    check.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scene key (dotted path; VALUE is YAML); repeatable")
    check.add_argument("--json", action="store_true", help="print JSON {scene, sizes} instead of YAML")

    export = commands.add_parser("export-vtk", help="write ParaView files (.vtu per snapshot, .pvd index)")
    export.add_argument("result", help="otmfrac result file (netCDF)")
    export.add_argument("directory", help="output folder (created if needed)")
    return parser


def _error(message: str) -> None:
    print(f"otmfrac: error: {message}", file=sys.stderr)


def _format_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def _cmd_check(args: argparse.Namespace) -> int:
    from .scene import estimate_sizes, load_scene
    scene = load_scene(args.scene, args.overrides)
    sizes = estimate_sizes(scene)
    if args.json:
        print(json.dumps({"scene": scene.resolved(), "sizes": sizes}, indent=2))
        return EXIT_OK
    print(yaml.safe_dump(scene.resolved(), sort_keys=False, default_flow_style=None, width=100), end="")
    print("# sizes (estimates)")
    print(f"#   nodes            {sizes['n_nodes']}")
    print(f"#   material points  {sizes['n_points']}")
    print(f"#   time step        {sizes['time_step']:.3e} s")
    print(f"#   steps            {sizes['n_steps']}")
    print(f"#   memory           {_format_bytes(sizes['memory_bytes'])}")
    print(f"#   runtime          {sizes['runtime_s']:.3g} s on one thread")
    return EXIT_OK


def _last(ds, name: str):
    if name not in ds or ds[name].size == 0:
        return math.nan
    return ds[name].values.reshape(-1)[-1]


def _summary(scene, ds, output: Path) -> str:
    steps = ds.attrs.get("n_steps", "?")
    t_end = float(ds["time"].values[-1]) if "time" in ds.coords and ds.sizes.get("time", 0) else math.nan
    wall = float(ds.attrs.get("wall_time", math.nan))
    failed = f"{int(_last(ds, 'n_failed'))} failed points" if "n_failed" in ds else "no fracture model"
    energy_error = float(_last(ds, "energy_error"))
    return (f"{scene.name}: {steps} steps, {t_end:.4g} s simulated, {wall:.1f} s wall, {failed}, "
            f"final energy error {energy_error:.2e}, written to {output}")


def _cmd_run(args: argparse.Namespace) -> int:
    from .io import write_result
    from .scene import load_scene
    scene = load_scene(args.scene, args.overrides)
    output = Path(args.output) if args.output else Path(f"{scene.name}.nc")
    if output.is_dir():
        raise SceneError(f"output path {str(output)!r} is a folder; expected a file name such as {scene.name}.nc")
    try:
        from . import runner
    except ImportError as exc:
        _error(f"the simulation kernel is not available ({exc}); is otmfrac built?")
        return EXIT_FAILURE
    ds = runner.run(scene, progress=False if args.quiet else None, threads=args.threads)
    write_result(ds, output)
    print(_summary(scene, ds, output))
    return EXIT_OK


def _cmd_export(args: argparse.Namespace) -> int:
    from .vtk import export_vtk
    written = export_vtk(args.result, args.directory)
    print(f"wrote {len(written) - 1} snapshot files and {written[-1]}")
    return EXIT_OK


def _is_instability(exc: BaseException) -> bool:
    # the kernel's own exception type has the same name; the runner should convert it, but an
    # unconverted one must still map to the documented exit status
    return isinstance(exc, InstabilityError) or (isinstance(exc, RuntimeError)
                                                 and type(exc).__name__ == "InstabilityError")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except _ArgumentError as exc:
        if str(exc):
            print(str(exc), file=sys.stderr)
        return exc.status
    handler = {"run": _cmd_run, "check": _cmd_check, "export-vtk": _cmd_export}[args.command]
    try:
        return handler(args)
    except SceneError as exc:
        _error(str(exc))
        return EXIT_INPUT
    except ResultFileError as exc:
        _error(str(exc))
        return EXIT_INPUT
    except BrokenPipeError:
        # stdout closed early (`otmfrac check ... | head`): not an error worth a traceback
        sys.stdout = open(os.devnull, "w")
        return EXIT_OK
    except KeyboardInterrupt:
        _error("interrupted; no result written")
        return EXIT_INTERRUPTED
    except RuntimeError as exc:
        if _is_instability(exc):
            _error(f"the run went numerically unstable: {exc}; no result written")
            return EXIT_UNSTABLE
        raise


if __name__ == "__main__":
    sys.exit(main())
