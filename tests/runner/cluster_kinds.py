"""Job kinds for the multi-node Ray test (loaded through DRIVELAB_JOB_MODULES; never shipped).

`test-train` is a training in miniature: one metric point a step, written through the
job context exactly as the `train` kind writes its updates, and a checkpoint every few
steps in the artifact folder, from which a requeued attempt resumes. Each attempt appends
"job node-id resumed-from" to `out`, so the test sees where each attempt ran.
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

from pydantic import BaseModel

KIND = "test-train"


class Params(BaseModel):
    out: str
    steps: int = 20
    step_s: float = 0.05
    checkpoint_every: int = 5


def node_id() -> str:
    import ray

    return str(ray.get_runtime_context().get_node_id())


def run(params: Params, ctx: Any) -> dict[str, Any]:
    ckpt = ctx.artifact_dir / "test-train" / f"{ctx.job_id}.json"
    start = json.loads(ckpt.read_text())["step"] if ckpt.exists() else 0
    fd = os.open(params.out, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, f"{ctx.job_id} {node_id()} {start}\n".encode())
    finally:
        os.close(fd)
    for step in range(start + 1, params.steps + 1):
        time.sleep(params.step_s)
        ctx.check_stop()
        ctx.record_metrics(step, {"train/x": float(step)})
        ctx.progress(step / params.steps, f"step {step}/{params.steps}")
        if step % params.checkpoint_every == 0:
            ckpt.parent.mkdir(parents=True, exist_ok=True)
            tmp = ckpt.with_suffix(".tmp")
            tmp.write_text(json.dumps({"step": step}))
            os.replace(tmp, ckpt)  # a checkpoint is whole or absent
    return {"resumed_from": start}
