"""Real-time scheduling (SCHED_FIFO) for the services on the capture -> command path, from one setting.

On the control host every input is a thread wake-up: zenoh's receive thread in the router, then in
the service. Under the normal scheduler (SCHED_OTHER) a woken thread waits for whatever runs on
its core — the simulation, evaluation, the recorder — and on the 2-core development machine those
waits were most of the latency: capture -> command 12.1 / 12.2 ms median at 30 / 100 Hz replay
(p99 26.0 / 41.6 ms) while the services' own work, profiled in one process, is ~3.4 ms
(``scripts/bench_imitation_latency.py``). A SCHED_FIFO thread preempts every SCHED_OTHER thread the
moment it wakes; robot control stacks run their loops this way (ros2_control's controller manager
asks for SCHED_FIFO 50 where it may).
``renice`` was measured and did nothing for these wake-ups.

:func:`set_realtime` switches the *calling* thread; Linux threads inherit the policy of the thread
that creates them, so called before the zenoh session opens (``shared.service.service_node``) it
covers zenoh's runtime threads, the delivery threads and a control loop, and leaves the threads
that already exist (numpy's BLAS pool, which may spin while it waits for work) as they are. The
kernel keeps 5 % of every second for normal threads (``sched_rt_runtime_us``), so a runaway service
cannot lock up the host.

It needs ``CAP_SYS_NICE`` (root, ``setcap``, compose's ``cap_add: [SYS_NICE]``) or an ``rtprio``
limit (``ulimit -r``, ``/etc/security/limits.conf``); without either the service logs one warning,
keeps the normal scheduler and reports that in its health detail. Plain Python: the standard
library's ``os.sched_setscheduler`` is the whole interface, no library adds anything to it.
"""

from __future__ import annotations

import logging
import os
import threading

log = logging.getLogger("mimic.realtime")
MAX_PRIORITY = 99


def set_realtime(priority: int, who: str = "this service") -> dict[str, object]:
    """Run the calling thread (and every thread it starts from now on) SCHED_FIFO at ``priority``.

    ``priority`` 0 leaves the scheduling alone. Never raises for lack of permission: the thread
    stays under the normal scheduler and the returned report says why.

    Returns:
        ``{"policy": "SCHED_FIFO" | "SCHED_OTHER", "priority": int, "requested": int}`` plus
        ``"error"`` when the requested policy could not be set.

    Raises:
        ValueError: ``priority`` outside 0-99.
    """
    if not 0 <= priority <= MAX_PRIORITY:
        raise ValueError(f"real-time priority must be 0 (off) to {MAX_PRIORITY}, got {priority}")
    report: dict[str, object] = {"requested": priority}
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:  # EPERM without CAP_SYS_NICE / rtprio; EINVAL on odd kernels
            report["error"] = f"{type(exc).__name__}: {exc.strerror or exc}"
            log.warning("%s: real-time priority %d not permitted (%s); running under the normal scheduler. "
                        "Grant CAP_SYS_NICE or an rtprio limit (ulimit -r), or set --realtime-priority 0 to ask for none",
                        who, priority, report["error"])
    policy = os.sched_getscheduler(0)
    report["policy"] = "SCHED_FIFO" if policy == os.SCHED_FIFO else "SCHED_RR" if policy == os.SCHED_RR else "SCHED_OTHER"
    report["priority"] = os.sched_getparam(0).sched_priority
    return report


def permitted(priority: int = 1) -> bool:
    """Whether this process may run threads SCHED_FIFO at ``priority`` (probed on a short-lived thread)."""
    result: list[bool] = []

    def probe() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            result.append(True)
        except OSError:
            result.append(False)

    t = threading.Thread(target=probe, name="realtime-probe")
    t.start()
    t.join()
    return result == [True]
