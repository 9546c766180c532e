"""Job kind `study-clips`: build a Turing-test study's clips once its drives exist.

The seeded demo study waits on the shipped agent's evaluation this way; a study made in
the dashboard is built at once by its route. The building itself is
`backend.studies.clips.build_clips` (numpy and the simulator's geometry, no torch).
"""

from __future__ import annotations

from typing import Any

from pydantic import Field

from workers.jobs.params import JobParams

KIND = "study-clips"


class Params(JobParams):
    study_id: int = Field(ge=1, le=2**62)


def run(params: Params, ctx: Any) -> dict[str, Any]:
    from backend.studies.clips import BuildError, build_clips
    from db.studies import Study

    ctx.progress(0.1, f"building the clips of study {params.study_id}")
    try:
        with ctx.transaction() as s:
            study = s.get(Study, params.study_id)
            if study is None:
                raise ValueError(f"study {params.study_id} does not exist")
            out = build_clips(s, study)
            ctx.succeed_in(s, out)
    except BuildError as exc:
        with ctx.transaction() as s:
            study = s.get(Study, params.study_id)
            if study is not None:
                study.build_status = "failed"
                study.build_message = str(exc)
        raise ValueError(f"study {params.study_id}: {exc}") from exc
    ctx.log(f"{out['items']} items of {out['payload_bytes']} bytes each")
    return out
