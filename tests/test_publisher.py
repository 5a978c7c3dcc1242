"""The late joiner's answer is what was published, whole: the painter goes on changing its dot objects
after publishing them, and zenoh answers the query on its own thread."""
import zenoh

from dotpaint import bus
from mission.publisher import StatePublisher


def test_a_late_joiner_reads_each_dot_as_it_was_last_published():
    with zenoh.open(bus.loopback_config()) as session:
        publisher = StatePublisher(session, "snapshots")
        dot = bus.DotState(0, "drawing", [0.0, 0.0, 1.5], [0.0, -1.1, 1.5])
        publisher.dot(dot)
        dot.painted, dot.contact_rho = True, [0.01, -0.79, 1.5]  # the painter, half way through a contact
        dot.target_rho[1] = -0.8
        replies = bus.query_json(session, bus.mission_state_key("snapshots"))
    assert len(replies) == 1
    answered = bus.from_dict(bus.MissionSnapshot, replies[0]).dots
    assert answered == [bus.DotState(0, "drawing", [0.0, 0.0, 1.5], [0.0, -1.1, 1.5])]
