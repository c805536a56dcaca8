"""eval.timing: the benchmarks' shared wall-clock helper."""
import pytest

from eval.timing import best_of, wall_times


def test_wall_times_calls_setup_before_every_call_and_warms_up_once():
    log = []
    times = wall_times(lambda: log.append("fn"), 3, setup=lambda: log.append("setup"))
    assert len(times) == 3 and all(t >= 0.0 for t in times)
    assert log == ["setup", "fn"] * 4  # one untimed warm-up, then three timed calls


def test_wall_times_without_warmup():
    calls = []
    wall_times(lambda: calls.append(1), 2, warmup=False)
    assert len(calls) == 2


def test_best_of_is_the_shortest_call(monkeypatch):
    import eval.timing
    clock = [0.0]
    monkeypatch.setattr(eval.timing.time, "perf_counter", lambda: clock[0])  # a fake clock: no sleeps, no load
    durations = iter([5.0, 3.0, 1.0, 2.0])  # warm-up, then 3 / 1 / 2 s

    def fn():
        clock[0] += next(durations)
    assert best_of(fn, 3) == 1.0


@pytest.mark.parametrize("bad", [0, -1, 2.0, True])
def test_repeats_must_be_a_positive_int(bad):
    with pytest.raises(ValueError, match="repeats must be an int >= 1"):
        wall_times(lambda: None, bad)
