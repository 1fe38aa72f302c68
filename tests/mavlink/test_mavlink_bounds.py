"""``evade mavlink`` and ``evade sitl`` end in bounded time with the right exit code.

* ``--duration`` bounds the whole run's wall time: a cold compile (minutes on a fresh
  numba cache) and the wait for an autopilot that never answers included; with no
  autopilot heard the run ends with one ``error: no autopilot answered within
  --duration ...`` line and exit code 3, after writing its logs and its summary.
* Ctrl-C (SIGINT) exits 130, after the logs (companion.tlog, steps.parquet,
  companion.log; the SITL's truth.parquet) are written, even during the compilation.
* Numbers out of range (rates, baud, ages, counts, the origin's altitude) are one-line
  errors with exit code 2.

Each subprocess is given a wall-clock limit; a run that overstays it fails the test.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

GRACE = 5.0  # s a run may take beyond its --duration (interpreter start, imports, exit)


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory):
    """The companion's and the SITL's kernels in the numba cache (minutes if it is cold,
    seconds if not), so that a subprocess loads rather than compiles them.

    The companion's are those its own warm-up compiles, so the fixture runs the very
    command the tests run, until it says it is running (its warm-up is over), then
    stops it; the SITL's come from a lock-step flight."""
    from evade.mavlink.loopback import fly_lockstep
    from evade.sim import builtin_scenario

    fly_lockstep(builtin_scenario("head-on"), max_periods=3)
    out = tmp_path_factory.mktemp("warm-companion")
    process = subprocess.Popen(
        _evade("mavlink", "--connect", f"udpin:127.0.0.1:{_free_port()}", "--duration",
               "1500", "--out", str(out)),
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        preexec_fn=_sigint_default)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in process.stderr],
                     daemon=True).start()
    deadline = time.monotonic() + 1500.0
    try:
        while time.monotonic() < deadline:
            try:
                line = lines.get(timeout=1.0)
            except queue.Empty:
                if process.poll() is not None:
                    break
                continue
            if "running; Ctrl-C to stop" in line:
                break
        else:
            pytest.fail("the companion's warm-up did not end within 1500 s")
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _free_port(kind=socket.SOCK_DGRAM) -> int:
    probe = socket.socket(socket.AF_INET, kind)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    return port


def _evade(*args) -> list[str]:
    return [sys.executable, "-m", "evade", *args]


def _sigint_default():  # a child of a shell's background job inherits SIGINT ignored
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _run(args, limit: float, env=None):
    """Run ``evade ARGS``; (completed process, wall time). Fails if it lasts beyond
    ``limit`` seconds."""
    started = time.monotonic()
    try:
        proc = subprocess.run(_evade(*args), capture_output=True, text=True, timeout=limit,
                              env=env)
    except subprocess.TimeoutExpired:
        pytest.fail(f"evade {' '.join(args)} still running after {limit:.0f} s")
    return proc, time.monotonic() - started


def _cold_env(tmp_path) -> dict:
    """The environment with an empty numba cache: everything compiles from scratch."""
    return {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cold-numba-cache")}


def _last_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines, "nothing on stderr"
    assert "Traceback" not in err, err
    return lines[-1]


def _logs_written(folder, names=("companion.tlog", "steps.parquet", "companion.log")):
    for name in names:
        assert (folder / name).is_file(), f"{name} missing in {folder}"


# --------------------------------------------------------------------------------------
# --duration bounds the whole run


def test_duration_bounds_the_wait_for_an_autopilot_that_never_answers(tmp_path, warm_cache):
    """Nothing on the other end: the companion listens, commands nothing, and ends at
    --duration with exit 3, its summary (JSON on stdout) and its logs."""
    duration = 8.0  # the cache's load (about 1.5 s idle, more on a busy machine) fits
    out = tmp_path / "out"
    proc, _ = _run(["mavlink", "--connect", f"udpin:127.0.0.1:{_free_port()}",
                    "--duration", str(duration), "--json", "--out", str(out)],
                   limit=duration + GRACE)
    assert proc.returncode == 3, proc.stderr
    line = _last_line(proc.stderr)
    assert line.startswith("error: no autopilot answered within --duration 8 s"), line
    assert "no HEARTBEAT from system 1 component 1" in line, line
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["autopilot_heard"] is False and summary["ended_by"] == "duration"
    assert summary["compiled"] is True and summary["timing"]["periods"] >= 1
    assert summary["phase"] == "STARTING" and summary["setpoints_sent"] == 0
    assert summary["min_separation_m"] is None and summary["collision"] is None
    assert summary["interrupted"] is False
    for key in ("deadline_misses", "setpoints_sent", "handback_s", "min_separation_m",
                "collision", "timing", "files"):
        assert key in summary
    _logs_written(out)


def test_duration_bounds_a_cold_compile(tmp_path):
    """An empty numba cache compiles for minutes: --duration 2 still ends the run within
    a few seconds, saying that the planner was still compiling (exit 3)."""
    duration = 2.0
    out = tmp_path / "out"
    proc, _ = _run(["mavlink", "--connect", f"udpin:127.0.0.1:{_free_port()}",
                    "--duration", str(duration), "--out", str(out)],
                   limit=duration + GRACE, env=_cold_env(tmp_path))
    assert proc.returncode == 3, proc.stderr
    line = _last_line(proc.stderr)
    assert line.startswith("error: no autopilot answered within --duration 2 s"), line
    assert "still compiling" in line, line
    _logs_written(out)


def test_run_companion_counts_the_duration_from_started(tmp_path, monkeypatch):
    """The library's duration runs from ``started``: a run whose time is already over
    ends at once, before its first period."""
    from evade.mavlink.companion import Companion
    from evade.mavlink.link import MemoryPipe
    from evade.mavlink.run import run_companion
    from evade.sim import builtin_scenario

    monkeypatch.setattr(Companion, "warm_up", lambda self: None)
    pipe = MemoryPipe()
    began = time.monotonic()
    summary = run_companion(builtin_scenario("head-on"), "memory:b", transport=pipe.b,
                            out_dir=tmp_path, duration=1.0, started=began - 10.0)
    assert time.monotonic() - began < 5.0
    assert summary["ended_by"] == "duration" and summary["timing"]["periods"] == 0
    assert summary["autopilot_heard"] is False
    _logs_written(tmp_path)


def test_a_slow_warm_up_does_not_outlast_the_duration(tmp_path, monkeypatch):
    """The compilation runs in a worker thread: a warm-up that would take a minute does
    not hold the run past its duration."""
    from evade.mavlink import run as run_module
    from evade.mavlink.companion import Companion
    from evade.mavlink.link import MemoryPipe
    from evade.sim import builtin_scenario

    release = threading.Event()
    monkeypatch.setattr(Companion, "warm_up", lambda self: release.wait(60))
    began = time.monotonic()
    try:
        summary = run_module.run_companion(builtin_scenario("head-on"), "memory:b",
                                           transport=MemoryPipe().b, out_dir=tmp_path,
                                           duration=1.0)
        assert time.monotonic() - began < 1.0 + GRACE
        assert run_module.compiling()
    finally:
        release.set()
    assert summary["compiled"] is False and summary["ended_by"] == "duration"
    for _ in range(50):
        if not run_module.compiling():
            break
        time.sleep(0.05)
    assert not run_module.compiling()


def test_a_refused_tcp_connection_names_the_option(tmp_path):
    """A refused TCP connection: one line naming --connect, exit 2, within the duration."""
    port = _free_port(socket.SOCK_STREAM)
    proc, _ = _run(["mavlink", "--connect", f"tcp:127.0.0.1:{port}", "--duration", "2",
                    "--out", str(tmp_path / "out")], limit=2.0 + GRACE)
    assert proc.returncode == 2, proc.stderr
    line = _last_line(proc.stderr)
    assert line.startswith("error: --connect: tcp:127.0.0.1:") and "cannot connect" in line, \
        line
    assert "sleeping" not in proc.stdout  # pymavlink's retry notes stay off stdout


def test_the_tcp_connect_timeout_is_bounded(monkeypatch):
    """A TCP peer that never answers the connection (a black hole): the opening gives up
    within the timeout, naming --connect."""
    from evade.errors import ConfigError
    from evade.mavlink import link

    attempts = []

    def connect(self, address):
        attempts.append(self.gettimeout())
        time.sleep(self.gettimeout() or 0.0)
        raise TimeoutError("timed out")

    monkeypatch.setattr(socket.socket, "connect", connect)
    began = time.monotonic()
    with pytest.raises(ConfigError, match="--connect.*no answer within 1.5 s"):
        link.open_transport("tcp:192.0.2.1:5760", timeout=1.5)
    assert time.monotonic() - began < 1.5 + 1.0
    assert attempts and all(t is not None and t <= 1.5 for t in attempts)
    assert socket.getdefaulttimeout() is None


# --------------------------------------------------------------------------------------
# Ctrl-C exits 130


def _interrupt_after(args, marker: str, limit: float, env=None, settle: float = 0.0):
    """Start ``evade ARGS``, send SIGINT once ``marker`` is on its stderr (and ``settle``
    s more); (return code, stdout, stderr)."""
    proc = subprocess.Popen(_evade(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, preexec_fn=_sigint_default)
    lines: queue.Queue = queue.Queue()
    err: list[str] = []

    def read():
        for line in proc.stderr:
            err.append(line)
            lines.put(line)
        lines.put(None)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    deadline = time.monotonic() + limit
    try:
        while True:
            try:
                line = lines.get(timeout=max(deadline - time.monotonic(), 0.01))
            except queue.Empty:
                pytest.fail(f"no {marker!r} within {limit:.0f} s: {''.join(err)}")
            if line is None:
                pytest.fail(f"ended before {marker!r}: {''.join(err)}")
            if marker in line:
                break
        time.sleep(settle)
        proc.send_signal(signal.SIGINT)
        try:
            out = proc.stdout.read() if proc.wait(timeout=GRACE + 5) is not None else ""
        except subprocess.TimeoutExpired:
            pytest.fail("still running 10 s after SIGINT")
        reader.join(5)
        return proc.returncode, out, "".join(err)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_ctrl_c_exits_130_after_writing_the_logs(tmp_path, warm_cache):
    out = tmp_path / "out"
    code, stdout, err = _interrupt_after(
        ["mavlink", "--connect", f"udpin:127.0.0.1:{_free_port()}", "--json", "--out",
         str(out)], "Ctrl-C to stop", limit=120, settle=0.5)
    assert code == 130, err
    assert _last_line(err) == "error: interrupted", err
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["interrupted"] is True and summary["ended_by"] == "interrupted"
    assert summary["timing"]["periods"] >= 1
    _logs_written(out)


def test_ctrl_c_while_compiling_exits_130(tmp_path):
    """Ctrl-C during a cold compile ends the run at once (it used to be lost in LLVM's
    callbacks, or to end with exit 0)."""
    out = tmp_path / "out"
    code, _, err = _interrupt_after(
        ["mavlink", "--connect", f"udpin:127.0.0.1:{_free_port()}", "--out", str(out), "-v"],
        "warm-up: compiling", limit=60, env=_cold_env(tmp_path), settle=1.0)
    assert code == 130, err
    assert _last_line(err) == "error: interrupted", err
    _logs_written(out)


def test_sitl_ctrl_c_exits_130_after_writing_the_truth(tmp_path, warm_cache):
    out = tmp_path / "sitl"
    code, stdout, err = _interrupt_after(
        ["sitl", "--connect", f"udpout:127.0.0.1:{_free_port()}", "--no-wait", "--json",
         "--out", str(out)], "evade sitl", limit=120, settle=2.0)
    assert code == 130, err
    assert _last_line(err) == "error: interrupted", err
    assert json.loads(stdout.strip().splitlines()[-1])["interrupted"] is True
    _logs_written(out, ("sitl.tlog", "truth.parquet", "sitl.log"))


# numbers out of range (one line, exit 2): tests/mavlink/test_mavlink_cli.py


def test_bounds_at_the_api():
    from evade.errors import ConfigError
    from evade.mavlink import CompanionSettings, SitlSettings
    from evade.mavlink.link import check_baud

    for rate in (0.01, 25.0, 400.0):
        SitlSettings(telemetry_hz=rate).validated()
    for name in ("telemetry_hz", "global_hz", "adsb_hz"):
        with pytest.raises(ConfigError, match=name):
            SitlSettings(**{name: 1e9}).validated()
    for baud in (50, 57600, 115200, 921600, 4_000_000):
        assert check_baud(baud) == baud
    for baud in (0, 49, 4_000_001, True, 115200.0):
        with pytest.raises(ConfigError, match="--baud"):
            check_baud(baud)
    CompanionSettings(max_aircraft=64, max_messages=10_000, state_max_age_s=10.0,
                      traffic_max_age_s=60.0).validated(0.04)
    for field, value in (("max_aircraft", 65), ("max_messages", 10_001),
                         ("state_max_age_s", 10.5), ("traffic_max_age_s", 61.0),
                         ("miss_limit", True)):
        with pytest.raises(ConfigError, match=field):
            CompanionSettings(**{field: value}).validated(0.04)
