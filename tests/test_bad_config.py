"""Bad parameter files and command-line arguments: a clear error naming the field, exit code 2
(which the launch scripts do not treat as a crash to restart), never a traceback."""

from __future__ import annotations

import subprocess

import pytest

from stack import REPO, isolated_env

pytestmark = pytest.mark.integration
BIN = REPO / ".venv" / "bin"


@pytest.mark.parametrize("executable, overlay, names", [
    ("excavator-velocity-controller", "velocity_controller:\n  ros__parameters:\n    loop: {resume_policy: sometimes}\n",
     "resume_policy"),
    ("excavator-velocity-controller", "velocity_controller:\n  ros__parameters:\n    loop: {watchdog_timeout_s: fast}\n",
     "loop.watchdog_timeout_s"),
    ("excavator-velocity-controller", "velocity_controller:\n  ros__parameters:\n    loop: {resume_policy: [unclosed\n",
     "Couldn't parse params file"),
    ("excavator-plant", "excavator_plant:\n  ros__parameters:\n    plant: {integration_step_s: -0.001}\n",
     "integration_step_s"),
    ("excavator-position-controller", "position_controller:\n  ros__parameters:\n    mission: {comm_loss_abort_s: -1.0}\n",
     "comm_loss_abort_s"),
    ("excavator-network-emulator", "network_emulator:\n  ros__parameters:\n    uplink:\n      channel: {model: bogus}\n",
     "unknown channel model 'bogus'"),
    ("excavator-network-emulator",
     "network_emulator:\n  ros__parameters:\n    uplink:\n      channel: {model: manet, data_rate_mbps: 3.0}\n",
     "data_rate_mbps"),
    ("excavator-arm-controller", "arm_controller:\n  ros__parameters:\n    controller: pid\n", "controller must be one of"),
    ("excavator-camera", "camera:\n  ros__parameters:\n    camera: {rate_hz: 100.0}\n", "rate_hz must be in (0, 60]"),
    ("excavator-camera", "camera:\n  ros__parameters:\n    camera: {width_px: 5000}\n", "width_px must be an integer"),
])
def test_nodes_refuse_bad_parameter_files(tmp_path, executable, overlay, names):
    bad = tmp_path / "bad.yaml"
    bad.write_text(overlay)
    result = subprocess.run([str(BIN / executable), "--ros-args", "--params-file", str(REPO / "config" / "excavator.yaml"),
                             "--params-file", str(bad)], env=isolated_env(tmp_path), capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2, result.stderr
    assert names in result.stderr and "Traceback" not in result.stderr, result.stderr


@pytest.mark.parametrize("command, text", [
    (["scripts/network", "--link-qos", "fast"], "--link-qos must be 'reliable' or 'wireless'"),
    (["scripts/machine", "--params-file", "/nonexistent.yaml"], "--params-file needs an existing file"),
    (["scripts/demo", "--mission", "/nonexistent.yaml"], "mission file '/nonexistent.yaml' not found"),
    ([".venv/bin/excavator-bag", "record", "--max-file-size", "-5"], "must be >= 0"),
    ([".venv/bin/excavator-bag", "play", "/nonexistent"], "does not exist"),
    ([".venv/bin/excavator-data-rates", "--rates", "3"], "not 802.11b data rates"),
])
def test_bad_command_lines_are_refused_by_name(tmp_path, command, text):
    result = subprocess.run([str(REPO / command[0]), *command[1:]], env=isolated_env(tmp_path), capture_output=True,
                            text=True, timeout=120, cwd=REPO)
    assert result.returncode == 2, result.stdout + result.stderr
    assert text in result.stderr and "Traceback" not in result.stderr, result.stderr


def test_a_camera_whose_renderer_cannot_start_refuses_to_start_naming_it(tmp_path):
    blocked = tmp_path / "blocked"
    (blocked / "vtk").mkdir(parents=True)
    (blocked / "vtk" / "__init__.py").write_text("raise ImportError('VTK is not installed here')\n")
    overlay = tmp_path / "vtk.yaml"
    overlay.write_text("camera:\n  ros__parameters:\n    camera: {renderer: vtk}\n")
    env = isolated_env(tmp_path) | {"PYTHONPATH": str(blocked)}
    result = subprocess.run([str(BIN / "excavator-camera"), "--ros-args", "--params-file", str(overlay)], env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert "camera renderer 'vtk' cannot start: VTK is not installed here" in result.stderr
    assert "Traceback" not in result.stderr


def test_batch_refuses_a_bad_parameter_file_naming_it(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("velocity_controller:\n  ros__parameters:\n    loop:\n      torque_limit_nm: -2.0\n")
    result = subprocess.run([str(BIN / "excavator-batch"), "--params-file", str(REPO / "config" / "excavator.yaml"),
                             "--params-file", str(bad)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "torque_limit_nm" in result.stderr and "Traceback" not in result.stderr


def test_an_unknown_realtime_mode_is_refused_by_name(tmp_path):
    env = isolated_env(tmp_path) | {"EXCAVATOR_REALTIME": "always"}
    result = subprocess.run([str(BIN / "excavator-network-emulator")], env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert "EXCAVATOR_REALTIME must be one of ['on', 'off'], got 'always'" in result.stderr
