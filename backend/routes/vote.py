"""The public voting side: `/vote/{study}` and its API under `/vote/{study}/api/`.

No token: an anonymous voter gets a random id in a cookie scoped to the study's path.
Nothing here shares a route, a cookie or an answer shape with the admin side, and nothing
here tells a human clip from an agent one: clips are served by random public id, with the
same headers, the same kind of ETag and the same size for every clip of a study, and
every error is the same for both.
"""

from __future__ import annotations

import json
import time
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request
from fastapi.responses import Response
from pydantic import BaseModel, ConfigDict, Field

from backend import errors
from backend.exceptions import DomainError, Invalid
from backend.static import WEB_DIR
from backend.studies.limits import VoteLimits
from backend.studies.voting import StudyRow, VoteStore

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


@router.get("/vote/{slug}")
def vote_page(slug: Slug) -> Response:
    """The page is the same file for every study; it reads its study from the path."""
    body = (WEB_DIR / "vote.html").read_bytes()
    return Response(body, media_type="text/html", headers=JSON_HEADERS)


@router.get("/vote/{slug}/api/study")
def study_info(request: Request, slug: Slug) -> Response:
    votes = store(request)
    try:
        study = votes.study(slug)
        return _json(_info(votes, study, votes.voter(study, request.cookies.get(VOTER_COOKIE))))
    except DomainError as exc:
        return _error(exc)


@router.post("/vote/{slug}/api/start")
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
        path=f"/vote/{slug}",
        httponly=True,
        samesite="lax",
        secure=request.url.scheme == "https",
    )
    return response


@router.get("/vote/{slug}/api/next")
def next_item(request: Request, slug: Slug) -> Response:
    """The voter's next item in their own random order: its id and its clips' ids."""
    votes = store(request)
    try:
        study = votes.study(slug)
        voter_id = votes.voter(study, request.cookies.get(VOTER_COOKIE))
        if voter_id is None:
            raise NoVoter()
        answer = votes.next_item(study, voter_id)
    except DomainError as exc:
        return _error(exc)
    answer["status"] = study.status
    return _json(answer)


@router.get("/vote/{slug}/api/clips/{clip}")
def clip(request: Request, slug: Slug, clip: PublicId) -> Response:
    votes = store(request)
    try:
        payload, etag = votes.clip(votes.study(slug), clip)
    except DomainError as exc:
        return _error(exc)
    tag = f'"{etag}"'
    headers = {**CLIP_HEADERS, "ETag": tag}
    if request.headers.get("if-none-match") == tag:
        return Response(status_code=304, headers=headers)
    return Response(payload, media_type="application/json", headers=headers)


@router.post("/vote/{slug}/api/votes")
def vote(request: Request, slug: Slug, body: VoteIn) -> Response:
    """One vote; a repeat of the same item by the same voter is answered but counted once.

    The answer comes after the commit: an acknowledged vote is in the database.
    """
    votes = store(request)
    now = time.monotonic()
    try:
        study = votes.study(slug)
        voter_id = votes.voter(study, request.cookies.get(VOTER_COOKIE))
        if voter_id is None:
            raise NoVoter()
        lim = limits(request)
        ok, retry = lim.votes_per_voter.allow(f"v{voter_id}", now)
        if ok:
            ok, retry = lim.votes_per_address.allow(f"{study.id}:{_address(request)}", now)
        if not ok:
            return _too_many(retry)
        return _json(votes.vote(study, voter_id, body.item, body.answer, body.response_s))
    except DomainError as exc:
        return _error(exc)
