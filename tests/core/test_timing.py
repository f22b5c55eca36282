"""A single command's compute apart from its start-up (:func:`station.core.timing.time_stage`)."""

import pytest

from station.core.timing import StageTiming, duration, time_stage


class Counting:
    """A stage that counts how often it was made and called, and returns its call number."""

    made = 0

    def __init__(self) -> None:
        Counting.made += 1
        self.calls = 0

    def __call__(self, x: int) -> tuple[int, int]:
        self.calls += 1
        return x, self.calls


def test_the_stage_is_made_once_and_the_second_call_is_the_result():
    Counting.made = 0
    result, timing = time_stage("count", Counting, lambda stage: stage(7))
    assert result == (7, 2) and Counting.made == 1
    assert timing.name == "count" and timing.first_ms >= 0 and timing.compute_ms >= 0


@pytest.mark.parametrize(
    "first_ms, compute_ms, line",
    [
        (1904.1, 4.1, "normals: 4.1 ms compute (start-up 1.9 s: OpenCL build)"),
        (400.0, 250.0, "normals: 250 ms compute (start-up 150 ms: OpenCL build)"),
        (3.0, 3.2, "normals: 3.2 ms compute (start-up 0.0 ms: OpenCL build)"),  # noise: never negative
    ],
)
def test_the_line_says_compute_then_start_up(first_ms, compute_ms, line):
    assert StageTiming("normals", first_ms, compute_ms).describe("OpenCL build") == line


@pytest.mark.parametrize(
    "ms, text", [(0.04, "0.0 ms"), (99.94, "99.9 ms"), (950, "950 ms"), (10_800, "10.8 s")]
)
def test_durations_read_as_a_person_reads_them(ms, text):
    assert duration(ms) == text
