"""Drives the C++ unit tests (GoogleTest through ctest) from pytest, so one command runs all tests.

Skipped, with the reason, when GoogleTest is not installed (Debian: libgtest-dev); CI installs it.
The same suite also runs once more built with AddressSanitizer and UndefinedBehaviorSanitizer, as
one process: ctest runs each test alone, so state one test leaves behind for the next (an
uninitialised array copied, session 27's LME bug) shows only there, and the sanitizers turn reads
out of bounds, use after free and undefined arithmetic into failures instead of silent wrong bits.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _gtest_available() -> bool:
    return any(Path(p).exists() for p in ("/usr/lib/x86_64-linux-gnu/libgtest.a", "/usr/lib/aarch64-linux-gnu/libgtest.a",
                                           "/usr/lib/libgtest.a", "/usr/local/lib/libgtest.a", "/usr/src/googletest"))


def _build_tests(build: Path, *extra: str) -> None:
    cmake = shutil.which("cmake") or "cmake"
    gen = ["-G", "Ninja"] if shutil.which("ninja") else []
    subprocess.run([cmake, "-S", str(ROOT), "-B", str(build), "-DOTM_BUILD_TESTS=ON",
                    f"-DPython_EXECUTABLE={sys.executable}", *gen, *extra], check=True, capture_output=True, text=True)
    subprocess.run([cmake, "--build", str(build), "-j", "2"], check=True, capture_output=True, text=True)


@pytest.mark.skipif(not _gtest_available(), reason="GoogleTest (libgtest-dev) not installed")
def test_core_unit_tests_pass():
    build = Path(os.environ.get("OTM_CTEST_BUILD", ROOT / "build" / "ctest"))
    _build_tests(build)
    result = subprocess.run(["ctest", "--test-dir", str(build), "--output-on-failure"], capture_output=True, text=True)
    print(result.stdout[-5000:])
    assert result.returncode == 0, result.stdout[-5000:] + result.stderr[-2000:]
    assert "tests passed" in result.stdout


SANITIZE = "-fsanitize=address,undefined"


@pytest.mark.skipif(not _gtest_available(), reason="GoogleTest (libgtest-dev) not installed")
def test_core_unit_tests_clean_under_sanitizers():
    build = Path(os.environ.get("OTM_SANITIZE_BUILD", ROOT / "build" / "ctest-sanitize"))
    # -O1: the sanitizers' own advice (fast enough, frames still readable); undefined behaviour stops
    # the run (no recover), as AddressSanitizer does by default, so any report fails the test.
    _build_tests(build, "-DCMAKE_BUILD_TYPE=Debug",
                 f"-DCMAKE_CXX_FLAGS=-O1 -g {SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=undefined",
                 f"-DCMAKE_EXE_LINKER_FLAGS={SANITIZE}")
    binary = build / "core" / "otmcore_tests"
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0", UBSAN_OPTIONS="print_stacktrace=1")
    result = subprocess.run([str(binary)], capture_output=True, text=True, env=env)
    report = result.stdout[-3000:] + result.stderr[-5000:]
    assert result.returncode == 0, report
    assert "runtime error" not in result.stderr and "AddressSanitizer" not in result.stderr, report
    assert "[  PASSED  ]" in result.stdout, report
