"""Domain errors: what crud and the routes raise, free of HTTP.

Each names where the problem is (`loc`, as in FastAPI's 422 list) and says it in words;
`backend/errors.py` turns them into answers of the one error shape (404, 409, 422). The
seeding and the CLI call crud outside any request and read the same errors.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pydantic import ValidationError

Loc = list[str | int]
_NO_INPUT = object()


class DomainError(Exception):
    status: ClassVar[int] = 400
    type: ClassVar[str] = "error"

    def __init__(self, msg: str, loc: Loc | None = None, input: Any = _NO_INPUT) -> None:
        super().__init__(msg)
        self.msg = msg
        self.loc: Loc = list(loc or [])
        self.input = input

    def items(self) -> list[dict[str, Any]]:
        item: dict[str, Any] = {"type": self.type, "loc": self.loc, "msg": self.msg}
        if self.input is not _NO_INPUT:
            item["input"] = self.input
        return [item]


class NotFound(DomainError, LookupError):
    status = 404
    type = "not_found"

    def __init__(self, what: str, key: Any, loc: Loc | None = None) -> None:
        super().__init__(f"{what} {key} not found", loc)


class Conflict(DomainError):
    status = 409
    type = "conflict"


class Invalid(DomainError, ValueError):
    """Bad input: one field (`msg`, `loc`) or several (`errors`, FastAPI's 422 list)."""

    status = 422
    type = "value_error"

    def __init__(
        self,
        msg: str,
        loc: Loc | None = None,
        input: Any = None,
        errors: list[dict[str, Any]] | None = None,
    ) -> None:
        super().__init__(msg, loc, input)
        self.errors = errors

    def items(self) -> list[dict[str, Any]]:
        return self.errors if self.errors is not None else super().items()

    @classmethod
    def from_validation(cls, prefix: Loc, exc: ValidationError) -> Invalid:
        errors = [
            {
                "type": e["type"],
                "loc": [*prefix, *e["loc"]],
                "msg": str(e["msg"]).removeprefix("Value error, "),
                "input": e.get("input"),
            }
            for e in exc.errors(include_url=False, include_context=False)
        ]
        return cls(errors[0]["msg"] if errors else "invalid", prefix, errors=errors)
