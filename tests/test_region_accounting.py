"""experiments/benchmarks/region_accounting.py and its LD_PRELOAD library (a benchmark tool, issue 6).

The library stands in for libgomp's fork and wait calls and adds up clock readings per parallel
region; the script turns them into each region's working and idle time per step. Checked here: the
arithmetic of the records on hand-made ones (the right numbers known by construction), the refusal
of bad records and arguments, and the library in a real process against clocks it does not own: a
region's wall time against the time parallel_probe measures around the same region, and the
inequalities that hold for any correct accounting of a simulation's regions (no thread is busy
longer than its region lasts, no thread waits longer than it is busy, the regions fit in the
accounted time).
"""
from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "experiments" / "benchmarks"


def _module():
    spec = importlib.util.spec_from_file_location("region_accounting", BENCHMARKS / "region_accounting.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _records_text(threads: int) -> str:
    zeros = " 0 0" * (threads - 2)
    return textwrap.dedent(f"""\
        accounted 10000000 threads {threads}
        region /lib/k.so 0x10 4 6000000 5000000 400000 5600000 100000{zeros}
        region /lib/k.so 0x20 2 1000000 1000000 0 0 0{zeros}
        gap /lib/k.so 0x10 0x20 3 900000
        """)


def test_records_give_each_regions_working_idle_and_serial_time(tmp_path):
    # Region 0x10: wall 6 ms over its calls; place 0 busy 5 ms of which 0.4 ms waiting, place 1 busy
    # 5.6 ms of which 0.1 ms waiting: working 4.6 + 5.5 = 10.1 ms, idle 2 x 6 - 10.1 = 1.9 ms. Region
    # 0x20 ran on one thread (the second place never entered): working 1 ms, idle 2 x 1 - 1 = 1 ms in a
    # team of two. Serial: accounted 10 ms less the walls 7 ms = 3 ms. Over 10 steps, per step.
    module = _module()
    path = tmp_path / "divided.txt"
    path.write_text(_records_text(threads=8))
    records = module.read_records(path)
    first = records.regions[("/lib/k.so", "0x10")]
    assert first.calls == 4 and first.working_ns == 10_100_000 and first.idle_ns(2) == 1_900_000
    assert records.regions[("/lib/k.so", "0x20")].idle_ns(2) == 1_000_000
    assert records.gaps[("/lib/k.so", "0x10", "0x20")].ns == 900_000
    assert module.serial_us(records, steps=10) == pytest.approx(300.0)
    solo = tmp_path / "solo.txt"
    solo.write_text("accounted 20000000 threads 8\nregion /lib/k.so 0x10 4 20200000 20200000 0" + " 0 0" * 7 + "\n")
    rows = module.region_rows({"solo": module.read_records(solo), "divided": records},
                              steps={"solo": 10, "divided": 10}, team=2)
    assert [row.key[1] for row in rows] == ["0x10", "0x20"]  # largest solo time first
    assert rows[0].working_us == {"solo": pytest.approx(2020.0), "divided": pytest.approx(1010.0)}
    assert rows[0].idle_us == pytest.approx(190.0) and rows[0].wall_us == pytest.approx(600.0)
    assert rows[1].working_us["solo"] == 0.0  # a region one mode never ran


@pytest.mark.parametrize("text, message", [
    ("", "expected 'accounted NS threads T'"),
    ("accounted 5 threads 2\nregion /lib/k.so 0x10 1 5 1 0\n", "expected a region line of 9 fields"),
    ("accounted 5 threads 2\nsomething else\n", ":2: 'something else'"),
])
def test_records_it_cannot_read_are_named_with_their_line(tmp_path, text, message):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(ValueError, match=re.escape(message)):
        _module().read_records(path)


@pytest.mark.parametrize("arguments, message", [
    (["--threads", "1"], "--threads 1: expected 2 or more"),
    (["--threads", "9"], "expected at most 8"),
    (["--top", "0"], "--top 0: expected an integer >= 1"),
    (["--keep", "/nonexistent/dir"], "expected an existing directory"),
    (["--rounds", "0"], "expected a time >= 0, a scale > 0 and integers >= 1"),
])
def test_the_script_refuses_what_it_cannot_run_before_building_anything(arguments, message):
    result = subprocess.run([sys.executable, str(BENCHMARKS / "region_accounting.py"), *arguments],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and message in result.stderr, result.stderr


core = pytest.importorskip("otmfrac._core")


def _accounted_run(tmp_path: Path, script: str) -> dict:
    if shutil.which(os.environ.get("CC", "cc")) is None:
        pytest.skip("no C compiler to build region_accounting.c")
    library = _module().shim_library(tmp_path / "cache")
    environment = dict(os.environ, LD_PRELOAD=str(library), OMP_NUM_THREADS="2")
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(script), str(tmp_path)],
                            capture_output=True, text=True, timeout=600, env=environment)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.splitlines()[-1])


def test_a_regions_wall_time_is_the_time_its_caller_measures_around_it(tmp_path):
    # parallel_probe reads a steady clock just before its one parallel region and just after it (its
    # result lists are allocated before): the library's wall for that region must lie within that time
    # and miss at most the two clock readings and the fork's call, here 50 us (a region of ~10 ms).
    # The host can take the vCPU between a clock reading and the fork, which adds to the caller's time
    # only: so each thread count runs four times, every run must lie within the caller's time, and the
    # best must miss at most 50 us (a library that timed the wrong interval would miss in all four).
    # On one thread the region's body runs on the forking thread alone: the second place stays empty.
    tries = 4
    result = _accounted_run(tmp_path, f"""
        import ctypes, json, sys
        from pathlib import Path
        from otmfrac import _core
        lib = ctypes.CDLL(None)
        out = {{}}
        for threads in (2, 1):
            out[threads] = []
            for k in range({tries}):
                place = {tries} * (threads - 1) + k  # (sets 0-7 of the library's 8)
                lib.region_accounting_start(place)
                seconds, _ = _core.parallel_probe("arithmetic", 160, threads)
                lib.region_accounting_stop()
                path = Path(sys.argv[1]) / f"probe{{threads}}_{{k}}.txt"
                lib.region_accounting_write(str(path).encode(), place)
                out[threads].append({{"seconds": seconds, "path": str(path)}})
        print(json.dumps(out))
    """)
    module = _module()
    for threads in ("2", "1"):
        missed = []
        for run in result[threads]:
            records = module.read_records(Path(run["path"]))
            (region,) = records.regions.values()
            wall = region.wall_ns * 1e-9
            assert region.calls == 1
            assert wall <= run["seconds"], (wall, run)
            assert all(0 < busy <= region.wall_ns for busy in region.busy_ns[:int(threads)])
            assert all(busy == 0 for busy in region.busy_ns[int(threads):])
            missed.append(run["seconds"] - wall)
        assert min(missed) <= 50e-6, (threads, missed)


def test_a_simulations_regions_obey_the_inequalities_of_any_correct_accounting(tmp_path):
    # A bar of 8,640 points on two threads with every loop in parallel (thresholds 1, 1) and more point
    # blocks than threads: its step forks some 40 regions, with barriers and critical sections.
    result = _accounted_run(tmp_path, """
        import ctypes, json, sys
        from pathlib import Path
        import otmfrac
        from otmfrac import _core, runner
        lib = ctypes.CDLL(None)
        _core.set_num_threads(2)
        _core.set_parallel_thresholds(1, 1, 1024)
        scene = otmfrac.scene.scene_from_mapping({
            "name": "accounting", "end_time": 1e-5,
            "materials": {"c": {"density": 2368.0, "youngs_modulus": 31e9, "poisson_ratio": 0.2}},
            "bodies": {"bar": {"material": "c", "geometry": {"type": "box", "min": [-0.12, 0, 0],
                                                             "max": [0.12, 0.1, 0.06]}, "mesh": {"h": 0.01}}},
            "rigid": {"plate": {"shape": {"type": "plane", "point": [0, 0, 0.06], "normal": [0, 0, -1]},
                                "mass": 0.5, "velocity": [0, 0, -2.0]}}})
        sim = runner.build_model(scene).sim
        sim.initialise()
        lib.region_accounting_start(0)
        for _ in range(5):
            lib.region_accounting_step_boundary()
            sim.advance(sim.time + sim.dt_next * 0.5)
        lib.region_accounting_stop()
        path = Path(sys.argv[1]) / "sim.txt"
        lib.region_accounting_write(str(path).encode(), 0)
        print(json.dumps({"path": str(path)}))
    """)
    records = _module().read_records(Path(result["path"]))
    assert len(records.regions) >= 10
    assert any(w > 0 for r in records.regions.values() for w in r.waited_ns)  # the waits are seen
    assert any(r.busy_ns[1] > 0 for r in records.regions.values())  # and the second thread's work
    for region in records.regions.values():
        for busy, waited in zip(region.busy_ns, region.waited_ns):
            assert 0 <= waited <= busy <= region.wall_ns
    assert sum(r.wall_ns for r in records.regions.values()) <= records.accounted_ns
    assert all(gap.ns >= 0 and gap.count >= 1 for gap in records.gaps.values())


@pytest.mark.parametrize("demangled, short", [
    # addr2line -f -C's names as g++ 12 demangles the kernel's outlined regions (nm -C on a build)
    ("otm::Simulation::update_points(double) [clone ._omp_fn.0]", "update_points"),
    ("otm::SupportLists::prune_spheres(double const*, double const*) [clone ._omp_fn.1]",
     "SupportLists::prune_spheres"),
    ("void otm::(anonymous namespace)::list_ascending<otm::Simulation::add_crack_mass(double)::{lambda(int)#2}>"
     "(int, bool, std::vector<std::vector<int, std::allocator<int> >, std::allocator<std::vector<int, "
     "std::allocator<int> > > >&, std::vector<int, std::allocator<int> >&, "
     "otm::Simulation::add_crack_mass(double)::{lambda(int)#2}) [clone ._omp_fn.0]",
     "list_ascending<add_crack_mass#2>"),
    ("void otm::(anonymous namespace)::list_ascending<otm::Simulation::few_exact_rows(double, double, double&)"
     "::{lambda(int)#1}>(int, bool, std::vector<int, std::allocator<int> >&, "
     "otm::Simulation::few_exact_rows(double, double, double&)::{lambda(int)#1}) [clone ._omp_fn.0]",
     "list_ascending<few_exact_rows#1>"),
])
def test_a_templates_regions_are_named_by_the_function_whose_lambda_they_take(demangled, short):
    # The five list_ascending regions had all printed as "void" (the name was cut at the first
    # parenthesis, that of "(anonymous namespace)"), so their rows could not be told apart.
    assert _module().short_function_name(demangled) == short
