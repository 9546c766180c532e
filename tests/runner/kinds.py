"""Job kinds for tests only (loaded through DRIVELAB_JOB_MODULES; never shipped)."""

from __future__ import annotations

import os
import time
from typing import Any

from pydantic import BaseModel


class Params(BaseModel):
    out: str = ""  # file to append the job id to (exactly-once checks)
    seconds: float = 0.0  # how long to work
    fail: bool = False
    ignore_stop: bool = False
    crash: bool = False  # the process dies under the job (a lost worker or node)


KIND = "test-work"


def run(params: Params, ctx: Any) -> dict[str, Any]:
    if params.out:
        # O_APPEND writes of one short line are atomic across processes.
        fd = os.open(params.out, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, f"{ctx.job_id} {ctx.worker_id}\n".encode())
        finally:
            os.close(fd)
    t0 = time.monotonic()
    while time.monotonic() - t0 < params.seconds:
        if not params.ignore_stop:
            ctx.check_stop()
        ctx.progress((time.monotonic() - t0) / max(params.seconds, 1e-9), "working")
        time.sleep(0.02)
    if params.crash:
        os._exit(13)
    if params.fail:
        raise RuntimeError("asked to fail")
    return {"job": ctx.job_id}
