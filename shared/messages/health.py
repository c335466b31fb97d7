"""The health report every service answers on ``mimic/service/<name>/health`` (JSON)."""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

from shared.messages.base import Frozen


class Health(Frozen):
    """A service's state and counters."""

    SCHEMA: ClassVar[str] = "mimic.Health"
    VERSION: ClassVar[int] = 1

    service: str
    instance: str
    status: Literal["starting", "ok", "degraded", "stopping"]
    uptime_s: float = Field(ge=0)
    messages_in: dict[str, int] = Field(description="accepted messages per input key")
    messages_out: dict[str, int] = Field(description="published messages per output key")
    rejected: dict[str, int] = Field(description="rejected messages per input key")
    last_rejections: tuple[str, ...] = Field(description="the most recent rejection reasons, newest last")
    last_error: str | None = None
    detail: dict[str, object] = Field(default_factory=dict, description="service-specific figures")
