"""The public voting side: `/vote/{study}` and its API under `/vote/{study}/api/`.

No token: an anonymous voter gets a random id in a cookie scoped to the study's path.
Nothing here shares a route, a cookie or an answer shape with the admin side, and nothing
here tells a human clip from an agent one: clips are served by random public id, with the
same headers, the same kind of ETag and the same size for every clip of a study, and
every error is the same for both.

Mounted under `/vote` ahead of every other route (`install`): FastAPI tries routes in
order, and behind the admin routers each voting request first failed some 60 of their
routes, 0.7-1.2 ms of CPU a request (measured in-process; README, "Turing test", "Load").
The mount costs the other routes one prefix test. The hot routes (`next`, a clip, the
study, a vote) are coroutines that read, and write a vote, on the event loop when the store
is a local SQLite file: a hop to a worker thread and back cost about 0.4 ms of CPU, more
than the reads and the write themselves, and under load it was most of a vote's time. A
vote that finds the write lock taken (the other API process is writing) waits for it in a
worker thread; on PostgreSQL (network round trips) all of it runs in a worker thread.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, FastAPI, Path, Request
from fastapi.responses import Response
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool
from starlette.routing import Mount

from backend import errors
from backend.exceptions import DomainError, Invalid
from backend.static import WEB_DIR
from backend.studies.limits import VoteLimits
from backend.studies.voting import StudyRow, VoteStore, WriteBusy

PREFIX = "/vote"
# Paths below are under PREFIX: `install` mounts the router there.
router = APIRouter(include_in_schema=False)

VOTER_COOKIE = "drivelab_voter"
VOTER_COOKIE_MAX_AGE_S = 90 * 24 * 3600
Slug = Annotated[str, Path(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_-]+$")]
PublicId = Annotated[str, Path(min_length=1, max_length=32, pattern=r"^[A-Za-z0-9_-]+$")]
# The same on every answer of the voting side, clip or not.
COMMON_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
}
JSON_HEADERS = {**COMMON_HEADERS, "Cache-Control": "no-store"}
# A clip never changes once its study is built: the voter's browser may keep it.
CLIP_HEADERS = {**COMMON_HEADERS, "Cache-Control": "private, max-age=86400"}


class StartIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    consent: bool = False


class VoteIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    item: str = Field(min_length=1, max_length=32)
    answer: str = Field(min_length=1, max_length=16)
    # The voter's own pace (seconds the item was on screen), for the export.
    response_s: float | None = Field(None, ge=0, le=86_400)


def install(app: FastAPI) -> None:
    """Mount the voting side at PREFIX, first among the app's routes (see the module doc)."""
    app.router.routes.insert(0, Mount(PREFIX, app=router, name="vote"))


def limits(request: Request) -> VoteLimits:
    state = request.app.state
    if getattr(state, "vote_limits", None) is None:
        state.vote_limits = VoteLimits.from_env()
    return state.vote_limits


def _json(data: Any, status: int = 200) -> Response:
    return Response(
        json.dumps(data, separators=(",", ":")).encode(),
        status_code=status,
        media_type="application/json",
        headers=JSON_HEADERS,
    )


def _error(exc: DomainError) -> Response:
    return Response(
        json.dumps(errors.body(exc.items()), separators=(",", ":")).encode(),
        status_code=exc.status,
        media_type="application/json",
        headers=JSON_HEADERS,
    )


def _too_many(retry_s: float) -> Response:
    items = [{"type": "rate_limited", "loc": [], "msg": "too many votes; wait a moment"}]
    body = json.dumps(errors.body(items), separators=(",", ":")).encode()
    headers = {**JSON_HEADERS, "Retry-After": str(max(1, round(retry_s)))}
    return Response(body, status_code=429, media_type="application/json", headers=headers)


def _address(request: Request) -> str:
    return request.client.host if request.client else "unknown"


def store(request: Request) -> VoteStore:
    state = request.app.state
    if getattr(state, "vote_store", None) is None:
        state.vote_store = VoteStore(state.db)
    return state.vote_store


async def _read(votes: VoteStore, answer: Callable[..., Response], *args: Any) -> Response:
    """`answer(*args)` on the event loop where the reads are local SQLite reads (tens of µs),
    else (PostgreSQL: network round trips) in a worker thread."""
    if votes.reads_are_local:
        return answer(*args)
    return await run_in_threadpool(answer, *args)


class NoVoter(DomainError):
    status = 403
    type = "forbidden"

    def __init__(self) -> None:
        super().__init__("start the study first: this browser is not a voter of it", [])


def _info(votes: VoteStore, study: StudyRow, voter_id: int | None) -> dict[str, Any]:
    done, total = votes.progress(study, voter_id)
    return {
        "mode": study.mode,
        "status": study.status,
        "intro": study.intro,
        "consent": study.consent,
        "clip_length_s": study.clip_length_s,
        "show_labels": study.show_labels,
        # Said once for the whole study, never per clip: the "person" drives are a model.
        "synthetic_humans": "synthetic" in study.human_truths,
        "started": voter_id is not None,
        "done": done,
        "total": total,
    }


@router.get("/{slug}")
def vote_page(slug: Slug) -> Response:
    """The page is the same file for every study; it reads its study from the path."""
    body = (WEB_DIR / "vote.html").read_bytes()
    return Response(body, media_type="text/html", headers=JSON_HEADERS)


@router.get("/{slug}/api/study")
async def study_info(request: Request, slug: Slug) -> Response:
    votes = store(request)
    return await _read(votes, _study_info, votes, slug, request.cookies.get(VOTER_COOKIE))


def _study_info(votes: VoteStore, slug: str, cookie: str | None) -> Response:
    try:
        study = votes.study(slug)
        return _json(_info(votes, study, votes.voter(study, cookie)))
    except DomainError as exc:
        return _error(exc)


@router.post("/{slug}/api/start")
def start(request: Request, slug: Slug, body: StartIn) -> Response:
    """Make this browser a voter of the study (once): sets the voter cookie."""
    votes = store(request)
    try:
        study = votes.study(slug)
        voter_id = votes.voter(study, request.cookies.get(VOTER_COOKIE))
        if voter_id is not None:
            return _json(_info(votes, study, voter_id))
        if study.consent and not body.consent:
            raise Invalid("agree to the consent text to take part", ["body", "consent"])
    except DomainError as exc:
        return _error(exc)
    ok, retry = limits(request).voters_per_address.allow(f"{study.id}:{_address(request)}")
    if not ok:
        return _too_many(retry)
    voter_id, token = votes.new_voter(study, _address(request))
    response = _json(_info(votes, study, voter_id))
    response.set_cookie(
        VOTER_COOKIE,
        token,
        max_age=VOTER_COOKIE_MAX_AGE_S,
        path=f"{PREFIX}/{slug}",
        httponly=True,
        samesite="lax",
        secure=request.url.scheme == "https",
    )
    return response


@router.get("/{slug}/api/next")
async def next_item(request: Request, slug: Slug) -> Response:
    """The voter's next item in their own random order: its id and its clips' ids."""
    votes = store(request)
    return await _read(votes, _next_item, votes, slug, request.cookies.get(VOTER_COOKIE))


def _next_item(votes: VoteStore, slug: str, cookie: str | None) -> Response:
    try:
        study = votes.study(slug)
        voter_id = votes.voter(study, cookie)
        if voter_id is None:
            raise NoVoter()
        answer = votes.next_item(study, voter_id)
    except DomainError as exc:
        return _error(exc)
    answer["status"] = study.status
    return _json(answer)


@router.get("/{slug}/api/clips/{clip}")
async def clip(request: Request, slug: Slug, clip: PublicId) -> Response:
    votes = store(request)
    return await _read(votes, _clip, votes, slug, clip, request.headers.get("if-none-match"))


def _clip(votes: VoteStore, slug: str, clip: str, if_none_match: str | None) -> Response:
    """The clip's stored bytes as they are (kept in memory after the first read), with the
    same headers for every clip of every truth; only the ETag's value differs."""
    try:
        payload, etag = votes.clip(votes.study(slug), clip)
    except DomainError as exc:
        return _error(exc)
    tag = f'"{etag}"'
    headers = {**CLIP_HEADERS, "ETag": tag}
    if if_none_match == tag:
        return Response(status_code=304, headers=headers)
    return Response(payload, media_type="application/json", headers=headers)


@router.post("/{slug}/api/votes")
async def vote(request: Request, slug: Slug, body: VoteIn) -> Response:
    """One vote; a repeat of the same item by the same voter is answered but counted once.

    The answer comes after the commit: an acknowledged vote is in the database. On an
    SQLite file the checks and the write run on the event loop while nobody else holds the
    write lock (the write is a few tens of µs; the hop to a worker thread and back was most
    of a vote's time, p99 21 ms of 26 under load, README "Turing test", "Load"); a vote that
    finds the lock taken waits for it in a worker thread.
    """
    votes = store(request)
    if not votes.reads_are_local:
        return await run_in_threadpool(_vote, request, votes, slug, body)
    checked = _vote_checks(request, votes, slug)
    if isinstance(checked, Response):
        return checked
    try:
        return _stored(votes, checked, body, wait=False)
    except WriteBusy:
        return await run_in_threadpool(_stored, votes, checked, body)


def _vote(request: Request, votes: VoteStore, slug: str, body: VoteIn) -> Response:
    checked = _vote_checks(request, votes, slug)
    if isinstance(checked, Response):
        return checked
    return _stored(votes, checked, body)


def _vote_checks(request: Request, votes: VoteStore, slug: str) -> tuple[StudyRow, int] | Response:
    """The study, the voter and the rate limits (a token taken once per vote): the study
    and voter id, or the answer that refuses the vote."""
    now = time.monotonic()
    try:
        study = votes.study(slug)
        voter_id = votes.voter(study, request.cookies.get(VOTER_COOKIE))
        if voter_id is None:
            raise NoVoter()
    except DomainError as exc:
        return _error(exc)
    lim = limits(request)
    ok, retry = lim.votes_per_voter.allow(f"v{voter_id}", now)
    if ok:
        ok, retry = lim.votes_per_address.allow(f"{study.id}:{_address(request)}", now)
    if not ok:
        return _too_many(retry)
    return study, voter_id


def _stored(
    votes: VoteStore, checked: tuple[StudyRow, int], body: VoteIn, wait: bool = True
) -> Response:
    study, voter_id = checked
    try:
        return _json(votes.vote(study, voter_id, body.item, body.answer, body.response_s, wait))
    except DomainError as exc:
        return _error(exc)
