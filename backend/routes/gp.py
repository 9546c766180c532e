from __future__ import annotations

from functools import lru_cache
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Query, Response
from sqlalchemy import select

from backend.crud import create_job, fetch, product_of
from backend.deps import SessionDep, TxDep
from backend.errors import conflict, responses
from backend.pagination import Limit, Offset, page
from backend.schemas import MAX_ID, Band, GPBands, GPFitOut, GPSamples, Page, PathId
from db.models import GPFit, Status
from workers.jobs.params import GPFitParams

router = APIRouter(tags=["gp"])


@lru_cache(maxsize=16)
def _models(fit_id: int, d_blob: bytes, v_blob: bytes) -> tuple[object, object]:
    # Keyed by the blobs too, so a row that changed can never serve a stale model.
    from workers.gp import ArcLengthGP

    return ArcLengthGP.from_bytes(d_blob), ArcLengthGP.from_bytes(v_blob)


def _get(session: SessionDep, fit_id: int) -> GPFit:
    return fetch(session, GPFit, fit_id, "GP fit", ["path", "fit_id"])


def _fitted(session: SessionDep, fit_id: int) -> tuple[GPFit, object, object]:
    fit = _get(session, fit_id)
    if fit.status != Status.SUCCEEDED or fit.d_model is None or fit.v_model is None:
        raise conflict(f"GP fit {fit_id} is {fit.status}: it has no models yet", ["path", "fit_id"])
    d, v = _models(fit.id, fit.d_model, fit.v_model)
    return fit, d, v


def _band(gp: object, idx: np.ndarray) -> Band:
    lo, hi = gp.band()  # type: ignore[attr-defined]
    return Band(
        mean=gp.mean_[idx].tolist(),  # type: ignore[attr-defined]
        lower=lo[idx].tolist(),
        upper=hi[idx].tolist(),
    )


def _grid_index(n_grid: int, points: int) -> np.ndarray:
    return np.unique(np.linspace(0, n_grid - 1, min(points, n_grid)).round().astype(int))


@router.get("/gp-fits", response_model=Page[GPFitOut])
def list_fits(
    session: SessionDep,
    driver_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    source: Annotated[str | None, Query(max_length=16)] = None,
    status: Status | None = None,
    limit: Limit = 100,
    offset: Offset = 0,
) -> Page[GPFitOut]:
    q = select(GPFit)
    if driver_id is not None:
        q = q.where(GPFit.driver_id == driver_id)
    if source is not None:
        q = q.where(GPFit.source == source)
    if status is not None:
        q = q.where(GPFit.status == status)
    return page(session, q.order_by(GPFit.id.desc()), GPFitOut.model_validate, limit, offset)


@router.post(
    "/gp-fits",
    status_code=202,
    response_model=GPFitOut,
    responses={202: {"headers": {"Location": {"schema": {"type": "string"}}}}},
)
def queue_fit(session: TxDep, response: Response, params: GPFitParams) -> GPFitOut:
    """Queue a GP fit. The answer is the fit itself (status `queued`, its `job_id`), at
    `Location`; its models are there once its job has succeeded."""
    job = create_job(session, "gp-fit", params.model_dump(mode="json"), loc=["body"])
    fit = product_of(session, job)
    assert fit is not None
    response.headers["Location"] = f"/api/gp-fits/{fit.id}"
    return GPFitOut.model_validate(fit)


@router.get("/gp-fits/{fit_id}", response_model=GPFitOut)
def get_fit(session: SessionDep, fit_id: PathId) -> GPFitOut:
    return GPFitOut.model_validate(_get(session, fit_id))


@router.get("/gp-fits/{fit_id}/bands", response_model=GPBands, responses=responses(409))
def bands(
    session: SessionDep,
    fit_id: PathId,
    points: Annotated[int, Query(ge=2, le=20_000)] = 1000,
) -> GPBands:
    """Mean and 99 % band of D(s) and V(s) on (at most) `points` stations of the grid."""
    fit, d, v = _fitted(session, fit_id)
    idx = _grid_index(len(d.grid_s_m_), points)  # type: ignore[attr-defined]
    return GPBands(
        id=fit.id,
        s_m=d.grid_s_m_[idx].tolist(),  # type: ignore[attr-defined]
        z=float(d.band_z),  # type: ignore[attr-defined]
        D=_band(d, idx),
        V=_band(v, idx),
    )


@router.get("/gp-fits/{fit_id}/samples", response_model=GPSamples, responses=responses(409))
def samples(
    session: SessionDep,
    fit_id: PathId,
    n: Annotated[int, Query(ge=1, le=100)] = 10,
    seed: Annotated[int, Query(ge=0, le=2**31 - 1)] = 0,
    points: Annotated[int, Query(ge=2, le=20_000)] = 1000,
) -> GPSamples:
    """Bounded sample paths (each inside the 99 % band), thinned to `points` stations."""
    fit, d, v = _fitted(session, fit_id)
    idx = _grid_index(len(d.grid_s_m_), points)  # type: ignore[attr-defined]
    dp = d.sample_paths(n=n, seed=seed)  # type: ignore[attr-defined]
    vp = v.sample_paths(n=n, seed=seed + 1)  # type: ignore[attr-defined]
    return GPSamples(
        id=fit.id,
        s_m=d.grid_s_m_[idx].tolist(),  # type: ignore[attr-defined]
        D=dp[:, idx].tolist(),
        V=vp[:, idx].tolist(),
    )
