"""Dynamic batch size: Algorithm 1 on a scripted episode sequence."""

from __future__ import annotations

from workers.rl.batch_size import DynamicBatchSize


def _run(lengths: list[int], **kw: object) -> list[int]:
    b = DynamicBatchSize(batch_size=512, minibatch_size=256, **kw)  # type: ignore[arg-type]
    sizes = []
    for length in lengths:
        for step in range(1, length + 1):  # observed every step, as in the algorithm
            b.observe(step)
        sizes.append(b.batch_size)
    return sizes


def test_batch_size_follows_algorithm_1() -> None:
    # 2·200 = 400 < 512; 2·300 − (600 mod 256) = 512; 2·400 − 32 = 768; 350 is no record;
    # 2·1000 − 208 = 1792; 2·2000 − 160 = 3840; 2·2048 − 0 = 4096
    lengths = [30, 40, 200, 300, 400, 350, 1000, 2000, 2048]
    assert _run(lengths) == [512, 512, 512, 512, 768, 768, 1792, 3840, 4096]
    for b in _run(lengths):
        assert b % 256 == 0


def test_fixed_batch_ablation_and_cap() -> None:
    assert _run([30, 1000, 2000], dynamic=False) == [512, 512, 512]
    assert _run([1000, 5000], max_batch_size=3000) == [1792, 2816]


def test_state_round_trip() -> None:
    a = DynamicBatchSize()
    a.observe(700)
    b = DynamicBatchSize()
    b.load_state_dict(a.state_dict())
    assert (b.batch_size, b.max_length) == (1280, 700)
