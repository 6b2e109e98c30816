"""Every fault knob of the emulator node is observable at the driver; wire time and link delay."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from drivers_support import bench_file

from drivers import codec
from drivers.base import Box, Health
from hil.loop.bench import load_bench
from hil.loop.boxes import open_box

N = 1000
RATE = 0.1


def _box(tmp: Path, faults: dict[str, Any], **box: Any) -> Box:
    path = bench_file(tmp, emulator={"ideal": True, "faults": {"enabled": True, "seed": 7,
                                                                **faults}},
                      box={"can": {"channel": f"faults-{tmp.name}"}, **box})
    return open_box(load_bench(path))


def _run(box: Box, n: int = N, volts: float = 3.0) -> tuple[list[Any], Health]:
    out = []
    for k in range(n):
        out.append(box.cycle(k, volts, 0.01))
    return out, box.health()


def _binomial_ok(count: int, n: int = N, p: float = RATE) -> bool:
    sd = (n * p * (1 - p)) ** 0.5
    return abs(count - n * p) < 5 * sd


def test_no_faults_no_counts(tmp_path: Path) -> None:
    with _box(tmp_path, {}) as box:
        samples, h = _run(box)
    assert all(s is not None for s in samples)
    assert (h.late, h.lost, h.bad) == (0, 0, 0)


def test_drop_is_lost(tmp_path: Path) -> None:
    with _box(tmp_path, {"drop_rate": RATE}) as box:
        samples, h = _run(box)
    missing = sum(s is None for s in samples)
    assert missing == h.lost and _binomial_ok(h.lost)
    assert (h.late, h.bad) == (0, 0)


def test_duplicate_is_late(tmp_path: Path) -> None:
    with _box(tmp_path, {"duplicate_rate": RATE}) as box:
        samples, h = _run(box)
    assert all(s is not None for s in samples) and h.lost == 0
    assert _binomial_ok(h.late) and h.bad == 0


def test_corrupt_is_bad_and_lost(tmp_path: Path) -> None:
    with _box(tmp_path, {"corrupt_rate": RATE}) as box:
        _, h = _run(box)
    assert h.bad == h.lost and _binomial_ok(h.bad)
    assert h.late == 0


def test_delay_is_lost_then_late(tmp_path: Path) -> None:
    with _box(tmp_path, {"delay_rate": RATE, "delay_cycles": 3}) as box:
        _, h = _run(box)
    assert _binomial_ok(h.lost)
    assert h.late == pytest.approx(h.lost, abs=3)   # each delayed sample shows up later
    assert h.bad == 0


def test_reorder_is_lost_then_late(tmp_path: Path) -> None:
    with _box(tmp_path, {"reorder_rate": RATE}) as box:
        samples, h = _run(box)
    assert _binomial_ok(h.lost) and h.late == pytest.approx(h.lost, abs=2)
    # a reordered sample is never taken for the next cycle's
    seqs = [s.seq for s in samples if s is not None]
    assert seqs == sorted(seqs)


def test_faults_are_deterministic(tmp_path: Path) -> None:
    counts = []
    for i in range(2):
        d = tmp_path / str(i)
        d.mkdir()
        with _box(d, {"drop_rate": RATE, "duplicate_rate": RATE}) as box:
            samples, h = _run(box, 300)
        counts.append(([s is None for s in samples], h.lost, h.late))
    assert counts[0] == counts[1]


def test_heartbeat_stop_is_seen(tmp_path: Path) -> None:
    with _box(tmp_path, {"heartbeat_stop_at_cycle": 5}, heartbeat_timeout_s=0.2,
              heartbeat_period_s=0.02) as box:
        assert box.health().alive
        t_end = time.monotonic() + 0.5
        k = 0
        while time.monotonic() < t_end:
            assert box.cycle(k, 1.0, 0.01) is not None     # samples keep coming
            k += 1
        assert not box.health().alive


def test_heartbeat_keeps_coming_without_the_knob(tmp_path: Path) -> None:
    with _box(tmp_path, {}, heartbeat_timeout_s=0.2, heartbeat_period_s=0.02) as box:
        t_end = time.monotonic() + 0.5
        k = 0
        while time.monotonic() < t_end:
            box.cycle(k, 1.0, 0.01)
            k += 1
        assert box.health().alive


def test_knobs_of_disabled_faults_do_nothing(tmp_path: Path) -> None:
    path = bench_file(tmp_path, emulator={"ideal": True, "faults": {
        "enabled": False, "drop_rate": 0.5, "duplicate_rate": 0.5, "corrupt_rate": 0.5,
        "heartbeat_stop_at_cycle": 5}},
        box={"can": {"channel": f"faults-{tmp_path.name}"}, "heartbeat_timeout_s": 0.2,
             "heartbeat_period_s": 0.02})
    with open_box(load_bench(path)) as box:
        t_end = time.monotonic() + 0.5
        k = 0
        while time.monotonic() < t_end:
            assert box.cycle(k, 1.0, 0.01) is not None
            k += 1
        h = box.health()
    assert h.alive and (h.late, h.lost, h.bad) == (0, 0, 0)


def test_frozen_sensor_is_flagged_and_constant(tmp_path: Path) -> None:
    with _box(tmp_path, {"freeze_sensor_at_cycle": 100}) as box:
        samples = [box.cycle(k, 2.0 + 3.0 * np.sin(k / 20), 0.01) for k in range(300)]
    assert all(s is not None for s in samples)
    before = [s for s in samples[:100] if s is not None]
    after = [s for s in samples[100:] if s is not None]
    assert not any(s.status & codec.Status.SENSOR_FROZEN for s in before)
    assert all(s.status & codec.Status.SENSOR_FROZEN for s in after)
    assert len({s.code for s in after}) == 1 and len({s.code for s in before}) > 50


def test_canopen_stale_command_flag(tmp_path: Path) -> None:
    path = bench_file(tmp_path, emulator={"ideal": True},
                      box={"cycle": "canopen", "can": {"channel": f"stale-{tmp_path.name}"}})
    with open_box(load_bench(path)) as box:
        box.write(1, 1.0)
        box.sync(1)
        fresh = box.read(1, 0.01)
        box.sync(1)                      # SYNC without a new command: the old one is held
        stale = box.read(1, 0.01)
    assert fresh is not None and not fresh.status & codec.Status.STALE_COMMAND
    assert stale is not None and stale.status & codec.Status.STALE_COMMAND


def test_standing_for_a_1mbit_link_adds_its_wire_time(tmp_path: Path) -> None:
    path = bench_file(tmp_path, base="emulated-can1m.yaml", emulator={"ideal": True},
                      box={"can": {"channel": f"wire-{tmp_path.name}"}})
    bench = load_bench(path)
    with open_box(bench) as box:
        box.cycle(0, 1.0, 0.1)
        n = 200
        t0 = time.perf_counter()
        for k in range(1, n + 1):
            assert box.cycle(k, 1.0, 0.1) is not None
        per_cycle = (time.perf_counter() - t0) / n
    assert per_cycle >= 275e-6                   # the CANopen cycle's worst-case wire time
    assert per_cycle < 275e-6 + 2e-3


def test_link_delay_samples_shift_the_response(tmp_path: Path) -> None:
    def step(delay: int) -> list[int]:
        d = tmp_path / f"d{delay}"
        d.mkdir()
        path = bench_file(d, emulator={"ideal": True},
                          box={"link": {"delay_samples": delay},
                               "can": {"channel": f"delay{delay}-{tmp_path.name}"}})
        with open_box(load_bench(path)) as box:
            out = []
            for k in range(40):
                s = box.cycle(k, 0.0 if k < 5 else 4.0, 0.01)
                assert s is not None
                out.append(s.code)
        return out

    y0, y3 = step(0), step(3)
    assert y0[:6] == [0] * 6 and y0[6] > 0       # command of cycle 5 seen at SYNC 6
    assert y3[3:] == y0[:-3]


def test_health_between_sync_and_read_keeps_the_sample(tmp_path: Path) -> None:
    with _box(tmp_path, {}) as box:
        box.write(1, 1.0)                 # compact: the command is the SYNC
        assert box.health().alive
        s = box.read(1, 0.01)
        assert s is not None and s.seq == 1
        assert (box.health().late, box.health().lost) == (0, 0)


def test_idle_in_process_box_stays_alive(tmp_path: Path) -> None:
    with _box(tmp_path, {}, heartbeat_timeout_s=0.2, heartbeat_period_s=0.05) as box:
        time.sleep(0.4)                   # nobody steps the node meanwhile
        assert box.health().alive         # health() gives the node its turn
