from pathlib import Path

import numpy as np

from mission.contact import ContactDetector

FIXTURES = Path(__file__).parent / "fixtures"


def replay(name: str, rearm_after_s: float | None = None) -> list[float]:
    trace = np.loadtxt(FIXTURES / name, delimiter=",")
    detector = ContactDetector()
    detector.arm()
    fired = []
    for t, _ax, ay, _az in trace:
        event = detector.feed(t, ay)
        if event is not None:
            fired.append(event.time_s)
        if rearm_after_s is not None and fired and t > fired[-1] + rearm_after_s and not detector.armed:
            detector.arm()
    return fired


def test_one_touch_fires_once():
    fired = replay("imu_touch.csv")
    assert len(fired) == 1
    assert 7.5 < fired[0] < 8.3  # the recorded touch (paint mark at ~7.88 s)


def test_rearming_after_the_spike_does_not_double_count():
    assert len(replay("imu_touch.csv", rearm_after_s=0.5)) == 1


def test_fast_manoeuvres_without_contact_never_fire():
    assert replay("imu_manoeuvre.csv", rearm_after_s=0.0) == []


def test_threshold_is_a_quarter_g_in_magnitude():
    d = ContactDetector()
    d.arm()
    assert d.feed(0.0, 2.4) is None
    assert d.feed(0.004, -2.5) is not None  # |a_yb| counts, either sign
    assert d.feed(0.008, 9.0) is None  # debounced until re-armed
