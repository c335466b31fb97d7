"""Children that end with their launcher however it ends, and waits that a signal can always interrupt.

``mimic up`` stops its children on SIGINT, SIGTERM and SIGHUP. Killed outright (SIGKILL, the OOM
killer, a crash), it cannot: its children run in sessions of their own (so a terminal's Ctrl-C
reaches only the launcher, which stops them in order), and would go on without it, a SCHED_FIFO
router holding port 7447 and services publishing to nobody, until the next ``mimic up`` finds the
port taken. So the launcher names itself in the child's environment (``child_env``) and the child,
as it starts (``die_with_parent``: the router and every service), asks Linux to send it SIGTERM
when its parent ends (``prctl(PR_SET_PDEATHSIG)``): a clean stop once its handler is installed,
before that SIGTERM's default, which ends it at once.

Linux sends the signal when the *thread* that started the child ends, so a launcher starts its
children from the thread that outlives them (``launcher.Supervisor`` does: the one that runs it).
Written here because it is one system call through ctypes; the prctl wrappers on PyPI
(python-prctl) are unmaintained. Elsewhere than Linux it does nothing.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

PARENT_ENV = "MIMIC_PARENT_PID"
_PR_SET_PDEATHSIG = 1
_WAKE_S = 0.2


def child_env(env: dict[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: this process's environment) naming this process as the child's parent."""
    return {**(os.environ if env is None else env), PARENT_ENV: str(os.getpid())}


def die_with_parent(env: dict[str, str] | None = None) -> bool:
    """When started by a launcher (``child_env``), get SIGTERM when it ends; if it has already ended, now.

    The variable is taken out of ``env``, so a process this one starts does not take the launcher
    for its own parent. Returns True when the request was made (Linux, started by a launcher).
    """
    env = os.environ if env is None else env
    parent = env.pop(PARENT_ENV, None)
    if not parent or not parent.isdigit() or not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
        return False
    if os.getppid() != int(parent):  # the launcher ended before the request: nobody will send it
        os.kill(os.getpid(), signal.SIGTERM)
    return True


def wait_interruptibly(event: threading.Event, timeout: float | None = None) -> bool:
    """``event.wait(timeout)`` in slices of 0.2 s; True once the event is set.

    Python runs a signal's handler only in the main thread, when that thread next runs Python code,
    and the kernel may deliver SIGTERM to any thread that does not block it, zenoh's included; a main
    thread asleep on an event for good then never runs the handler that would stop it (a service
    killed at the same moment as its router: 2 of 7 tries). Waking every 0.2 s, it runs it within that long.
    """
    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        left = _WAKE_S if deadline is None else min(_WAKE_S, deadline - time.monotonic())
        if left <= 0:
            return event.is_set()
        if event.wait(left):
            return True
