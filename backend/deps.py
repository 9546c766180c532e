"""Request dependencies: the database, a read session, a write transaction."""

from __future__ import annotations

from collections.abc import AsyncIterator, Iterator
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from db.engine import Database


async def get_database(request: Request) -> Database:
    return request.app.state.db


async def get_session(request: Request) -> AsyncIterator[Session]:
    # Async: making a Session does not touch the database (it connects on first use, in
    # the route's worker thread), and each sync dependency would cost a thread-pool trip.
    with request.app.state.db.read() as session:
        yield session


def get_transaction(request: Request) -> Iterator[Session]:
    """One transaction per request: committed when the route returns, else rolled back."""
    with request.app.state.db.write() as session:
        yield session


DatabaseDep = Annotated[Database, Depends(get_database)]
SessionDep = Annotated[Session, Depends(get_session)]
# scope="function": the commit happens before the response is sent, so a client that
# got a 2xx knows its write is in the database.
TxDep = Annotated[Session, Depends(get_transaction, scope="function")]
