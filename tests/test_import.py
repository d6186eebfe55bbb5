"""Importing the kit prints nothing: pybullet's build banner would be a red stderr box in every notebook."""
import subprocess
import sys


def _stderr_of(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stderr


def test_importing_the_simulator_prints_nothing():
    assert _stderr_of("import gem_lite.sim.env, gem_lite.viz.playground") == ""


def test_pybullet_alone_prints_its_banner():
    """Control: without the kit's quiet import the banner is there, so the test above can fail."""
    assert "pybullet build time" in _stderr_of("import pybullet")
