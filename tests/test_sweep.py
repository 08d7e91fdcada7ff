"""Campaigns: sweep files are checked before anything runs, a sweep gives the same table on the
local pool and on a Ray cluster, a killed sweep resumes with only the missing runs, a failed run
is a row, and the report's intervals are Student's t."""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import shutil
import signal
import socket
import subprocess
import tempfile
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy import stats

from conftest import REPO
from excavator_campaign.report import cells, confidence_interval
from excavator_campaign.results import RunLog
from excavator_campaign.spec import SweepSpecError, combinations, load_spec, plan

SWEEP = [str(REPO / ".venv" / "bin" / "excavator-sweep")]
RAY = REPO / ".venv" / "bin" / "ray"


def sweep_file(tmp_path: Path, body: str, name: str = "sweep.yaml") -> Path:
    """A sweep file on the repository's parameters and its short mission."""
    path = tmp_path / name
    path.write_text(textwrap.dedent(f"""\
        params_files: [{REPO / 'config' / 'excavator.yaml'}]
        mission: {REPO / 'config' / 'missions' / 'short.yaml'}
        """) + textwrap.dedent(body))
    return path


SMALL = """\
    name: small
    set:
      network_emulator/channel.model: manet
    axes:
      data_rate_mbps:
        params: [network_emulator/channel.data_rate_mbps]
        values: [1.0, 11.0]
      seed:
        params: [network_emulator/channel.seed]
        range: [1, 4]
    """


def run(*args: str, timeout: float = 300, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*SWEEP, *args], capture_output=True, text=True, timeout=timeout, cwd=REPO, env=env)


# -- the sweep file ----------------------------------------------------------------------------------

@pytest.mark.parametrize("body, entry", [
    ("axes: {x: {params: [excavator_plant/arm.payload_kgs], values: [1.0]}}", "axes.x.params: excavator_plant has "
                                                                              "no parameter 'arm.payload_kgs'"),
    ("axes: {x: {params: [network_emulator/channel.data_rate], values: [1.0]}}", "axes.x.params: network_emulator has "
                                                                                 "no parameter 'channel.data_rate'"),
    ("axes: {x: {params: [crane/boom], values: [1.0]}}", "axes.x.params: unknown node 'crane'"),
    ("axes: {x: {params: [excavator_plant/arm.payload_kg], values: []}}", "axes.x.values: an axis needs a non-empty"),
    ("axes: {x: {params: [excavator_plant/arm.payload_kg], range: [5, 5]}}", "axes.x.range: [5, 5) is an empty axis"),
    ("axes: {x: {params: [excavator_plant/arm.payload_kg], uniform: [0, 800]}}", "axes.x: random draws need sample"),
    ("axes: {}", "axes: a sweep needs at least one axis"),
    ("jobs: base\naxes: {x: {params: [excavator_plant/arm.payload_kg], values: [1.0]}}", "jobs: unknown key"),
    ("set: {arm_controller/controler: rc}\naxes: {x: {params: [excavator_plant/arm.payload_kg], values: [1.0]}}",
     "set.arm_controller/controler: arm_controller has no parameter 'controler'"),
    ("axes: {video: {values: {fixed: {camera/camera.enable: true}}}}", "axes.video.values.fixed: camera has no parameter "
                                                                     "'camera.enable'"),
    ("axes: {video: {params: [camera/camera.enabled], values: {on: {camera/camera.enabled: true}}}}",
     "axes.video: an axis of named values has only values"),
    ("axes: {video: {values: {fixed: true}}}", "axes.video.values.fixed: expected a mapping of parameters"),
    ("axes: {video: {values: {on: {camera/camera.enabled: true}}}}", "axes.video.values.True: a value's name must be "
     "text, got True: quote it"),
    ("axes: {q: {values: {fifo: {network_emulator/uplink.queue_limits.fast: 3}}}}", "queue_limits.fast: 'fast' is not a "
                                                                                     "traffic class"),
])
def test_bad_sweep_file_names_the_entry(tmp_path, body, entry):
    with pytest.raises(SweepSpecError) as error:
        plan(load_spec(sweep_file(tmp_path, body)))
    assert entry in str(error.value)


def test_a_bad_value_names_the_run_and_the_parameter(tmp_path):
    path = sweep_file(tmp_path, """\
        axes:
          payload_kg:
            params: [excavator_plant/arm.payload_kg]
            values: [100.0, heavy]
        """)
    with pytest.raises(SweepSpecError) as error:
        plan(load_spec(path))
    message = str(error.value)
    assert "run 1 (payload_kg='heavy')" in message and "arm.payload_kg" in message


def test_cli_refuses_a_bad_file_with_exit_2_before_running_anything(tmp_path):
    path = sweep_file(tmp_path, """\
        axes:
          delay_s:
            params: [network_emulator/channel.delay_s]
            values: [0.01, -0.5]
        """)
    result = run(str(path), "-o", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "run 1 (delay_s=-0.5)" in result.stderr and "delay" in result.stderr
    assert not (tmp_path / "out").exists()


def test_offsets_scales_and_the_both_directions_shorthand(tmp_path):
    path = sweep_file(tmp_path, """\
        set: {network_emulator/channel.model: netem}
        axes:
          delay_s:
            params: {network_emulator/channel.delay_s: 0, network_emulator/channel.jitter_s: {scale: 0.2}}
            values: [0.1]
          seed:
            params: {network_emulator/uplink.channel.seed: 0, network_emulator/downlink.channel.seed: 1000}
            range: [3, 5]
        """)
    runs = plan(load_spec(path))
    emulator = runs[1].parameters["network_emulator"]
    assert emulator["uplink.channel.seed"] == 4 and emulator["downlink.channel.seed"] == 1004
    assert emulator["downlink.channel.delay_s"] == 0.1 and emulator["uplink.channel.jitter_s"] == pytest.approx(0.02)
    assert [r.values for r in runs] == [(("delay_s", 0.1), ("seed", 3)), (("delay_s", 0.1), ("seed", 4))]


def test_an_axis_of_named_values_sets_the_parameters_of_each(tmp_path):
    path = sweep_file(tmp_path, """\
        set: {network_emulator/channel.model: manet, network_emulator/channel.seed: 1}
        axes:
          video:
            values:
              "off": {camera/camera.enabled: false}
              adaptive: {camera/adaptation.enabled: true, camera/adaptation.latency_target_s: 0.3}
          classes:
            values:
              fifo: {network_emulator/uplink.scheduling: fifo, network_emulator/downlink.scheduling: fifo}
              priority: {network_emulator/uplink.scheduling: priority}
        """)
    runs = plan(load_spec(path))
    assert [r.values for r in runs][:2] == [(("video", "off"), ("classes", "fifo")),
                                            (("video", "off"), ("classes", "priority"))]
    camera, emulator = runs[2].parameters["camera"], runs[2].parameters["network_emulator"]
    assert camera["adaptation.latency_target_s"] == 0.3 and camera["camera.enabled"] is True    # from the file
    assert runs[0].parameters["camera"]["camera.enabled"] is False
    assert emulator["uplink.scheduling"] == "fifo" and emulator["downlink.scheduling"] == "fifo"
    assert len({r.key for r in runs}) == 4


def test_a_sample_is_reproducible_and_crossed_with_the_seeds(tmp_path):
    path = sweep_file(tmp_path, """\
        axes:
          payload_kg: {params: [excavator_plant/arm.payload_kg], uniform: [0, 800]}
          controller: {params: [arm_controller/controller], values: [ctc, rc]}
          seed: {params: [network_emulator/channel.seed], range: [1, 4]}
        sample: {runs: 5, seed: 7, cross: [seed]}
        """)
    spec = load_spec(path)
    first, second = combinations(spec), combinations(spec)
    assert first == second and len(first) == 15
    payloads = [dict(c)["payload_kg"] for c in first]
    assert all(0 <= p <= 800 for p in payloads) and len(set(payloads)) == 5
    # each drawn combination appears with every seed
    assert sorted(dict(c)["seed"] for c in first if dict(c)["payload_kg"] == payloads[0]) == [1, 2, 3]


# -- running ------------------------------------------------------------------------------------------

def _rows(folder: Path) -> list[dict]:
    return pq.read_table(folder / "results.parquet").to_pylist()


@pytest.fixture(scope="module")
def local_results(tmp_path_factory) -> Path:
    """The small sweep (2 rates x 3 seeds) on the local pool."""
    folder = tmp_path_factory.mktemp("local")
    result = run(str(sweep_file(folder, SMALL)), "-o", str(folder / "out"), "--workers", "2")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "6 runs of the base job over data_rate_mbps, seed; 0 done before, 6 to run, on the local pool, 2 workers" \
        in result.stdout
    assert "ETA" in result.stderr
    return folder / "out"


def test_local_pool_table(local_results):
    rows = _rows(local_results)
    assert [r["run"] for r in rows] == list(range(6))
    assert [(r["data_rate_mbps"], r["seed"]) for r in rows] == [(rate, s) for rate in (1.0, 11.0) for s in (1, 2, 3)]
    assert all(r["status"] == "ok" and r["base_state"] == "done" for r in rows)
    assert all(0 < r["error_mean_m"] < r["error_max_m"] < 0.25 for r in rows)
    assert all(r["odom_sent"] > 100 and 0 <= r["odom_loss_pct"] < 100 for r in rows)
    # the 1 Mbps network is slower than the 11 Mbps one in every seed
    assert all(slow["odom_delay_p50_ms"] > fast["odom_delay_p50_ms"] for slow, fast in zip(rows[:3], rows[3:]))
    csv_lines = (local_results / "results.csv").read_text().splitlines()
    assert csv_lines[0].startswith("run,key,data_rate_mbps,seed,status,error,") and len(csv_lines) == 7


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class RayHead:
    address: str
    client_env: dict[str, str]          # what a driver needs to join: the cluster's token


@pytest.fixture(scope="module")
def ray_head():
    """A Ray cluster of this machine (a head node with 2 CPUs) with token authentication (Ray's
    default) and a token of its own, not the user's ``~/.ray/auth_token``; stopped with its
    processes."""
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")          # short: Ray's socket paths must fit 107 bytes
    token = Path(temp) / "auth_token"
    token.write_text(secrets.token_hex(32))
    token.chmod(0o600)
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")} | \
        {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token)}
    head = subprocess.Popen([str(RAY), "start", "--head", "--block", "--port", str(port), "--num-cpus", "2",
                             "--include-dashboard", "false", "--disable-usage-stats", "--temp-dir", temp],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            env=env)
    try:
        lines = []
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            line = head.stdout.readline()
            lines.append(line)
            if "will now block" in line or head.poll() is not None:
                break
        assert head.poll() is None, "".join(lines)
        yield RayHead(f"127.0.0.1:{port}", env)
    finally:
        with contextlib.suppress(ProcessLookupError):   # it may have ended by itself (a refused start)
            os.killpg(head.pid, signal.SIGTERM)
        try:
            head.wait(2)
        except subprocess.TimeoutExpired:
            pass
        with contextlib.suppress(ProcessLookupError):   # what the graceful stop left (its group: only Ray's)
            os.killpg(head.pid, signal.SIGKILL)
        head.wait(10)
        shutil.rmtree(temp, ignore_errors=True)


def test_ray_cluster_gives_the_same_table(tmp_path, local_results, ray_head):
    result = run(str(sweep_file(tmp_path, SMALL)), "-o", str(tmp_path / "out"), "--ray", ray_head.address,
                 env=ray_head.client_env)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"on the Ray cluster {ray_head.address}, 2 CPUs" in result.stdout
    assert (tmp_path / "out" / "results.csv").read_bytes() == (local_results / "results.csv").read_bytes()
    assert json.dumps(_rows(tmp_path / "out")) == json.dumps(_rows(local_results))     # NaN-aware


def test_a_driver_without_the_clusters_token_is_refused_and_runs_nothing(tmp_path, ray_head):
    wrong = tmp_path / "wrong_token"
    wrong.write_text(secrets.token_hex(32))
    result = run(str(sweep_file(tmp_path, SMALL)), "-o", str(tmp_path / "out"), "--ray", ray_head.address,
                 env=ray_head.client_env | {"RAY_AUTH_TOKEN_PATH": str(wrong)})
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Authentication token is missing or incorrect" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "out" / "runs.jsonl").exists()


def test_killed_sweep_resumes_with_only_the_missing_runs(tmp_path, local_results):
    spec = sweep_file(tmp_path, SMALL)
    out = tmp_path / "out"
    sweep = subprocess.Popen([*SWEEP, str(spec), "-o", str(out), "--workers", "1"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=REPO)
    log = out / "runs.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (not log.exists() or len(log.read_text().splitlines()) < 2):
        time.sleep(0.05)
    sweep.send_signal(signal.SIGTERM)
    _, err = sweep.communicate(timeout=60)
    assert sweep.returncode == 130, err
    assert "interrupted: re-run the same command" in err
    finished = len(log.read_text().splitlines())
    assert 2 <= finished < 6
    result = run(str(spec), "-o", str(out), "--workers", "2")
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"{finished} done before, {6 - finished} to run" in result.stdout
    keys = [json.loads(line)["key"] for line in log.read_text().splitlines()]
    assert len(keys) == 6 == len(set(keys)), "a run that was done ran again"
    assert (out / "results.csv").read_bytes() == (local_results / "results.csv").read_bytes()


def test_a_failed_run_is_a_row_and_is_retried_and_bags_are_kept(tmp_path):
    garbage = tmp_path / "garbage.csv"
    garbage.write_text("not,a,trace\n")
    spec = sweep_file(tmp_path, f"""\
        max_duration_s: 20
        set:
          network_emulator/channel.trace_file: {garbage}
        axes:
          model:
            params: [network_emulator/uplink.channel.model]
            values: [ideal, trace, netem]
        """)
    out = tmp_path / "out"
    first = run(str(spec), "-o", str(out), "--workers", "2", "--bags")
    assert first.returncode == 1, first.stdout + first.stderr
    assert sorted(p.name for p in (out / "bags").iterdir() if (p / "metadata.yaml").exists()) == ["run-0000", "run-0002"]
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert "TraceError" in rows[1]["error"] and "expected a header" in rows[1]["error"]
    assert rows[1]["error_mean_m"] is None           # a failed run has no metrics
    assert rows[0]["base_state"] == rows[2]["base_state"] == "done"
    second = run(str(spec), "-o", str(out), "--workers", "2")
    assert "2 done before, 1 to run (1 failed before: retried)" in second.stdout
    assert second.returncode == 1 and len(RunLog(out).rows) == 3


# -- the report ------------------------------------------------------------------------------------------

def test_confidence_interval_is_students_t():
    values = [1.0, 2.0, 4.0, 7.0]
    mean, low, high, std = confidence_interval(values)
    expected = stats.t.interval(0.95, len(values) - 1, loc=np.mean(values), scale=stats.sem(values))
    assert mean == pytest.approx(3.5) and (low, high) == pytest.approx(expected)
    assert std == pytest.approx(np.std(values, ddof=1))
    assert all(math.isnan(v) for v in confidence_interval([2.0])[1:])


def test_bootstrap_interval_stays_inside_heavy_tailed_data():
    losses = [0.0] * 25 + [2.0, 3.0, 20.0, 35.0, 50.0]        # per-seed loss [%]: mostly none, a few bad seeds
    mean, low, high, _ = confidence_interval(losses)
    assert low < 0.0 < mean < high                              # Student's t reaches below zero
    b_mean, b_low, b_high, _ = confidence_interval(losses, interval="bootstrap")
    assert b_mean == mean and 0.0 <= b_low < mean < b_high <= 50.0
    assert confidence_interval(losses, interval="bootstrap") == (b_mean, b_low, b_high, _)    # the same every time


def test_cells_pool_the_seeds_and_count_failures():
    rows = [{"rate": r, "engine": e, "seed": s, "status": "ok", "err": r * 10 + s + (100 if e == "ns3" else 0)}
            for r in (1, 11) for e in ("manet", "ns3") for s in (1, 2, 3)]
    rows.append({"rate": 1, "engine": "manet", "seed": 4, "status": "failed", "err": None})
    table = cells(rows, "err", "rate", "engine")
    assert [(c.x, c.by, c.n, c.failed) for c in table] == [(1, "manet", 3, 1), (11, "manet", 3, 0),
                                                           (1, "ns3", 3, 0), (11, "ns3", 3, 0)]
    assert [c.mean for c in table] == [12.0, 112.0, 112.0, 212.0]


def test_report_writes_table_and_plot(local_results, tmp_path):
    result = subprocess.run([*SWEEP, "report", str(local_results), "--metric", "error_mean_m", "--metric",
                             "odom_delay_p50_ms", "-o", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    text = (tmp_path / "report.md").read_text()
    assert "### odom_delay_p50_ms against data_rate_mbps" in text and "over seed" in text
    assert text.count("(3)") == 4                    # 2 metrics x 2 rates, 3 seeds each
    for name in ("error_mean_m_vs_data_rate_mbps.png", "odom_delay_p50_ms_vs_data_rate_mbps.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = subprocess.run([*SWEEP, "report", str(local_results), "--metric", "nonsense"], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and "no column 'nonsense'" in bad.stderr
