"""The real-time loops behind ``evade mavlink`` and ``evade sitl``.

Both run one period of the scenario's ``dt`` at a time on the wall clock
(:class:`~evade.mavlink.realtime.PeriodicScheduler`), after compiling (or loading from
the cache) every kernel they use, so that no period pays for a compilation. Each writes,
when given a folder: ``<name>.tlog`` (every MAVLink message in and out),
``<name>.log`` (the event log), and a Parquet record (``steps.parquet``, one row per
companion period; ``truth.parquet``, the SITL's truth). Both end on ``stop`` (a
``threading.Event``), Ctrl-C or SIGTERM (the logs are still written and the summary
returned, with ``interrupted`` true); the companion also when the simulated autopilot
announces the end of its run (``EV_END``), or once ``duration`` seconds of wall time
have passed since ``started``, whatever it was doing: compiling, opening a TCP
connection, waiting for the autopilot's first HEARTBEAT or flying (the summary's
``autopilot_heard`` then tells whether the autopilot ever answered); the SITL when it
has flown the scenario.

The compilation runs in a worker thread (:func:`warm_up`) while the calling thread
waits for it, so that Ctrl-C and the duration end the run at once rather than after
minutes of a cold compile (a signal that lands inside LLVM's callbacks is otherwise
lost). If the run ends before the compilation does, :func:`compiling` stays true: the
process should then end with ``os._exit`` (the command line does) rather than tear the
interpreter down under a running compiler.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from pathlib import Path

from ..errors import ConfigError
from .companion import STEP_COLUMNS, Companion, CompanionSettings
from .link import Link, open_transport
from .logs import StepLog, TlogWriter
from .realtime import PeriodicScheduler
from .sitl import SimulatedAutopilot, SitlSettings

logger = logging.getLogger("evade.mavlink")


_warm_ups: list[threading.Thread] = []


def compiling() -> bool:
    """True while a :func:`warm_up` thread is still compiling (module doc)."""
    return any(thread.is_alive() for thread in _warm_ups)


def warm_up(work, deadline: float | None = None, poll: float = 0.25) -> bool:
    """Run ``work()`` (the compilation) in a daemon thread and wait for it.

    Returns True once ``work`` has returned (re-raising what it raised), False when
    the monotonic clock reaches ``deadline`` first (the thread goes on: see
    :func:`compiling`). ``KeyboardInterrupt`` reaches the caller at once (the waiting is
    done in ``poll`` s slices).
    """
    failure: list[BaseException] = []

    def target():
        try:
            work()
        except BaseException as error:  # noqa: BLE001 - handed to the waiting thread
            failure.append(error)

    thread = threading.Thread(target=target, name="evade-warm-up", daemon=True)
    _warm_ups[:] = [t for t in _warm_ups if t.is_alive()]
    _warm_ups.append(thread)
    thread.start()
    while thread.is_alive():
        wait = poll if deadline is None else min(poll, deadline - time.monotonic())
        if wait <= 0:
            return False
        thread.join(wait)
    if failure:
        raise failure[0]
    return True


def _remaining(deadline: float | None) -> float | None:
    return None if deadline is None else max(deadline - time.monotonic(), 0.0)


def _file_log(folder: Path | None, name: str):
    if folder is None:
        return None
    handler = logging.FileHandler(folder / f"{name}.log", mode="w")
    handler.setLevel(logging.INFO)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s %(message)s"))
    root = logging.getLogger("evade.mavlink")
    root.addHandler(handler)
    if root.level == logging.NOTSET or root.level > logging.INFO:
        root.setLevel(logging.INFO)
    return handler


def _close_file_log(handler) -> None:
    if handler is not None:
        logging.getLogger("evade.mavlink").removeHandler(handler)
        handler.close()


def run_companion(scenario, url: str, settings: CompanionSettings | None = None, *,
                  out_dir=None, duration: float | None = None, baud: int = 115200,
                  stop=None, transport=None, on_ready=None,
                  started: float | None = None) -> dict:
    """Run the companion in real time against the autopilot at ``url`` (module doc).

    Parameters
    ----------
    scenario : evade.sim.Scenario
    url : str, the MAVLink connection (:func:`evade.mavlink.link.open_transport`)
    settings : CompanionSettings
    out_dir : folder for companion.tlog, companion.log and steps.parquet (None: none)
    duration : float [s] or None, stop once this much wall time has passed since
        ``started``, compiling and waiting for the autopilot included (module doc)
    stop : threading.Event or None
    transport : an already opened transport (tests), instead of ``url``
    on_ready : callable (companion) -> None, called once the kernels are compiled
    started : float [s, ``time.monotonic``] or None, when ``duration`` starts (default:
        now; the command line passes its own start)

    Returns
    -------
    dict, :meth:`Companion.summary` with ``timing`` (:class:`TimingStats`), ``files``,
    ``interrupted``, ``compiled`` (False when the run ended before the compilation) and
    ``ended_by`` (``"duration"``, ``"interrupted"``, ``"sitl_end"`` or ``"stop"``)
    """
    dt = float(scenario.planner.dt)
    settings = (settings or CompanionSettings()).validated(dt)
    if duration is not None and not (isinstance(duration, (int, float))
                                     and math.isfinite(duration) and duration > 0):
        raise ConfigError("duration", f"must be a positive number of seconds, got "
                                      f"{duration!r}")
    deadline = None if duration is None else \
        (time.monotonic() if started is None else float(started)) + float(duration)
    folder = None if out_dir is None else Path(out_dir)
    files = {}
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        files = {"tlog": str(folder / "companion.tlog"), "steps": str(folder / "steps.parquet"),
                 "log": str(folder / "companion.log")}
    handler = _file_log(folder, "companion")
    try:
        if transport is None:
            transport = open_transport(url, baud=baud, system_id=settings.system_id,
                                       component_id=settings.component_id,
                                       timeout=_remaining(deadline))
    except BaseException:
        _close_file_log(handler)
        raise
    tlog = TlogWriter(files["tlog"]) if folder is not None else None
    link = Link(transport, system_id=settings.system_id, component_id=settings.component_id,
                clock=time.monotonic, tlog=tlog)
    step_log = StepLog(files["steps"], STEP_COLUMNS) if folder is not None else None
    interrupted = False
    compiled = False
    ended_by = "stop"
    scheduler = PeriodicScheduler(dt, settings.deadline_s)
    companion = None
    try:
        companion = Companion(scenario, link, settings, clock=time.monotonic,
                              step_log=step_log)
        logger.info("warm-up: compiling (or loading) the planner's kernels")
        compiled = warm_up(companion.warm_up, deadline)
        if not compiled:
            ended_by = "duration"
            logger.info("the duration ended while the planner was still compiling")
        else:
            if on_ready is not None:
                on_ready(companion)
            scheduler.start()
        while compiled and (stop is None or not stop.is_set()):
            if deadline is not None and time.monotonic() >= deadline:
                ended_by = "duration"
                break
            tick = scheduler.wait()
            companion.step(tick)
            scheduler.finish(tick, missed=companion.missed_last)
            if companion.sitl_ended:
                ended_by = "sitl_end"
                break
            if tlog is not None and tick.index % 25 == 0:
                tlog.flush()
    except KeyboardInterrupt:
        interrupted = True
        ended_by = "interrupted"
    finally:
        link.close()
        if step_log is not None:
            step_log.close()
        _close_file_log(handler)
    if companion is None:  # interrupted while starting
        raise KeyboardInterrupt
    summary = companion.summary()
    summary.update(connect=url, timing=scheduler.stats().to_dict(), interrupted=interrupted,
                   compiled=compiled, ended_by=ended_by, files=files)
    return summary


def run_sitl(scenario, url: str, settings: SitlSettings | None = None, *, out_dir=None,
             baud: int = 115200, stop=None, transport=None, on_ready=None) -> dict:
    """Run the simulated autopilot in real time, serving ``url`` (module doc).

    Returns :meth:`SimulatedAutopilot.summary` with ``timing`` and ``files``.
    """
    import numpy as np

    dt = float(scenario.planner.dt)
    settings = (settings or SitlSettings()).validated()
    folder = None if out_dir is None else Path(out_dir)
    files = {}
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        files = {"tlog": str(folder / "sitl.tlog"), "truth": str(folder / "truth.parquet"),
                 "log": str(folder / "sitl.log")}
    handler = _file_log(folder, "sitl")
    try:
        if transport is None:
            transport = open_transport(url, baud=baud, system_id=settings.system_id,
                                       component_id=settings.component_id)
    except BaseException:
        _close_file_log(handler)
        raise
    tlog = TlogWriter(files["tlog"]) if folder is not None else None
    link = Link(transport, system_id=settings.system_id, component_id=settings.component_id,
                clock=time.monotonic, tlog=tlog)
    interrupted = False
    scheduler = PeriodicScheduler(dt, dt)
    autopilot = None
    try:
        autopilot = SimulatedAutopilot(scenario, link, settings)
        # compile (or load) what the periods call, before the first one is timed
        from ..sim.separation import segment_min_distance

        def compile_kernels():
            autopilot.plant.advance(autopilot.x, np.zeros(4), autopilot.wind)
            segment_min_distance(1.0, 0.0, 0.0, 0.0, 1.0, 0.0)

        logger.info("warm-up: compiling (or loading) the plant's kernels")
        warm_up(compile_kernels)
        if on_ready is not None:
            on_ready(autopilot)
        scheduler.start()
        while stop is None or not stop.is_set():
            tick = scheduler.wait()
            done = autopilot.step(tick)
            scheduler.finish(tick)
            if done and autopilot.end_sent >= 3:
                break
            if tlog is not None and tick.index % 25 == 0:
                tlog.flush()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        link.close()
        if autopilot is not None and folder is not None:
            import pyarrow.parquet as pq

            pq.write_table(autopilot.truth_table(), files["truth"])
        _close_file_log(handler)
    if autopilot is None:  # interrupted while starting
        raise KeyboardInterrupt
    summary = autopilot.summary()
    summary.update(connect=url, timing=scheduler.stats().to_dict(), interrupted=interrupted,
                   files=files)
    return summary
