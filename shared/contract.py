"""A service's contract: what it consumes and produces, at what rate, its requests and settings.

The one source that the service code reads (to declare its ports), the schema queryable serves,
the launcher and compose test check, and the contract tests assert against.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from shared.keys import TOPICS
from shared.settings import ServiceSettings


@dataclass(frozen=True)
class Port:
    """One topic a service reads or writes."""

    topic: str
    rate_hz: float | None = None
    latest: bool = True
    doc: str = ""

    def __post_init__(self) -> None:
        if self.topic not in TOPICS:
            raise KeyError(f"unknown topic {self.topic!r}; topics are: {', '.join(TOPICS)}")

    @property
    def model(self):
        return TOPICS[self.topic]


@dataclass(frozen=True)
class Contract:
    """Name, host, ports, request verbs and settings model of one service."""

    name: str
    host: Literal["control", "training"]
    module: str
    summary: str
    settings: type[ServiceSettings]
    consumes: tuple[Port, ...] = ()
    produces: tuple[Port, ...] = ()
    requests: dict[str, str] = field(default_factory=dict)

    def port(self, topic: str) -> Port:
        for p in self.consumes + self.produces:
            if p.topic == topic:
                return p
        raise KeyError(f"{self.name} has no port {topic!r}; its ports are: {[p.topic for p in self.consumes + self.produces]}")

    def schema(self) -> dict:
        """JSON-able description: every consumed/produced message's JSON schema, and the settings."""

        def side(ports: tuple[Port, ...]) -> list[dict]:
            return [
                {
                    "topic": p.topic,
                    "schema": p.model.schema_id(),
                    "rate_hz": p.rate_hz,
                    "latest_value": p.latest,
                    "doc": p.doc,
                    "json_schema": p.model.model_json_schema(),
                }
                for p in ports
            ]

        return {
            "service": self.name,
            "host": self.host,
            "summary": self.summary,
            "consumes": side(self.consumes),
            "produces": side(self.produces),
            "requests": dict(self.requests),
            "settings": self.settings.model_json_schema(),
        }
