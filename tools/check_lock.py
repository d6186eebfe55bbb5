"""Check that ``environment.lock`` resolves on each platform the README names (needs PyPI).

For every target it runs pip's resolver for that platform without installing anything::

    pip install --dry-run --ignore-installed --quiet --report REPORT --platform TAG ...
        --python-version 3.11.5 --implementation cp --only-binary=:all: -r environment.lock

pip evaluates environment markers for the machine it runs on, whatever ``--platform`` says (torch's
Windows wheel lists its CUDA packages under ``platform_system == "Linux"``, which is true here), so
pip runs with the target's marker variables (``MARKER_ENV``, through ``PIP_FOR_TARGET``): the
lock's own markers and those inside every package's metadata are then read as on the target.
``--only-binary=:all:`` is what pip demands with ``--platform``: a package with no wheel for the
target counts as not resolving, which is also what a student without a compiler meets.

    python tools/check_lock.py              # all three platforms
    python tools/check_lock.py linux        # one of: linux, macos, windows
    python tools/check_lock.py --report-dir DIR   # keep each pip --report JSON there

Prints one line per platform (resolves / FAILS with pip's reason) and exits 1 if any failed.
A platform whose full lock fails is tried again without ``SOURCE_BUILDS`` (pins that PyPI has only
as source for it, which pip then compiles): "resolves, building pybullet from source" means
everything else has wheels there.
This is not a test: it needs the package index.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

LOCK = Path(__file__).resolve().parent.parent / "environment.lock"
PYTHON = "3.11.5"
"""The oldest Python the lock installs on: pip reads "3.11" as 3.11.0, and some pins need 3.11.5."""

SOURCE_BUILDS = ("pybullet",)
"""Pins with wheels for Linux only: on macOS and Windows pip builds them from the sdist, which needs
a C++ compiler (Xcode command line tools; Microsoft C++ Build Tools)."""

MARKER_ENV = {
    "linux": {"sys_platform": "linux", "platform_system": "Linux", "platform_machine": "x86_64", "os_name": "posix"},
    "macos": {"sys_platform": "darwin", "platform_system": "Darwin", "platform_machine": "arm64", "os_name": "posix"},
    "windows": {"sys_platform": "win32", "platform_system": "Windows", "platform_machine": "AMD64", "os_name": "nt"},
}
"""The marker variables of each target (with CPython ``PYTHON``'s)."""

PLATFORMS = {
    "linux": ("Linux x86_64", [f"manylinux_2_{minor}_x86_64" for minor in range(34, 16, -1)]
              + ["manylinux2014_x86_64", "linux_x86_64"]),
    "macos": ("macOS arm64", [f"macosx_{major}_0_{arch}" for major in range(15, 10, -1)
                              for arch in ("arm64", "universal2")]),
    "windows": ("Windows x86_64", ["win_amd64"]),
}
"""name -> (label, pip platform tags: pip does not expand a manylinux or macOS version to the older ones
it implies, so every tag a wheel of that platform may carry is listed)."""


PIP_FOR_TARGET = """
import json, sys
from pip._vendor.packaging import markers
host, target = markers.default_environment, json.loads(sys.argv[1])
markers.default_environment = lambda: {**host(), **target}
from pip._internal.cli.main import main
sys.exit(main(sys.argv[2:]))
"""
"""pip's own entry point with its marker environment replaced by the target's."""


def resolve(name: str, tags: list[str], lock: Path, report: Path) -> subprocess.CompletedProcess:
    """Run pip's dry-run resolver for target ``name`` (wheels with ``tags``, CPython ``PYTHON``);
    the report lists what it would install."""
    env = {**MARKER_ENV[name], "python_version": PYTHON.rsplit(".", 1)[0], "python_full_version": PYTHON,
           "implementation_name": "cpython", "platform_python_implementation": "CPython"}
    cmd = [sys.executable, "-c", PIP_FOR_TARGET, json.dumps(env), "install", "--dry-run", "--ignore-installed",
           "--quiet", "--disable-pip-version-check", "--report", str(report), "--python-version", PYTHON,
           "--implementation", "cp", "--only-binary=:all:", "-r", str(lock)]
    for tag in tags:
        cmd += ["--platform", tag]
    return subprocess.run(cmd, capture_output=True, text=True)


def lock_without(lock: Path, names: tuple[str, ...]) -> str:
    """The lock's text without the pins of ``names``."""
    return "".join(line for line in lock.read_text().splitlines(keepends=True)
                   if line.split("==")[0].strip().lower() not in names)


def installed_set(report: Path) -> list[str]:
    """'name==version' of every package in a pip ``--report`` file, sorted."""
    items = json.loads(report.read_text())["install"]
    return sorted(f"{i['metadata']['name'].lower()}=={i['metadata']['version']}" for i in items)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("platforms", nargs="*", help=f"any of {', '.join(PLATFORMS)} (default: all)")
    parser.add_argument("--lock", type=Path, default=LOCK)
    parser.add_argument("--report-dir", type=Path, default=None, help="keep pip's JSON report per platform here")
    args = parser.parse_args(argv)
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = args.report_dir or Path(tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        for name in args.platforms or PLATFORMS:
            if name not in PLATFORMS:
                parser.error(f"unknown platform {name!r}; choose from {', '.join(PLATFORMS)}")
            label, tags = PLATFORMS[name]
            report = out_dir / f"{name}.json"
            for without in ((), SOURCE_BUILDS):
                filtered = Path(tmp) / f"{name}.lock"
                filtered.write_text(lock_without(args.lock, without))
                result = resolve(name, tags, filtered, report)
                if result.returncode == 0:
                    break
                reason = [line for line in result.stderr.splitlines() if line.strip()][-1]
                print(f"{label:15s} " + (f"FAILS also without {', '.join(without)}" if without else
                                         "no wheel for every pin") + f": {reason}")
            if result.returncode == 0:
                packages = installed_set(report)
                torch = next((p.split("==")[1] for p in packages if p.startswith("torch==")), "?")
                print(f"{label:15s} resolves{', building ' + ', '.join(without) + ' from source' if without else ''}: "
                      f"{len(packages)} wheels (torch {torch}, "
                      f"{sum(p.startswith(('nvidia-', 'cuda-', 'triton')) for p in packages)} CUDA/triton)")
            else:
                failed += 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
