"""Results do not depend on the number of OpenMP threads (issue 6).

Every parallel loop of the kernel writes per point or per node; sums over a node's points run over
point blocks whose number is set by the body alone (otm/parallel.hpp), each block in ascending point
order, and the node adds its blocks' sums in block order, whichever thread walked which block; the
contact totals are summed in node order after the parallel pass, and the remaining reductions are
min / max (exact in any order). So one, two and three threads must give bitwise the same run, and the
test compares with array_equal, not a tolerance.
"""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import otmfrac
from otmfrac import runner

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)


def _run(threads: int, resolve_strain: float | None = None):
    # A concrete bar of 8,640 points whose halves move apart at 1 m/s so that eigen-erosion fails points in the
    # fracture region at mid-length (G_c = 100 J/m^2 is low on purpose), pressed onto a fixed floor and
    # hit on its whole top face by a free 0.5 kg plate at 2 m/s: the contact totals decide the plate's
    # motion, and they sum over nodes that lie in both threads' halves of the node order. (With a
    # reduction clause in place of the ordered sum, the impulses differed between 1 and 2 threads.)
    core.set_num_threads(threads)
    lme = {} if resolve_strain is None else {"lme": {"resolve_strain": resolve_strain}}
    scene = otmfrac.scene.scene_from_mapping({
        "name": "threads", "end_time": 1.5e-5, "gravity": True, **lme,
        "materials": {"c": {"density": 2368.0, "youngs_modulus": 31e9, "poisson_ratio": 0.2,
                            "fracture": {"model": "eigenerosion", "energy": 100.0,
                                         "region": {"min": [-0.02, -1, -1], "max": [0.02, 1, 1]}}}},
        "bodies": {"bar": {"material": "c", "geometry": {"type": "box", "min": [-0.12, 0, 0], "max": [0.12, 0.1, 0.06]},
                           "mesh": {"h": 0.01}}},
        "rigid": {"floor": {"shape": {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}},
                  "plate": {"shape": {"type": "plane", "point": [0, 0, 0.06], "normal": [0, 0, -1]},
                            "mass": 0.5, "velocity": [0, 0, -2.0]}}})
    model = runner.build_model(scene)
    sim = model.sim
    nodes = model.disc.node_x
    v = np.zeros_like(nodes)
    v[:, 0] = np.where(nodes[:, 0] > 0, 1.0, -1.0)
    v[:, 2] = -1.0
    sim.set_node_velocity(v)
    sim.initialise()
    sim.advance(1.5e-5)
    return {"node_x": sim.node_x.copy(), "node_v": sim.node_v.copy(), "point_F": sim.point_F.copy(),
            "failed": sim.point_failed.copy(), "impulses": np.asarray(sim.take_impulses()),
            "rigid_x": np.asarray(sim.rigid_position()), "n_failed": sim.n_failed, "step": sim.step,
            "rebuilds": sim.support_rebuilds, "part_seconds": sim.part_seconds(), "timers": sim.timers(),
            "tail_handoffs": sim.tail_handoffs,
            "energies": np.array(list(sim.energies().values())),
            "momentum_defect": np.asarray(sim.momentum_defect())}


# energies: the balance's sums over nodes and points (kinetic, strain, and gravity's work, which is why
# the bar has gravity) run over fixed ranges in parallel; so do the re-lumping's sums (its kinetic
# energies, in energies' remap term, and the momentum defect).
KEYS = ("node_x", "node_v", "point_F", "failed", "impulses", "rigid_x", "energies", "momentum_defect")


def test_one_and_two_threads_give_bitwise_the_same_run():
    # Thresholds 1, 1: every loop of the kernel runs in parallel at two threads, however few its
    # items (by default loops below 8,192 items run on one thread, see otm/parallel.hpp).
    # Three threads as well (more than this machine's cores, which only costs time): the bar's 8,640
    # points make two point blocks of the default 4,096 points or more, so the passes over the blocks
    # still run on two, every other loop on three, a case two threads never reach.
    before, thresholds = core.get_max_threads(), core.get_parallel_thresholds()
    core.set_parallel_thresholds(1, 1)
    try:
        one, two, three = _run(1), _run(2), _run(3)
    finally:
        core.set_num_threads(before)
        core.set_parallel_thresholds(*thresholds)
    assert three["part_seconds"].shape == (2, 2)  # two blocks: the block passes' team stays at two
    for key in KEYS:
        assert np.array_equal(one[key], three[key], equal_nan=True), key
    # The run must exercise what it claims to: points eroded (not all) and the plate in contact.
    assert 0 < one["n_failed"] < one["failed"].size // 2
    assert np.abs(one["impulses"][1]).max() > 0  # the plate (rigid body 1) took an impulse
    assert one["step"] == two["step"]
    for key in KEYS:
        # equal_nan: failed points cut off from every node may carry NaN in F in both runs alike
        assert np.array_equal(one[key], two[key], equal_nan=True), key


def test_more_point_blocks_than_threads_give_bitwise_the_same_run():
    # Blocks of at least 1,000 points cut the bar's 8,640 into eight, so that two threads own four
    # blocks each and three threads two, three and three (thread_blocks), take what is left of each
    # other's runs and claim the solves of the blocks in progress from their ends: the case of a
    # machine with more cores than this one's two, and of a team that does not divide the blocks.
    # Bitwise the same for 1, 2 and 3 threads, whichever thread summed which block. Against two
    # blocks the run differs only in the order of the nodal sums' additions, so it must agree to what
    # round-off does to it: the same points failed, the plate where it was to 1e-12 m, its impulse to
    # 1e-7 and 99 % of the nodes' velocities to 1e-6 of the largest speed (measured: 0 m, 1.7e-16 and
    # 2e-14, the largest node's change 1e-7; one against two blocks 7e-18 m, 6.7e-13 and 6.2e-13). Not
    # every node: the few beside the crack whose mass is nearly all cut away amplify round-off (in the
    # same bar without gravity one node's velocity differed by 0.011 m/s of 6.2, and by 0.018 between
    # one and two blocks, while the 99th percentile stayed at 2e-9).
    before, thresholds = core.get_max_threads(), core.get_parallel_thresholds()
    try:
        core.set_parallel_thresholds(1, 1)
        two_blocks = _run(1)
        core.set_parallel_thresholds(1, 1, 1000)
        one, two, three = _run(1), _run(2), _run(3)
    finally:
        core.set_num_threads(before)
        core.set_parallel_thresholds(*thresholds)
    assert three["part_seconds"].shape == (2, 3)  # eight blocks: a team of three in their passes
    # A thread done with its blocks and with every solve (every chunk of the gather's point updates)
    # takes over the rows above a node of what is left of a block in the shape pass (the gather), its
    # claimer the rows below: the comparison must cover runs in which that happened.
    assert one["tail_handoffs"] == 0 and two["tail_handoffs"] + three["tail_handoffs"] > 0
    for run in (two, three):
        for key in KEYS:
            assert np.array_equal(one[key], run[key], equal_nan=True), key
    assert np.array_equal(one["failed"], two_blocks["failed"])
    assert np.abs(one["rigid_x"] - two_blocks["rigid_x"]).max() < 1e-12
    assert np.allclose(one["impulses"], two_blocks["impulses"], rtol=1e-7, atol=0.0)
    speed_change = np.abs(one["node_v"] - two_blocks["node_v"]).max(axis=1)
    assert np.quantile(speed_change, 0.99) < 1e-6 * np.abs(two_blocks["node_v"]).max()


def test_parallel_thresholds_refuse_what_they_cannot_use():
    before = core.get_parallel_thresholds()
    with pytest.raises(ValueError, match=r"block_points = 0; expected integers >= 1"):
        core.set_parallel_thresholds(8192, 8192, 0)
    assert core.get_parallel_thresholds() == before


def test_point_blocks_busy_time_is_each_threads_share_of_its_phase():
    # Simulation.part_seconds (the benchmark's imbalance figure): per thread of the passes over the
    # point blocks (this bar has two blocks once the thresholds at 1 let it run in parallel), the time
    # it was busy in the point update (row 0) and in the shape-function pass with the nodal sums
    # (row 1). Two threads, each owning one block (it may take the other's when that one's thread
    # starts late; on this two-core machine a third thread's spinning would make the timers a matter
    # of chance). Each thread's busy time lies inside its phase's timed region, so no entry exceeds
    # that phase's timer, whatever the machine's load, and every thread was timed.
    #
    # The rows' order is told apart only where the shape pass took more than twice the gather (rows
    # swapped, a thread's share of the shape pass would then exceed the gather's timer): unloaded it
    # takes 4.6-6.1 times as long, but a process on the other core can stall the short gather (1.93
    # times once, with CI beside a study run). So up to three runs, the containment asserted in each,
    # and the order in the first whose timers tell it; if none does, the test skips and says why
    # rather than pass on a check that could not have failed. No speed is asserted.
    before, thresholds = core.get_max_threads(), core.get_parallel_thresholds()
    core.set_parallel_thresholds(1, 1)
    ratios = []
    try:
        for _ in range(3):
            run = _run(2)
            busy, timers = run["part_seconds"], run["timers"]
            assert busy.shape == (2, 2)
            assert (busy > 0).all()
            assert busy[0].max() <= timers["gather"]
            assert busy[1].max() <= timers["shape_functions"]
            ratios.append(timers["shape_functions"] / timers["gather"])
            if ratios[-1] > 2.0:
                break
    finally:
        core.set_num_threads(before)
        core.set_parallel_thresholds(*thresholds)
    if ratios[-1] <= 2.0:
        pytest.skip(f"the shape pass took {', '.join(f'{r:.2f}' for r in ratios)} times the gather in three "
                    "runs (a loaded machine): the rows' order cannot be told apart by their timers")


def test_thread_round_trip_is_a_time_and_bad_input_is_named():
    # The benchmarks record where the host put the two vCPUs by this probe (otm/parallel.hpp): it must
    # come back with a positive finite time in ns (the C++ tests check its protocol; how long a round
    # trip takes is the machine's and is not asserted), and refuse a count or budget it cannot use,
    # naming the argument, the value and what was expected, before it starts any thread.
    ns = core.thread_round_trip_ns(2000, 1.0)
    assert np.isfinite(ns) and ns > 0.0
    with pytest.raises(ValueError, match=r"round_trips = 0; expected an integer >= 1"):
        core.thread_round_trip_ns(0, 1.0)
    with pytest.raises(ValueError, match=r"max_seconds = -1.0+; expected a finite number of seconds > 0"):
        core.thread_round_trip_ns(1000, -1.0)
    with pytest.raises(ValueError, match=r"max_seconds = (nan|inf)"):
        core.thread_round_trip_ns(1000, float("nan"))


def test_parallel_probe_runs_every_unit_once_and_names_bad_input():
    # interleaved_ab.py --ceilings sets the step's two-thread ratio beside this probe's (otm/parallel.hpp).
    # What is compared: the units' results added in unit order, known without the probe: a stream unit
    # sums 32,768 values i % 16 (2,048 x 120, exact), an arithmetic unit 64 lanes iterated to the fixed
    # point of x = exp(-x) / 2 + 1 / 4 (found here by Newton's method; 200 iterations of a map with
    # slope 0.29 there leave each lane within an ulp or two of it, so 1e-12 covers the rounding, and a
    # unit lost or run twice moves the sum by 1 / units). The same on one thread and two. Its times
    # are the machine's and are not asserted. Bad input is named before any thread starts.
    x = 0.5
    for _ in range(50):
        x -= (x - 0.5 * np.exp(-x) - 0.25) / (1.0 + 0.5 * np.exp(-x))
    for threads in (1, 2):
        seconds, checksum = core.parallel_probe("stream", 300, threads)  # (more units than slices: it wraps)
        assert np.isfinite(seconds) and seconds > 0.0
        assert checksum == 300 * 2048 * 120
        seconds, checksum = core.parallel_probe("arithmetic", 40, threads)
        assert np.isfinite(seconds) and seconds > 0.0
        assert checksum == pytest.approx(40 * 64 * x, rel=1e-12)
    assert core.parallel_probe("arithmetic", 40, 1)[1] == core.parallel_probe("arithmetic", 40, 2)[1]
    with pytest.raises(ValueError, match=r"kind = 'memory'; expected 'arithmetic' or 'stream'"):
        core.parallel_probe("memory", 10, 1)
    with pytest.raises(ValueError, match=r"units = 0; expected an integer >= 1"):
        core.parallel_probe("stream", 0, 1)
    with pytest.raises(ValueError, match=r"threads = 0; expected an integer >= 1"):
        core.parallel_probe("arithmetic", 10, 0)


@pytest.mark.parametrize("modes, message", [
    (["--mode", "threads=2"], "--mode given 1 time(s); expected at least two modes to compare"),
    (["--mode", "thread=1", "--mode", "threads=2"], "--mode 'thread=1': expected KEY=N with KEY one of threads, block_points, cheap"),
    (["--mode", "threads=0", "--mode", "threads=2"], "--mode 'threads=0': expected KEY=N"),
    (["--mode", "cheap=2", "--mode", "cheap=2"], "--mode: cheap=2, cheap=2: expected every mode once"),
    (["--mode", "threads=1", "--mode", "threads=2", "--chunk", "0"], "--chunk 0"),
    (["--mode", "threads=1", "--mode", "threads=2", "--scale", "-1"], "--scale -1.0"),
    (["--mode", "threads=2", "--mode", "threads=3", "--ceilings"],
     "--ceilings with the thread modes [2, 3]: expected exactly threads=1 and one threads=N"),
    (["--mode", "cheap=2", "--mode", "cheap=3", "--ceilings"], "--ceilings with the thread modes []"),
    (["--mode", "threads=2", "--mode", "threads=4", "--pair"],
     "--pair with the thread modes [2, 4]: expected exactly threads=1 and one threads=N"),
    (["--mode", "threads=1", "--mode", "threads=2", "--marks", "/no/such/dir/chunks.txt"],
     "--marks: got '/no/such/dir/chunks.txt'; expected a file in an existing directory"),
])
def test_interleaved_benchmark_refuses_what_it_cannot_run_before_building_anything(modes, message):
    # experiments/benchmarks/interleaved_ab.py alternates settings of one running simulation (its
    # numbers are reported in docs/performance.md, never asserted); a mode it cannot apply must be
    # named with the value and what was expected, with argparse's exit status 2, within seconds: before
    # it meshes the paper scene (about ten seconds) or loads a state.
    script = Path(__file__).resolve().parents[1] / "experiments" / "benchmarks" / "interleaved_ab.py"
    done = subprocess.run([sys.executable, str(script), *modes], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr


@pytest.mark.parametrize("arguments, message", [
    (["--baseline", "no_such_build.so"], "--baseline: got 'no_such_build.so'; expected the file of a build of otmfrac._core"),
    (["--baseline", __file__, "--core", __file__], "expected two different builds"),
    (["--baseline", __file__, "--chunk", "0"], "--chunk 0"),
    (["--baseline", __file__, "--scale", "0"], "--scale 0.0"),
    (["--baseline", __file__, "--state", "state.txt"], "--state: got 'state.txt'; expected a .npz file"),
    (["--baseline", __file__, "--swapped", __file__, "a.so"], "--swapped: expected --core as well"),
    (["--baseline", __file__, "--core", sys.executable, "--swapped", __file__, "no_such.so"],
     "--swapped CORE_ISOLATED: got 'no_such.so'; expected the file of a build"),
    (["--baseline", __file__, "--core", sys.executable, "--swapped", __file__, __file__],
     "--swapped: both"),
])
def test_interleaved_builds_benchmark_refuses_what_it_cannot_run_before_loading_anything(arguments, message):
    # experiments/benchmarks/interleaved_builds.py times two builds of the kernel in one process (its
    # numbers are reported in docs/performance.md, never asserted): a path or a count it cannot use is
    # named with the value and what was expected, with argparse's exit status 2, before it loads a
    # module or meshes the paper scene.
    script = Path(__file__).resolve().parents[1] / "experiments" / "benchmarks" / "interleaved_builds.py"
    done = subprocess.run([sys.executable, str(script), *arguments], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr


def test_the_pairs_ceiling_counts_every_copys_rate():
    # interleaved_ab.py --pair reads what the host gives two threads from two one-thread copies run at
    # once: one step divided ideally at the rates both copies got. Until session 37 only the first copy
    # was timed, so a host that slowed the other vCPU left the ceiling at 2x. Known by construction:
    # both copies at solo speed give 1/2; one at solo speed and one at half of it give 1 / (1 + 1/2);
    # three copies at solo speed give 1/3. A ceiling read from the first copy alone would give 1/2 for
    # the second case.
    path = Path(__file__).resolve().parents[1] / "experiments" / "benchmarks" / "interleaved_ab.py"
    spec = importlib.util.spec_from_file_location("interleaved_ab", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.copies_ceiling(10.0, [10.0, 10.0]) == pytest.approx(0.5, rel=1e-12)
    assert module.copies_ceiling(10.0, [10.0, 20.0]) == pytest.approx(1.0 / 1.5, rel=1e-12)
    assert module.copies_ceiling(10.0, [10.0, 10.0, 10.0]) == pytest.approx(1.0 / 3.0, rel=1e-12)
    assert module.copies_ceiling(10.0, [20.0, 10.0]) == module.copies_ceiling(10.0, [10.0, 20.0])


def _chunk_profile_module():
    path = Path(__file__).resolve().parents[1] / "experiments" / "benchmarks" / "chunk_profile.py"
    spec = importlib.util.spec_from_file_location("chunk_profile", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_chunk_profile_puts_each_sample_into_its_chunk_and_a_pair_chunks_into_the_simulations_thread():
    # experiments/benchmarks/chunk_profile.py sets the CPU of each function in interleaved_ab.py's
    # two-thread chunks beside the pair chunks' (docs/performance.md "Twenty-eighth part"). Its numbers
    # are only as right as its attribution: a sample belongs to the chunk whose [begin, end] holds its
    # time, none between chunks, and in a pair chunk only the process's main thread (tid == pid) is the
    # simulation's (the companion's samples there would double its work). Synthetic chunks and samples
    # whose right counts are known by construction.
    module = _chunk_profile_module()
    Chunk = module.Chunk
    chunks = [Chunk("threads=2", 10.0, 11.0, 20), Chunk("pair", 12.0, 13.0, 20), Chunk("threads=1", 14.0, 15.0, 20)]
    pid = 100
    samples = [
        (pid, pid, 10.5, "f"), (pid, 101, 10.6, "libgomp"), (pid, 101, 10.7, "f"),  # both threads of the team
        (pid, pid, 11.5, "f"),                                                        # between chunks: left out
        (pid, pid, 12.5, "g"), (pid, 102, 12.6, "g"), (pid, 102, 12.7, "g"),          # the companion's: left out
        (pid, pid, 14.0, "h"), (pid, pid, 15.0, "h"),                                 # both ends belong to the chunk
        (pid, pid, 9.0, "f"), (pid, pid, 16.0, "f"),                                  # before and after: left out
    ]
    counts = module.attribute(samples, chunks)
    assert counts["threads=2"] == {"f": 2, "libgomp": 1}
    assert counts["pair"] == {"g": 1}
    assert counts["threads=1"] == {"h": 2}
    # perf script's symbol column: libgomp as one row, arguments and the dso dropped.
    assert module.function_of("0x1f7da (/usr/lib/x86_64-linux-gnu/libgomp.so.1.0.0)") == "libgomp"
    assert module.function_of("otm::(anonymous namespace)::scatter_point (/b/_core.so)") == \
        "otm::(anonymous namespace)::scatter_point"
    assert module.function_of("otm::Simulation::update_points(double) [clone ._omp_fn.0] (/b/_core.so)") == \
        "otm::Simulation::update_points"


@pytest.mark.parametrize("marks_text, arguments, message", [
    ("threads=2 10.0 11.0 20\nbad line\n", [], "line 2: got 'bad line'; expected 'MODE BEGIN END STEPS'"),
    ("threads=2 11.0 10.0 20\n", [], "expected END > BEGIN and STEPS > 0"),
    ("threads=2 10.0 11.0 20\npair 10.5 12.0 20\n", [], "overlap"),
    ("threads=2 10.0 11.0 20\npair 12.0 13.0 20\n", ["--compare", "threads=4"],
     "--compare: got 'threads=4'; expected one of the chunks' kinds"),
    ("", [], "holds no chunk"),
])
def test_chunk_profile_refuses_marks_it_cannot_read_before_reading_the_profile(tmp_path, marks_text, arguments, message):
    # A marks file that interleaved_ab.py --marks did not write (or a kind of chunk it does not hold)
    # is named with the line or value and what was expected, before perf is run on the profile (the
    # profile here is an empty file that perf could not read).
    marks = tmp_path / "chunks.txt"
    marks.write_text(marks_text)
    profile = tmp_path / "perf.data"
    profile.write_bytes(b"")
    script = Path(__file__).resolve().parents[1] / "experiments" / "benchmarks" / "chunk_profile.py"
    done = subprocess.run([sys.executable, str(script), str(profile), str(marks), *arguments],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode != 0
    assert message in done.stderr
