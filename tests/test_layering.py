"""The layers hold: every module of the pure packages imports with rclpy and every ROS message
package blocked, and no ROS adapter is imported by a pure module."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from conftest import REPO

PURE = ("excavator_common", "excavator_plant", "excavator_camera", "excavator_base_control", "excavator_arm_control",
        "network_emulator", "excavator_sides", "excavator_bags", "excavator_batch", "excavator_campaign",
        "operator_console", "excavator_results")

BLOCKED_IMPORT = textwrap.dedent("""
    import importlib, importlib.abc, pkgutil, sys

    class Blocked(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            root = name.split(".")[0]
            if root in ("rclpy", "rosidl_runtime_py", "rcl_interfaces", "builtin_interfaces", "rosgraph_msgs") \\
                    or root.endswith("_msgs"):
                raise ImportError(f"{name} is blocked: pure modules must not import ROS")
            return None

    sys.meta_path.insert(0, Blocked())
    imported = 0
    for package in sys.argv[1:]:
        module = importlib.import_module(package)
        for info in pkgutil.walk_packages(module.__path__, package + "."):
            importlib.import_module(info.name)
            imported += 1
    print(imported)
""")


def test_pure_packages_import_without_ros():
    result = subprocess.run([sys.executable, "-c", BLOCKED_IMPORT, *PURE], capture_output=True, text=True,
                            cwd=REPO, timeout=300)
    assert result.returncode == 0, result.stderr
    assert int(result.stdout) > 50, "the pure packages should hold most of the code"


def test_the_block_catches_a_ros_import():
    result = subprocess.run([sys.executable, "-c", BLOCKED_IMPORT, "excavator_ros"], capture_output=True, text=True,
                            cwd=REPO, timeout=300)
    assert result.returncode != 0 and "is blocked" in result.stderr
