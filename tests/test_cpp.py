"""Drives the C++ unit tests (GoogleTest through ctest) from pytest, so one command runs all tests.

Skipped, with the reason, when GoogleTest is not installed (Debian: libgtest-dev); CI installs it.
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


@pytest.mark.skipif(not _gtest_available(), reason="GoogleTest (libgtest-dev) not installed")
def test_core_unit_tests_pass(tmp_path_factory):
    build = Path(os.environ.get("OTM_CTEST_BUILD", ROOT / "build" / "ctest"))
    cmake = shutil.which("cmake") or "cmake"
    gen = ["-G", "Ninja"] if shutil.which("ninja") else []
    subprocess.run([cmake, "-S", str(ROOT), "-B", str(build), "-DOTM_BUILD_TESTS=ON",
                    f"-DPython_EXECUTABLE={sys.executable}", *gen], check=True, capture_output=True, text=True)
    subprocess.run([cmake, "--build", str(build), "-j", "2"], check=True, capture_output=True, text=True)
    result = subprocess.run(["ctest", "--test-dir", str(build), "--output-on-failure"], capture_output=True, text=True)
    print(result.stdout[-5000:])
    assert result.returncode == 0, result.stdout[-5000:] + result.stderr[-2000:]
    assert "tests passed" in result.stdout
