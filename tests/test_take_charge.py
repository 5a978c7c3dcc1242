"""How a (re)started mission computer takes charge (:meth:`mission.sortie.Sortie.take_charge`): from the vehicle's
observed state alone, in every state a restart can find it, in simulated time.  A real painter, estimator,
action encoder; no zenoh (what it publishes is kept by :class:`Published`); the vehicle's state is set as the
autopilot's telemetry sets it, and the commands the painter sends are read back from their MAVLink frames."""
import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from dotpaint.bus import MissionPhase
from dotpaint.mavlink_udp import new_parser
from dotpaint.px4 import Px4Mode
from mission.actions import VehicleActions
from mission.estimator_choice import make_estimator
from mission.estimators import RigidEstimate
from mission.painter import PaintMission
from mission.painter_types import painter_config
from mission.plan import PlannedDot
from mission.vehicle_state import LANDED_IN_AIR, LANDED_ON_GROUND, VehicleState

NOW_S = 10.0


class Published:
    """The painter's publications, the last of each (mission.publisher.Publishing)."""

    def __init__(self):
        self.dots, self.estimate, self.model, self.status = {}, None, None, None

    def dot(self, state):
        self.dots[state.index] = state

    def wall_estimate(self, estimate):
        self.estimate = estimate

    def wall(self, model):
        self.model = model

    def mission_status(self, status):
        self.status = status


def take_charge(armed, mode, landed, battery=1.0, painted=0, dots=3):
    """A mission of ``dots`` with the first ``painted`` painted, taking charge of a vehicle in that state:
    (the phase it chose, the MAVLink commands it sent)."""
    vehicle = VehicleState(armed=armed, mode=mode, landed_state=landed, battery_fraction=battery, battery_seen=True,
                           heartbeats=1, autopilot_position_time_s=NOW_S, time_s=NOW_S)
    sent = []
    mission = PaintMission(painter_config("best", "gt"), make_estimator("best", RigidEstimate(
        np.array([0.0, -1.1, 0.04]), 0.0, 0)), VehicleActions(sent.append, new_parser(255, 191), vehicle),
        Published(), vehicle)
    mission.load([PlannedDot(i, "drawing", np.array([0.1 * i, 0.0, 1.5]), i) for i in range(dots)])
    for state in mission.states[:painted]:
        state.painted, state.contact_rho, state.sortie = True, [0.1 * state.index, 0.8, 1.5], 1
    mission.sortie.number = 1 if painted else 0
    mission.phase = MissionPhase.CONFIGURE
    mission.sortie.take_charge(NOW_S)
    return mission, [m.command for m in sent if m.get_type() == "COMMAND_LONG"]


CASES = {  # the vehicle's state -> the phase chosen, the command sent (None: nothing to send)
    "climbing": ((True, Px4Mode.TAKEOFF, LANDED_IN_AIR), {}, MissionPhase.TAKEOFF, None),
    "returning": ((True, Px4Mode.RTL, LANDED_IN_AIR), {"painted": 1}, MissionPhase.SORTIE_END, None),
    "landing after the last dot": ((True, Px4Mode.LAND, LANDED_IN_AIR), {"painted": 3}, MissionPhase.RETURN, None),
    "holding in the air": ((True, Px4Mode.LOITER, LANDED_IN_AIR), {"painted": 1}, MissionPhase.OFFBOARD, None),
    "flying offboard (at the wall, perhaps)": ((True, Px4Mode.OFFBOARD, LANDED_IN_AIR), {"painted": 1},
                                               MissionPhase.OFFBOARD, None),
    "armed on the pad, charged": ((True, Px4Mode.LOITER, LANDED_ON_GROUND), {}, MissionPhase.TAKEOFF,
                                  mavlink.MAV_CMD_NAV_TAKEOFF),
    "armed on the pad, below the reserve": ((True, Px4Mode.LOITER, LANDED_ON_GROUND), {"battery": 0.2},
                                            MissionPhase.SORTIE_END, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    "armed on the pad, all painted": ((True, Px4Mode.LOITER, LANDED_ON_GROUND), {"painted": 3}, MissionPhase.RETURN,
                                      mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    "disarmed, all painted": ((False, Px4Mode.LOITER, LANDED_ON_GROUND), {"painted": 3}, MissionPhase.COMPLETE, None),
    "disarmed, below the reserve": ((False, Px4Mode.LOITER, LANDED_ON_GROUND), {"battery": 0.2}, MissionPhase.SWAP,
                                    None),
    "disarmed, charged": ((False, Px4Mode.LOITER, LANDED_ON_GROUND), {"painted": 1}, MissionPhase.ARM,
                          mavlink.MAV_CMD_COMPONENT_ARM_DISARM),
}


@pytest.mark.parametrize("case", CASES)
def test_a_restart_takes_charge_from_what_the_vehicle_shows(case):
    state, extra, phase, command = CASES[case]
    mission, commands = take_charge(*state, **extra)
    assert mission.phase == phase, mission.message
    assert commands == ([] if command is None else [command])


def test_nothing_is_decided_before_the_vehicle_is_known():
    """No heartbeat, landed state, battery or position yet: it waits (a guess could arm a flying vehicle)."""
    mission, commands = take_charge(True, Px4Mode.LOITER, 0)
    assert mission.phase == MissionPhase.CONFIGURE and commands == []


def test_a_sortie_begun_before_the_restart_is_not_counted_twice():
    """Armed on the pad: a new sortie if the current one has a contact, else the journaled one continues (a
    restart between its journal line and the take-off)."""
    mission, _ = take_charge(True, Px4Mode.LOITER, LANDED_ON_GROUND, painted=1)
    assert mission.phase == MissionPhase.TAKEOFF and mission.sortie.number == 2  # sortie 1 had a contact
    mission.sortie.take_charge(NOW_S)  # restarted again before any contact of sortie 2
    assert mission.sortie.number == 2
    mission.states[1].painted, mission.states[1].sortie = True, 2
    mission.sortie.take_charge(NOW_S)
    assert mission.sortie.number == 3


def test_a_take_over_in_the_air_holds_backed_off_from_the_wall():
    """The pad may be on the wall when a restart finds the vehicle in the air: it holds backed off along the next
    dot's approach before painting on (through RETREAT once OFFBOARD is confirmed)."""
    mission, _ = take_charge(True, Px4Mode.OFFBOARD, LANDED_IN_AIR, painted=1)
    back = mission.estimator.approach_direction_rho(mission.ref())
    assert mission.hold.backing_off
    assert np.allclose(mission.hold.position_rho_m,
                       mission.vehicle.position_rho_m - mission.config.retreat_distance_m * back)
