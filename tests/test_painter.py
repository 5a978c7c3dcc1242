"""The painter itself: best's break-off of a spoiled approach (mission/painter.py ``_spoiled``) and the
departure from the wall before going home (mission/sortie.py ``_leave_wall``), with a real estimator,
vehicle state, MAVLink action encoder and zenoh publisher (a peer that listens and connects nowhere: no
port); the vehicle's state is written as the autopilot's telemetry would set it."""
import numpy as np
import pytest
import zenoh
from pymavlink.dialects.v20 import common as mavlink

from dotpaint import bus
from dotpaint.bus import MissionPhase
from dotpaint.airframe import PAD_DIAMETER_M
from dotpaint.frames import STANDARD_GRAVITY_MPS2
from dotpaint.mavlink_udp import new_parser
from dotpaint.px4 import Px4Mode
from mission.actions import VehicleActions
from mission.approach import waiting_point
from mission.estimator_choice import make_estimator
from mission.estimators import RigidEstimate
from mission.painter import PaintMission
from mission.painter_types import BEST_PAINTER, BEST_VO_HOLD_GAIN_PER_S, Hold, PainterConfig, painter_config
from mission.plan import PlannedDot
from mission.publisher import StatePublisher
from mission.vehicle_state import VehicleState

@pytest.fixture(scope="module")
def session():
    with zenoh.open(bus.loopback_config()) as s:
        yield s


def _mission(session, localization: str = "gt", kind: str = "drawing", dots: int = 1,
             sent: list | None = None, battery: float = 1.0, painted_before: int = 0) -> tuple[PaintMission, VehicleState]:
    """``sent``: collects the MAVLink commands the painter sends; ``battery``: the pack as the first dot begins;
    ``painted_before``: dots already painted before the ``dots`` to fly (the plan's first ones)."""
    vehicle = VehicleState(armed=True, mode=Px4Mode.OFFBOARD, battery_fraction=1.0, battery_seen=True)
    estimator = make_estimator("best", RigidEstimate(np.array([0.0, -1.1, 0.04]), 0.0, 0))
    send = (lambda msg: None) if sent is None else sent.append
    mission = PaintMission(painter_config("best", localization), estimator,
                           VehicleActions(send, new_parser(255, 191), vehicle),
                           StatePublisher(session, "painter"), vehicle)
    mission.load([PlannedDot(i, kind, np.array([0.1 * i, 0.0, 1.5]), i) for i in range(painted_before + dots)])
    for state in mission.states[:painted_before]:
        state.painted = True
    mission.lever = None  # the pad is where the centre of gravity says (a level drone)
    vehicle.battery_fraction = battery
    mission.next_dot(0.0)
    assert mission.phase == MissionPhase.GOTO
    return mission, vehicle


def _at(vehicle: VehicleState, mission: PaintMission, travelled_m: float, cross_m: np.ndarray, time_s: float,
        velocity_rho_mps=(0.0, 0.0, 0.0)) -> None:
    direction = mission.estimator.approach_direction_rho(mission.plan[0].ref_w)
    vehicle.set_position(mission._waiting_point() + travelled_m * direction + cross_m, np.array(velocity_rho_mps),
                         time_s)
    vehicle.time_s = vehicle.autopilot_position_time_s = time_s  # the autopilot streams its position
    mission.tick(time_s)


def _approach(session, cross_m, velocity=(0.0, 0.3, 0.0), localization="gt", kind="drawing", dots=1,
              sent=None, battery=1.0, painted_before=0) -> tuple[PaintMission, VehicleState]:
    """Settle at the waiting point, then be 1 cm inside the decision distance with ``cross_m`` off the line."""
    mission, vehicle = _mission(session, localization, kind, dots, sent, battery, painted_before)
    for k in range(40):  # settle_time_s at the waiting point
        _at(vehicle, mission, 0.0, np.zeros(3), 0.02 * k)
    assert mission.phase == MissionPhase.APPROACH
    standoff = mission.config.standoff_m
    _at(vehicle, mission, standoff - 0.15, np.zeros(3), 1.0, velocity)  # before the decision point: nothing
    assert mission.phase == MissionPhase.APPROACH
    _at(vehicle, mission, standoff - 0.09, np.asarray(cross_m, float), 1.2, velocity)
    return mission, vehicle


def test_an_approach_on_the_line_goes_on_to_the_touch(session):
    mission, _ = _approach(session, [0.005, 0.0, -0.005])
    assert mission.phase == MissionPhase.APPROACH and mission.detector.armed


def test_an_approach_off_by_more_than_the_pad_s_radius_is_flown_again_from_30_cm(session):
    radius = PAD_DIAMETER_M / 2
    mission, vehicle = _approach(session, [1.5 * radius, 0.0, 0.0])
    assert mission.phase == MissionPhase.RETREAT and mission.detector.armed  # a touch while backing off still counts
    standoff, back = mission.config.standoff_m, mission.config.retreat_distance_m
    _at(vehicle, mission, standoff - back + 0.02, np.zeros(3), 1.4)  # still backing off
    assert mission.phase == MissionPhase.RETREAT
    _at(vehicle, mission, standoff - back - 0.02, np.zeros(3), 1.6)  # past the start of the last stretch
    assert mission.phase == MissionPhase.GOTO and not mission.detector.armed
    _at(vehicle, mission, standoff - back, np.zeros(3), 1.62)  # there and still: no settling needed
    assert mission.phase == MissionPhase.APPROACH and mission.detector.armed and not mission.states[0].painted


def test_the_break_off_judges_where_the_error_is_going(session):
    """On the line now, but drifting across it at 10 cm/s: 0.3 s from the touch it will be 3 cm off."""
    mission, _ = _approach(session, [0.0, 0.0, 0.0], velocity=(0.10, 0.3, 0.0))
    assert mission.phase == MissionPhase.RETREAT


def test_in_vo_an_approach_is_never_broken_off(session):
    mission, _ = _approach(session, [0.05, 0.0, 0.0], localization="vo")
    assert mission.config.abort_cross_track_m is None and mission.phase == MissionPhase.APPROACH


def test_a_touch_while_backing_off_is_the_dot_s_contact(session):
    """The wall nearer than the estimate said (a segment no contact has measured yet): the pad reaches it
    before the back-off has stopped the approach; that mark is the dot's, painted once, not a stray mark."""
    mission, vehicle = _approach(session, [PAD_DIAMETER_M, 0.0, 0.0])
    assert mission.phase == MissionPhase.RETREAT
    mission.imu(1.22, 0.5 * STANDARD_GRAVITY_MPS2)  # the pad hits the wall: |a_yb| over 0.25 g
    assert mission.states[0].painted and mission.states[0].contact_time_s == 1.22
    assert mission.phase == MissionPhase.RETREAT and not mission.detector.armed  # the ordinary back-off of a contact
    assert mission.states[0].contact_rho is not None  # and the wall estimate was given it


@pytest.mark.parametrize("painted_before,back_off", [(0, "standoff_m"), (1, "retreat_distance_m")],
                         ids=["first touch", "second"])
def test_before_two_contacts_a_touch_backs_off_to_the_waiting_line(session, painted_before, back_off):
    """The first transit crosses the drawing on a wall whose angle no contact has measured: it starts from the
    standoff; once two contacts have measured it, the short retreat is enough."""
    mission, _ = _approach(session, [0.0, 0.0, 0.0], dots=2, painted_before=painted_before)
    mission.imu(1.22, 0.5 * STANDARD_GRAVITY_MPS2)  # the touch
    assert mission.phase == MissionPhase.RETREAT
    contact = np.array(mission.states[painted_before].contact_rho)
    direction = mission.estimator.approach_direction_rho(mission.plan[painted_before].ref_w)
    assert np.allclose(contact - mission.hold.position_rho_m, getattr(mission.config, back_off) * direction)


def test_the_break_off_acts_on_every_wall_model_in_gt_only():
    assert painter_config("best", "gt").abort_cross_track_m == PAD_DIAMETER_M / 2
    assert painter_config("best", "vo").abort_cross_track_m is None
    assert painter_config("paper", "gt").abort_cross_track_m is None


def test_best_holds_the_approach_line_less_stiffly_on_the_tracker_and_the_paper_keeps_its_own():
    assert painter_config("best", "gt").hold_gain_per_s == BEST_PAINTER["hold_gain_per_s"]
    assert painter_config("best", "vo").hold_gain_per_s == BEST_VO_HOLD_GAIN_PER_S
    assert painter_config("paper", "vo").hold_gain_per_s == PainterConfig().hold_gain_per_s


def test_a_registration_dot_is_never_broken_off(session):
    """Before its first contacts only the operator's placement says where the wall is: 10 cm may be past it."""
    mission, _ = _approach(session, [0.05, 0.0, 0.0], kind="registration")
    assert mission.phase == MissionPhase.APPROACH


def _commands(sent: list) -> list[int]:
    return [m.command for m in sent if m.get_type() == "COMMAND_LONG"]


@pytest.mark.parametrize("dots,battery,home", [(1, 1.0, MissionPhase.RETURN), (2, 0.2, MissionPhase.SORTIE_END)],
                         ids=["done", "battery"])
def test_going_home_from_a_retreat_backs_off_to_the_waiting_distance_first(session, dots, battery, home):
    """RTL climbs where it is: asked at the end of a retreat (0.3 m from the touch) it would climb beside the
    wall.  The painter first holds the waiting points' distance, straight back along the approach line."""
    sent = []
    mission, vehicle = _approach(session, [0.0, 0.0, 0.0], dots=dots, sent=sent, painted_before=1)
    mission.imu(1.22, 0.5 * STANDARD_GRAVITY_MPS2)  # the touch
    assert mission.phase == MissionPhase.RETREAT
    vehicle.battery_fraction = battery
    hold = mission.hold.position_rho_m.copy()
    vehicle.set_position(hold, np.zeros(3), 2.0)
    vehicle.time_s = 2.0
    mission.tick(2.0)
    assert mission.phase == MissionPhase.DEPART and mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH not in _commands(sent)
    direction = mission.estimator.approach_direction_rho(mission.plan[0].ref_w)
    start = waiting_point(mission.estimator, mission.plan[0].ref_w, mission.config.standoff_m)
    depart = mission.tick(2.02).position_rho_m
    assert abs((depart - start) @ direction) < 1e-9  # on the waiting points' plane
    assert np.linalg.norm(np.cross(depart - hold, direction)) < 1e-9  # straight back
    vehicle.set_position(depart + 0.2 * direction + [0.0, 0.0, 0.1], np.zeros(3), 3.0)  # not there: nearer
    vehicle.time_s = 3.0
    mission.tick(3.0)
    assert mission.phase == MissionPhase.DEPART
    off_line = np.cross(direction, [0.0, 0.0, 1.0])  # gusts moved it along the wall: as far from it is enough
    vehicle.set_position(depart + 0.15 * off_line, np.zeros(3), 4.0)
    vehicle.time_s = 4.0
    mission.tick(4.0)
    assert mission.phase == home and mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH in _commands(sent)


def test_going_home_from_the_waiting_distance_is_at_once(session):
    sent = []
    mission, vehicle = _mission(session, sent=sent)
    mission.phase, mission.current = MissionPhase.RETREAT, 0
    mission.states[0].painted = True
    mission.hold = Hold(mission._waiting_point(), 0.0)
    vehicle.set_position(mission.hold.position_rho_m, np.zeros(3), 1.0)
    vehicle.time_s = 1.0
    mission.tick(1.0)
    assert mission.phase == MissionPhase.RETURN and mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH in _commands(sent)


@pytest.mark.parametrize("dots,home", [(1, MissionPhase.RETURN), (2, MissionPhase.SORTIE_END)], ids=["last", "more"])
def test_a_failsafe_landing_while_leaving_the_wall_flies_no_empty_sortie(session, dots, home):
    """The autopilot's battery failsafe lands the drone while it backs off: with every dot painted the mission
    follows it home and completes (it used to wait for a fresh pack and fly a second sortie for nothing)."""
    mission, vehicle = _approach(session, [0.0, 0.0, 0.0], dots=dots, painted_before=1)
    mission.imu(1.22, 0.5 * STANDARD_GRAVITY_MPS2)
    vehicle.battery_fraction = 0.1
    vehicle.set_position(mission.hold.position_rho_m, np.zeros(3), 2.0)
    vehicle.time_s = 2.0
    mission.tick(2.0)
    assert mission.phase == MissionPhase.DEPART
    vehicle.mode = Px4Mode.LAND
    vehicle.time_s = 3.5
    mission.tick(3.5)
    assert mission.phase == home


@pytest.mark.parametrize("left,phase", [(0.50, MissionPhase.GOTO), (0.40, MissionPhase.DEPART)], ids=["enough", "short"])
def test_a_dot_is_begun_only_if_the_pack_keeps_the_reserve_after_it(session, left, phase):
    """A dot that took the pack from 60 % to ``left``: the next, costing as much, is begun only if the pack
    would still hold the 25 % reserve (seen with a 40 mAh pack: a dot begun at 26 % ran into the autopilot's
    failsafe, whose RTL climbs beside the wall)."""
    mission, vehicle = _approach(session, [0.0, 0.0, 0.0], dots=2, battery=0.60, painted_before=1)
    mission.imu(1.22, 0.5 * STANDARD_GRAVITY_MPS2)  # the touch
    vehicle.battery_fraction = left
    vehicle.set_position(mission.hold.position_rho_m, np.zeros(3), 2.0)
    vehicle.time_s = 2.0
    mission.tick(2.0)
    assert left > mission.config.return_battery_fraction and mission.phase == phase
    if phase == MissionPhase.DEPART:
        assert mission.sortie.after_departure == MissionPhase.SORTIE_END and not mission.states[-1].painted


def test_a_stretch_is_not_flown_again_below_the_reserve(session):
    """A break-off is part of its dot: backing off from it with the pack below the reserve, the painter leaves the
    wall for a fresh pack instead of flying the stretch again (seen: 13 % after a break-off, then the autopilot's
    emergency landing)."""
    mission, vehicle = _approach(session, [1.5 * PAD_DIAMETER_M / 2, 0.0, 0.0])
    assert mission.phase == MissionPhase.RETREAT
    vehicle.battery_fraction = 0.2
    standoff, back = mission.config.standoff_m, mission.config.retreat_distance_m
    _at(vehicle, mission, standoff - back - 0.02, np.zeros(3), 1.6)  # past the start of the last stretch
    assert mission.phase == MissionPhase.DEPART and mission.sortie.after_departure == MissionPhase.SORTIE_END
    assert not mission.states[0].painted


@pytest.mark.parametrize("phase", [MissionPhase.SORTIE_END, MissionPhase.RETURN], ids=["more", "last"])
def test_an_autopilot_that_leaves_its_return_in_the_air_is_asked_again(session, phase):
    """Real PX4, vo, the mission computer killed: PX4 landed blind on losing its external vision, then went back
    to OFFBOARD once the restarted computer's vision came back, and sat there armed (the mission waited for ever)."""
    from mission.vehicle_state import LANDED_IN_AIR
    sent: list = []
    mission, vehicle = _mission(session, sent=sent)
    vehicle.landed_state, vehicle.mode = LANDED_IN_AIR, Px4Mode.LAND
    mission.sortie.go_home(1.0, phase)  # the failsafe followed home: LAND is a return, nothing to send
    assert mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH not in _commands(sent)
    vehicle.mode = Px4Mode.OFFBOARD  # the failsafe cleared, PX4 back in the operator's mode
    vehicle.time_s = 1.5
    mission.tick(1.5)
    assert mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH not in _commands(sent)  # not before a second
    vehicle.time_s = 2.5
    mission.tick(2.5)
    assert _commands(sent).count(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 1 and mission.phase == phase
    vehicle.mode = Px4Mode.RTL
    vehicle.time_s = 3.0
    mission.tick(3.0)
    assert _commands(sent).count(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 1  # done: not asked again


def test_an_approach_breaks_off_when_the_autopilot_stops_streaming_its_position(session):
    """Its vision lost, it dead-reckons: the mission never flies at the wall on that (vo: fail-vio-off)."""
    mission, vehicle = _approach(session, [0.0, 0.0, 0.0])
    assert mission.phase == MissionPhase.APPROACH
    vehicle.set_position(vehicle.position_rho_m, vehicle.velocity_rho_mps, 1.8)
    vehicle.time_s = 1.8  # 0.6 s since the autopilot's last LOCAL_POSITION_NED
    mission.tick(1.8)
    assert mission.phase == MissionPhase.RETREAT and "lost its position" in mission.message
