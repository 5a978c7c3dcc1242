"""The ground crew swaps a used pack wherever the drone came down, and puts the drone back on its pad."""
import numpy as np

from dotpaint.scenario import load_scenario
from sim_bridge import world
from sim_bridge.battery import BatteryParams
from sim_bridge.crew import GroundCrew
from sim_bridge.vehicle import CONTROL_DT_S, SimVehicle


def vehicle_and_crew(swap_time_s: float, said: list | None = None) -> tuple[SimVehicle, GroundCrew]:
    """A drone on its pad with a used pack (5 %), motors off, and a crew that puts it back exactly."""
    flat = load_scenario("flat")
    vehicle = SimVehicle(world.Placement(0.0, -1.1, 0.0), seed=1, battery=BatteryParams(flat.battery.capacity_mah))
    crew = GroundCrew(vehicle, swap_time_s=swap_time_s, placement_scatter_m=0.0, rng=np.random.default_rng(1),
                      status_text=lambda severity, text: said.append(text) if said is not None else None)
    vehicle.battery.set_remaining(0.05)
    vehicle.write_motors([0.0] * 4)
    return vehicle, crew


def test_a_drone_landed_away_from_its_pad_is_swapped_and_carried_back():
    """A battery failsafe lands the drone where it is (at the wall, 1.7 m out): the crew walks over."""
    said = []
    vehicle, crew = vehicle_and_crew(0.5, said)
    vehicle.place_on_pad(1.7, 0.0, 0.0)  # on the floor, 1.7 m from the pad
    for _ in range(200):  # 0.8 s, disarmed
        crew.step(armed=False)
        vehicle.step(CONTROL_DT_S)
    position, _ = vehicle.true_pose_w()
    assert vehicle.battery.remaining_fraction() == 1.0 and said == ["Battery swapped, paint refilled"]
    assert np.linalg.norm(position[:2] - vehicle.origin_w[:2]) < 0.01


def test_no_swap_while_armed():
    vehicle, crew = vehicle_and_crew(0.1)
    for _ in range(100):  # 0.4 s
        crew.step(armed=True)
        vehicle.step(CONTROL_DT_S)
    assert vehicle.battery.remaining_fraction() < 0.1


def test_a_drone_tipped_over_is_swapped_and_put_back_on_its_legs():
    """A failsafe landing at the wall can leave the drone on its side: the crew swaps it too, and puts it
    back upright (the autopilot realigns its attitude estimate before arming: test_vision_source)."""
    vehicle, crew = vehicle_and_crew(0.2)
    vehicle.data.qpos[2] += 0.15  # lifted, and on its side: it falls and lies there
    vehicle.data.qpos[3:7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]
    for _ in range(500):  # 2 s
        crew.step(armed=False)
        vehicle.step(CONTROL_DT_S)
    position, r_w_flu = vehicle.true_pose_w()
    assert vehicle.battery.remaining_fraction() == 1.0 and r_w_flu[2, 2] > 0.999
    assert np.linalg.norm(position[:2] - vehicle.origin_w[:2]) < 0.01


def test_a_drone_rocked_now_and_then_is_swapped_in_the_swap_time():
    """Gusts rock a drone whose hull hangs over the pad's edge: its rate passes the tick-by-tick threshold
    for a moment every few seconds, and it stays where it is. The crew judges "still" by how far it moved over
    the swap time (a crew that restarted its wait at every such moment never came: a mission failed so)."""
    said = []
    vehicle, crew = vehicle_and_crew(10.0, said)
    for tick in range(int(12.0 / CONTROL_DT_S)):
        if tick % int(2.0 / CONTROL_DT_S) == 100:  # every 2 s: a tap, 0.1 rad/s about x
            vehicle.data.qvel[3] = 0.1
        crew.step(armed=False)
        vehicle.step(CONTROL_DT_S)
    assert vehicle.battery.remaining_fraction() == 1.0 and said == ["Battery swapped, paint refilled"]


def test_a_drone_still_sliding_is_not_swapped():
    """Creeping a few mm/s (under the tick-by-tick threshold; ~4 cm over the swap time): the crew waits."""
    vehicle, crew = vehicle_and_crew(30.0)
    for _ in range(int(31.0 / CONTROL_DT_S)):
        crew.step(armed=False)
        vehicle.data.qvel[0] = 0.003  # pushed along, against the pad's friction
        vehicle.step(CONTROL_DT_S)
    assert vehicle.battery.remaining_fraction() < 0.1
