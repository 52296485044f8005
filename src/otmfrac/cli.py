"""The `otmfrac` command: run, check, export-vtk, rerun.

Exit status: 0 done; 1 an unexpected failure (for rerun: the results differ); 2 invalid input
(scene, arguments, result or restart file, a resolution the machine's memory cannot hold);
3 the run went numerically unstable; 130 interrupted by SIGINT (Ctrl-C), 143 by SIGTERM. A failed
or interrupted run leaves no file at the output path (io.write_result is atomic and is only reached
when the run completed); a restart file written by --checkpoint-every stays for --restart.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
from pathlib import Path
from typing import Sequence

import yaml

from . import __version__
from .errors import InstabilityError, ResultFileError, SceneError

EXIT_OK, EXIT_FAILURE, EXIT_INPUT, EXIT_UNSTABLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_TERMINATED = 128 + signal.SIGTERM
EXIT_DIFFERENT = 1
#: Environment variable that replaces the machine's physical memory (bytes) in the memory check,
#: for a scene checked on one machine and run on a larger one.
MEMORY_ENV = "OTMFRAC_MEMORY_BYTES"


class _Terminated(KeyboardInterrupt):
    """Raised by the SIGTERM handler of `otmfrac run`; a KeyboardInterrupt so it unwinds the same way."""


def _raise_terminated(signum, frame):
    raise _Terminated()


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


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a positive time in seconds") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"got {text}; expected a positive, finite time in seconds")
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
    run.add_argument("--checkpoint-every", type=_positive_seconds, default=None, metavar="T",
                     help="write a restart file <output>.restart.npz at the first sample time at or past "
                          "every multiple of T seconds of simulated time")
    run.add_argument("--restart", action="store_true",
                     help="continue from <output>.restart.npz (same scene and otmfrac version required)")

    check = commands.add_parser("check", help="validate a scene and print it resolved, with its sizes")
    check.add_argument("scene", help="scene file (YAML)")
    check.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scene key (dotted path; VALUE is YAML); repeatable")
    check.add_argument("--json", action="store_true", help="print JSON {scene, sizes} instead of YAML")

    export = commands.add_parser("export-vtk", help="write ParaView files (.vtu per snapshot, .pvd index)")
    export.add_argument("result", help="otmfrac result file (netCDF)")
    export.add_argument("directory", help="output folder (created if needed)")

    rerun = commands.add_parser("rerun", help="run the scene stored in a result again and compare the results")
    rerun.add_argument("result", help="otmfrac result file (netCDF)")
    rerun.add_argument("-o", "--output", help="also write the new result here")
    rerun.add_argument("--quiet", action="store_true", help="no progress output")
    return parser


def _error(message: str) -> None:
    print(f"otmfrac: error: {message}", file=sys.stderr)


def _format_bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def physical_memory() -> int | None:
    """Bytes of physical memory (or $OTMFRAC_MEMORY_BYTES when set); None when unknown."""
    override = os.environ.get(MEMORY_ENV, "").strip()
    if override:
        try:
            value = int(float(override))
        except ValueError:
            raise SceneError(f"environment variable {MEMORY_ENV}: got {override!r}; expected a number of bytes",
                             key=MEMORY_ENV) from None
        if value <= 0:
            raise SceneError(f"environment variable {MEMORY_ENV}: got {override!r}; expected a positive number "
                             f"of bytes", key=MEMORY_ENV)
        return value
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def preflight(scene, sizes: dict | None = None) -> None:
    """Checks that need the resolved scene and the machine: memory, supports under the body.

    Raises SceneError naming the key. The memory estimate is scene.estimate_sizes' (an estimate:
    a run refused here would not fit; one accepted may still be tight).
    """
    from .scene import estimate_sizes
    sizes = sizes if sizes is not None else estimate_sizes(scene)
    available = physical_memory()
    if available is not None and sizes["memory_bytes"] > available:
        keys = ", ".join(f"bodies.{name}.mesh.h = {body.mesh.h!r}" for name, body in scene.bodies.items())
        raise SceneError(f"{keys}: the run needs an estimated {_format_bytes(sizes['memory_bytes'])} of memory "
                         f"({sizes['n_points']} material points, {sizes['n_nodes']} nodes), more than this "
                         f"machine's {_format_bytes(available)} of physical memory; expected a coarser mesh "
                         f"(or fewer snapshots)", key="mesh.h")
    for name, rigid in scene.rigid.items():
        shape = rigid.shape
        if not name.startswith("support") or shape.type != "cylinder":
            continue
        axis = [float(a) for a in shape.axis]
        norm = math.sqrt(sum(a * a for a in axis))
        if norm == 0 or abs(axis[0]) > 1e-9 * norm:
            continue   # a cylinder not across x has no single x position to check
        x = float(shape.center[0])
        spans = []
        for body_name, body in scene.bodies.items():
            parts = body.geometry.parts()
            lo = min(float(p[0][0]) for p in parts)
            hi = max(float(p[1][0]) for p in parts)
            if lo <= x <= hi:
                break
            spans.append(f"{body_name!r} spans x = {lo:g} to {hi:g} m")
        else:
            raise SceneError(f"rigid.{name}.shape.center: got x = {x:g} m, outside every body "
                             f"({'; '.join(spans)}); expected a support under the body", key=f"rigid.{name}.shape.center")


def _cmd_check(args: argparse.Namespace) -> int:
    from .scene import estimate_sizes, load_scene
    scene = load_scene(args.scene, args.overrides)
    sizes = estimate_sizes(scene)
    preflight(scene, sizes)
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
    if "n_fragments" in ds:
        failed += f" ({int(_last(ds, 'n_fragments'))} pieces)"
    if "n_debris" in ds and int(_last(ds, "n_debris")):
        failed += f", {int(_last(ds, 'n_debris'))} of them debris ({float(_last(ds, 'debris_mass')):.3g} kg)"
    energy_error = float(_last(ds, "energy_error"))
    return (f"{scene.name}: {steps} steps, {t_end:.4g} s simulated, {wall:.1f} s wall, {failed}, "
            f"final energy error {energy_error:.2e}, written to {output}")


def _cmd_run(args: argparse.Namespace) -> int:
    from .checkpoint import check_compatible, read_checkpoint, restart_path
    from .io import git_commit, write_result
    from .scene import load_scene
    scene = load_scene(args.scene, args.overrides)
    output = Path(args.output) if args.output else Path(f"{scene.name}.nc")
    if output.is_dir():
        raise SceneError(f"output path {str(output)!r} is a folder; expected a file name such as {scene.name}.nc")
    preflight(scene)
    if args.checkpoint_every is not None and args.checkpoint_every > scene.end_time:
        raise SceneError(f"--checkpoint-every: got {args.checkpoint_every!r} s; expected at most end_time = "
                         f"{scene.end_time!r} s (a longer interval never checkpoints)", key="--checkpoint-every")
    restart_file = restart_path(output)
    kwargs = dict(progress=False if args.quiet else None, threads=args.threads)
    if args.restart:
        ckpt = read_checkpoint(restart_file)
        check_compatible(ckpt, restart_file, json.dumps(scene.resolved(), sort_keys=True), __version__, git_commit())
        if args.threads is None and ckpt.threads:
            kwargs["threads"] = ckpt.threads   # the same reductions as before the stop
        elif args.threads is not None and ckpt.threads and args.threads != ckpt.threads:
            print(f"otmfrac: note: restarting with {args.threads} threads, the checkpoint used {ckpt.threads}; "
                  f"the result may differ in the last bits from an uninterrupted run", file=sys.stderr)
        kwargs.update(restart=ckpt, checkpoint_path=restart_file, checkpoint_every=args.checkpoint_every)
    elif args.checkpoint_every is not None:
        kwargs.update(checkpoint_every=args.checkpoint_every, checkpoint_path=restart_file)
    try:
        from . import runner
    except ImportError as exc:
        _error(f"the simulation kernel is not available ({exc}); is otmfrac built?")
        return EXIT_FAILURE
    # SIGTERM (batch systems, Snakemake) unwinds like Ctrl-C; only for the run, then the old handler
    previous = None
    try:
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:   # not the main thread: leave signals alone
        previous = None
    try:
        try:
            ds = runner.run(scene, **kwargs)
            write_result(ds, output)
        except KeyboardInterrupt:
            if "checkpoint_path" in kwargs and restart_file.is_file():
                print(f"otmfrac: the restart file {restart_file} holds the last checkpoint; continue with "
                      f"`otmfrac run ... -o {output} --restart`", file=sys.stderr)
            raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    if restart_file.is_file():
        restart_file.unlink()   # the result is complete: the checkpoint is obsolete
    print(_summary(scene, ds, output))
    return EXIT_OK


def _cmd_rerun(args: argparse.Namespace) -> int:
    from .io import compare_results, comparable_attributes, read_result, source_attribute, write_result
    from .scene import scene_from_mapping
    path = Path(args.result)
    old = read_result(path)
    raw = old.attrs.get("scene")
    if raw is None:
        raise ResultFileError(f"result file {str(path)!r} has no global attribute 'scene'; expected the resolved "
                              f"scene as JSON (written by otmfrac run)", path=str(path))
    try:
        data = json.loads(raw)
    except (TypeError, ValueError) as exc:
        raise ResultFileError(f"result file {str(path)!r}: global attribute 'scene' is not valid JSON ({exc}); "
                              f"expected the resolved scene", path=str(path)) from None
    scene = scene_from_mapping(data, source=f"{path} (attribute 'scene')")
    threads = old.attrs.get("threads")
    try:
        threads = int(threads) if threads is not None else None
    except (TypeError, ValueError):
        raise ResultFileError(f"result file {str(path)!r}: attribute 'threads' is {threads!r}; expected an integer",
                              path=str(path)) from None
    kwargs = dict(progress=False if args.quiet else None, threads=threads if threads and threads > 0 else None)
    if "checkpoint_every" in old.attrs:
        # the checkpoints' support rebuilds are part of the trajectory; repeat them, write nothing
        kwargs["checkpoint_every"] = float(old.attrs["checkpoint_every"])
    preflight(scene)
    from . import runner
    new = runner.run(scene, **kwargs)
    if args.output:
        write_result(new, args.output)
    rows = compare_results(old, new)
    print(f"rerun of {path}: scene {scene.name!r}, {kwargs['threads'] or 'all'} threads")
    if str(old.attrs.get("source", "")) != source_attribute():
        print(f"note: the file was written by {old.attrs.get('source')!r}, this is {source_attribute()!r}: "
              f"differences are possible")
    print(f"{'variable':<26} {'status':<15} {'mismatches':>10} {'max abs diff':>13} {'max rel diff':>13}")
    for row in rows:
        print(f"{row['name']:<26} {row['status']:<15} {row['mismatches']:>10} {row['max_abs']:>13.3e} "
              f"{row['max_rel']:>13.3e}")
    a, b = comparable_attributes(old), comparable_attributes(new)
    attr_diff = sorted(k for k in set(a) | set(b) if k not in a or k not in b or not _same_attr(a[k], b[k]))
    if attr_diff:
        print(f"attributes that differ (not counted): {', '.join(attr_diff)}")
    different = [r["name"] for r in rows if r["status"] != "identical"]
    if different:
        print(f"DIFFERENT: {len(different)} of {len(rows)} variables ({', '.join(different)})")
        return EXIT_DIFFERENT
    print(f"IDENTICAL: all {len(rows)} variables")
    return EXIT_OK


def _same_attr(x, y) -> bool:
    import numpy as np
    try:
        return bool(np.array_equal(np.asarray(x), np.asarray(y)))
    except Exception:   # values of unrelated types are simply different
        return False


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
    handler = {"run": _cmd_run, "check": _cmd_check, "export-vtk": _cmd_export, "rerun": _cmd_rerun}[args.command]
    from .io import set_command_line
    set_command_line(["otmfrac"] + list(sys.argv[1:] if argv is None else argv))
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
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, _Terminated)
        _error(f"{'terminated (SIGTERM)' if terminated else 'interrupted'}; no result written")
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    except RuntimeError as exc:
        if _is_instability(exc):
            _error(f"the run went numerically unstable: {exc}; no result written")
            return EXIT_UNSTABLE
        raise


if __name__ == "__main__":
    sys.exit(main())
