"""The services of the stack, which host each runs on, and how to start it (read by `mimic up` and tests).

Only services that exist are listed: a service arrives with its own issue, never as a placeholder.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Host = Literal["control", "training"]


@dataclass(frozen=True)
class Launch:
    """One service process: its bus name (liveliness, compose), module and arguments."""

    name: str
    module: str
    host: Host
    args: tuple[str, ...] = ()

    def command(self, python: str) -> list[str]:
        return [python, "-m", self.module, *self.args]


STACK: tuple[Launch, ...] = (
    Launch("capture-replay", "services.capture_replay", "control"),
    Launch("motion-mapping", "services.motion_mapping", "control"),
    Launch("evaluation", "services.evaluation", "control"),
    Launch("simulation-nao", "services.simulation", "control", ("--robot", "nao")),
    Launch("simulation-jaco2", "services.simulation", "control", ("--robot", "jaco2")),
    Launch("balance-control", "services.balance_control", "control"),
    Launch("trajectory-planning", "services.trajectory_planning", "control"),
    Launch("policy-inference", "services.policy_inference", "training"),
)


def launches(host: str = "all", only: list[str] | None = None) -> list[Launch]:
    """The services for ``host`` ('control', 'training' or 'all'), optionally only the ``only`` names.

    Raises:
        KeyError: an ``only`` name that is not a service, listing the services, or one that runs on
            the other host (``mimic up --host control --only policy-inference`` started nothing).
    """
    names = [s.name for s in STACK]
    for name in only or ():
        if name not in names:
            raise KeyError(f"unknown service {name!r}; services are: {', '.join(names)}")
        home = next(s.host for s in STACK if s.name == name)
        if host != "all" and home != host:
            raise KeyError(f"{name} is a {home}-host service, not one of --host {host}'s "
                           f"({', '.join(s.name for s in STACK if s.host == host)})")
    return [s for s in STACK if (host == "all" or s.host == host) and (not only or s.name in only)]
