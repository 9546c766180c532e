"""A small SSE client (httpx streaming): the benchmark and the tests read streams with it."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx


@dataclass
class SSE:
    id: str | None
    event: str
    data: Any


def read_events(response: httpx.Response) -> Iterator[SSE]:
    event_id: str | None = None
    name = "message"
    data: list[str] = []
    for line in response.iter_lines():
        if line == "":
            if data:
                raw = "\n".join(data)
                yield SSE(event_id, name, json.loads(raw) if raw else None)
            event_id, name, data = None, "message", []
        elif line.startswith(":"):
            continue
        else:
            field, _, value = line.partition(":")
            value = value[1:] if value.startswith(" ") else value
            if field == "id":
                event_id = value
            elif field == "event":
                name = value
            elif field == "data":
                data.append(value)
