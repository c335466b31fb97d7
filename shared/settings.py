"""Service settings: one frozen pydantic-settings model per service, read from CLI flags and MIMIC_* env."""

from __future__ import annotations

import os
import socket
import sys
from typing import Any, Literal, TypeVar

from pydantic import Field, ValidationError
from pydantic_settings import BaseSettings, SettingsConfigDict

from shared.errors import reason

S = TypeVar("S", bound="ServiceSettings")

#: exit status of a service whose settings are invalid (sysexits' EX_CONFIG): ``mimic up`` does not
#: restart it, since it would fail the same way every time
EXIT_CONFIG = 78


def default_instance() -> str:
    """``<hostname>-<pid>``: unique per process, readable in liveliness listings."""
    return f"{socket.gethostname()}-{os.getpid()}".lower().replace(".", "-")


def realtime_priority(default: int) -> Any:
    """The ``realtime_priority`` field with a service's own default (the services on the capture ->
    command path ask for SCHED_FIFO; see shared.realtime)."""
    return Field(
        default, ge=0, le=99, description="SCHED_FIFO priority of the service's threads (0: the normal scheduler); "
        "needs CAP_SYS_NICE or an rtprio limit, else one warning and the normal scheduler (shared.realtime)"
    )


class ServiceSettings(BaseSettings):
    """What every service reads: where the bus is, which stack (root), which instance it is."""

    model_config = SettingsConfigDict(
        env_prefix="MIMIC_", frozen=True, extra="forbid", cli_kebab_case=True, cli_implicit_flags=True
    )

    router: str = Field("tcp/127.0.0.1:7447", description="zenoh endpoint of this host's router")
    mode: Literal["client", "peer"] = Field("client", description="zenoh session mode")
    root: str = Field("mimic", description="key-expression root, so two stacks can share a network")
    instance: str = Field(default_factory=default_instance, description="instance name in the liveliness token")
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    realtime_priority: int = realtime_priority(0)

    @classmethod
    def from_cli(cls: type[S], argv: list[str] | None = None) -> S:
        """Settings from CLI flags (``--speed-factor 2``) over env (``MIMIC_SPEED_FACTOR``) over defaults.

        An invalid value is one line on stderr (which setting, what is wrong, the value) and exit
        ``EXIT_CONFIG``, not a traceback; an unknown flag is argparse's usage error (exit 2)."""
        prog = f"python -m {cls.__module__.removesuffix('.contract')}"  # how a service is run, not where its settings live
        try:
            return cls(_cli_parse_args=argv if argv is not None else True, _cli_prog_name=prog)
        except ValidationError as exc:
            flag = lambda field: f"--{field.replace('_', '-')} / MIMIC_{field.upper()}"  # noqa: E731
            print(f"{prog}: invalid settings: {reason(exc, limit=10, whole='(settings)', name=flag)}", file=sys.stderr)
            raise SystemExit(EXIT_CONFIG) from None
