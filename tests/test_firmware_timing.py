"""The firmware timing model (thetaplan.firmware): S-curve legs, take-off, landing, blended waypoints, speed changes.

Known answers are worked by hand from the profile's definition (docs/model.md, "Firmware"): a rest-to-rest leg
long enough to cruise at V, when the jerk J (with ramps of tj) limits the acceleration before WPNAV_ACCEL does,
takes L/V + tj + √(tj² + 4V/J); a vertical climb shaped by jerk alone takes L/V + V/A + A/J.
"""

import dataclasses

import numpy as np
import pytest

from thetaplan.errors import InputError, NotCertifiable
from thetaplan.firmware.params import ArduCopterParams, parm_text
from thetaplan.firmware.scurve import Limits, Profile
from thetaplan.mission import (
    ARDUPILOT, CMD_DO_CHANGE_SPEED, CMD_NAV_DELAY, CMD_NAV_LAND, CMD_NAV_TAKEOFF, CMD_NAV_WAYPOINT, PX4, Item,
    MissionSpec, certify_missions, fly, gather_delays,
)
from thetaplan.separation import positions_at

P = ArduCopterParams()
TJ = 2 * P.atc_input_tc  # 0.3 s: the S-curve's jerk ramps at the default ATC_INPUT_TC


def cruise_time(length, v, a=P.wpnav_accel, j=P.wpnav_jerk, tj=TJ):
    """Rest to rest over ``length`` at cruise ``v``: L/V plus the time the acceleration half takes, by hand: with the
    jerk's flat top t2 and ramps tj, the peak acceleration is j·(tj + t2) and V = peak·(tj + peak/j) without a
    constant-acceleration part; if that peak exceeds ``a``, V/a + a/j + tj."""
    peak = j * (-tj + np.sqrt(tj**2 + 4 * v / j)) / 2
    return length / v + (tj + np.sqrt(tj**2 + 4 * v / j) if peak <= a else v / a + a / j + tj)


def mission(items, firmware=ARDUPILOT, home=(0.0, 0.0, 0.0)):
    return fly("u", home, [Item(c, p, pos, seq) for seq, (c, p, pos) in enumerate(items, 1)], firmware)


def test_profile_by_hand_and_its_invariants():
    lim = Limits(5.0, P.wpnav_accel, P.wpnav_jerk, P.snap)
    assert lim.tj == pytest.approx(TJ)
    leg = Profile(100.0, lim)
    assert leg.duration == pytest.approx(cruise_time(100, 5))  # 24.782 s
    t = np.linspace(0, leg.duration, 4001)
    s, v, a = leg.at(t)
    assert s[-1] == pytest.approx(100) and v[-1] == pytest.approx(0, abs=1e-9) and v.max() == pytest.approx(5)
    assert a.max() <= P.wpnav_accel and np.all(np.diff(s) >= -1e-12)
    np.testing.assert_allclose(np.gradient(s, t), v, atol=2e-3)  # speed is the derivative of distance
    short = Profile(10.0, lim)  # too short to reach 5 m/s: the peak is whatever fits half the leg
    assert short.peak < 5 and short.at(short.duration / 2)[0] == pytest.approx(5.0)


def test_a_timeline_reads_a_legs_law_only_inside_it_with_the_same_numbers():
    """Timeline._evaluate computes a law's closed form inside (0, duration) only and copies its ends elsewhere;
    _next_start looks at the first SWITCH_FIRST steps, then the rest: both must give what evaluating every time
    gives, bit for bit."""
    from thetaplan.firmware import timing

    lim = Limits(5.0, P.wpnav_accel, P.wpnav_jerk, P.snap)
    for law in (Profile(40.0, lim), Profile(0.0, lim), timing.landing(20.0, 1.5, 0.5, 1.0, False, 0.0)):
        tau = np.concatenate([np.linspace(-3.0, law.duration + 3.0, 997), [0.0, law.duration]])
        for got, whole in zip(timing._law_at(law, tau), law.at(tau)):
            assert np.array_equal(got, whole)
    this, nxt = Profile(30.0, lim), Profile(12.0, lim)
    u, w = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    tau = np.arange(this.decel_start, this.duration, timing.SWITCH_DT)
    rem = this.duration - tau
    tau, rem = tau[rem <= nxt.accel_end], rem[rem <= nxt.accel_end]
    assert len(tau) > 4 * timing.SWITCH_FIRST
    # the first step, a later one (after the first look), never (nothing is slower than 0 m/s)
    for radius, slowest, first in ((2.0, 5.0, 0), (0.5, 5.0, 393), (2.0, 0.0, None)):
        params = dataclasses.replace(P, wpnav_radius=radius)
        ok = timing._fast_waypoint(this, u, nxt, w, params, slowest, tau, rem)
        assert (np.argmax(ok) if ok.any() else None) == first
        expected = this.duration if first is None else float(tau[first])
        assert timing._next_start(this, u, nxt, w, params, slowest) == expected


def test_a_timelines_samples_are_its_states_positions_bit_for_bit():
    """Timeline.points evaluates each piece over its own window of the (increasing) sample times; state() every
    piece at every time: the same positions, to the bit (blended corners, a hold, the landing's ramps)."""
    timeline = mission([
        (CMD_NAV_TAKEOFF, (0, 0, 0, 0), (0, 0, 20)),
        (CMD_NAV_WAYPOINT, (0, 0, 0, 0), (40, 0, 20)),
        (CMD_NAV_WAYPOINT, (0, 0, 0, 0), (40, 30, 25)),  # flown through: blended with the next leg
        (CMD_NAV_WAYPOINT, (2, 0, 0, 0), (0, 30, 25)),  # a hold
        (CMD_NAV_WAYPOINT, (0, 0, 0, 0), (0, 0, 20)),
        (CMD_NAV_LAND, (0, 0, 0, 0), (0, 0, 0)),
    ]).timeline
    assert len(timeline.pieces) >= 5 and np.all(np.diff(timeline.times) > 0)
    assert np.array_equal(timeline.points, timeline.state(timeline.times)[0])
    assert np.array_equal(np.signbit(timeline.points), np.signbit(timeline.state(timeline.times)[0]))


def test_takeoff_waypoint_land_times_by_hand():
    legs = mission([
        (CMD_NAV_TAKEOFF, (0, 0, 0, 0), (0, 0, 30)),
        (CMD_DO_CHANGE_SPEED, (1, 5, -1, 0), None),
        (CMD_NAV_WAYPOINT, (4.9, 0, 0, 0), (0, 0, 30)),  # hold 4.9 s: ArduCopter keeps whole seconds, 4 s
        (CMD_NAV_WAYPOINT, (0, 0, 0, 0), (100, 0, 30)),
        (CMD_NAV_LAND, (0, 0, 0, 0), (100, 0, 0)),
    ]).legs
    assert [leg.kind for leg in legs] == ["climb", "transit", "hold", "path", "end", "end", "end"]
    # WPNAV_SPEED_UP, WPNAV_ACCEL_Z, PSC_JERK_Z, then the mission moves on after ArduCopter's settle time.
    climb = 30 / 2.5 + 2.5 / 1.0 + 1.0 / P.psc_jerk_z + P.takeoff_settle
    # LAND: up to 1.5 m/s and down to 0.5 m/s at 1 m/s² within the 20 m above LAND_ALT_LOW, then 10 m at 0.5 m/s.
    fast = P.land_start + 1.5 / 1 + (20 - 1.5**2 / 2 - (1.5**2 - 0.5**2) / 2) / 1.5 + 1.0 / 1
    # The leg from rest starts start_lag late (AC_WPNav's time scaler, measured on SITL).
    expected = [climb, 0, 4, P.start_lag + cruise_time(100, 5), 0, fast, 10 / 0.5]
    assert [leg.duration for leg in legs] == pytest.approx(expected, abs=2e-3)


def test_collinear_waypoints_flown_through_take_as_long_as_one_leg():
    up = [(CMD_NAV_TAKEOFF, (0,) * 4, (0, 0, 10)), (CMD_DO_CHANGE_SPEED, (1, 5, -1, 0), None)]
    one = mission(up + [(CMD_NAV_WAYPOINT, (0,) * 4, (80, 0, 10))])
    two = mission(up + [(CMD_NAV_WAYPOINT, (0,) * 4, (40, 0, 10)), (CMD_NAV_WAYPOINT, (0,) * 4, (80, 0, 10))])
    assert one.duration == pytest.approx(one.legs[0].duration + P.start_lag + cruise_time(80, 5), abs=1e-6)
    # Both 40 m legs reach 5 m/s; the second S-curve starts as the first brakes, so their sum is the 80 m leg's.
    assert two.duration == pytest.approx(one.duration, abs=0.01)
    t, p = two.trajectory()
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    assert speed[(t[:-1] > two.legs[0].duration + 6) & (t[:-1] < two.duration - 6)].min() > 4.99  # no slow-down


def test_a_corner_is_cut_within_wpnav_radius_and_a_hold_stops_at_it():
    corner = [(CMD_NAV_TAKEOFF, (0,) * 4, (0, 0, 10)), (CMD_NAV_WAYPOINT, (0,) * 4, (40, 0, 10)),
              (CMD_NAV_WAYPOINT, (0,) * 4, (40, 40, 10))]
    through = mission(corner)
    t, p = through.trajectory()
    cut = np.linalg.norm(p - [40, 0, 10], axis=1).min()
    assert 0.1 < cut < P.wpnav_radius
    stop = mission(corner[:1] + [(CMD_NAV_WAYPOINT, (1, 0, 0, 0), (40, 0, 10))] + corner[2:])
    assert np.linalg.norm(stop.trajectory()[1] - [40, 0, 10], axis=1).min() == pytest.approx(0, abs=1e-9)
    # Stopping costs at least the hold: through the corner is faster than stopping at it without the hold.
    assert through.duration < stop.duration - 1


def crossing(speed_item):
    """Two UAVs 20 m from a common point (20, 20) on perpendicular lines at 20 m: ``speed_item`` on the first one (or
    none), the second with none."""
    a_items = [(CMD_NAV_TAKEOFF, (0,) * 4, (20, 0, 20))] + ([speed_item] if speed_item else []) + \
        [(CMD_NAV_WAYPOINT, (0,) * 4, (20, 40, 20))]
    b_items = [(CMD_NAV_TAKEOFF, (0,) * 4, (0, 20, 20)), (CMD_NAV_WAYPOINT, (0,) * 4, (40, 20, 20))]
    return mission(a_items, home=(20.0, 0.0, 0.0)), mission(b_items, home=(0.0, 20.0, 0.0))


def distances_to_the_crossing(a, b):
    """Independent check: each UAV's distance to the crossing point (20, 20, 20) on one time grid ``(2, T)``."""
    grid = np.arange(0.0, max(a.duration, b.duration), 0.01)
    return np.array([np.linalg.norm(positions_at(*m.trajectory(), grid) - [20, 20, 20], axis=1) for m in (a, b)])


@pytest.mark.parametrize("speed_item", [
    # issue 20 #2: type 2 is the climb speed (here its default 2.5 m/s), not the horizontal one
    (CMD_DO_CHANGE_SPEED, (2, 2.5, -1, 0), None),
    (CMD_DO_CHANGE_SPEED, (3, 1.5, -1, 0), None),  # its sibling: type 3, the descent speed (at its default)
    (CMD_DO_CHANGE_SPEED, (1, 0.1, -1, 0), None),  # issue 20 #3: under 0.2 m/s ArduCopter ignores it
    (CMD_DO_CHANGE_SPEED, (0, 0.19, -1, 0), None),  # its sibling, type 0 just under the minimum
])
def test_speed_changes_that_leave_the_horizontal_speed_alone_are_not_certified_apart(tiny, speed_item):
    a, b = crossing(speed_item)
    # Read as a horizontal speed the item would make a ≥ 4x slower and keep them apart; ArduCopter flies both at
    # WPNAV_SPEED: at every moment both are equally far from the crossing, and both pass it.
    d = distances_to_the_crossing(a, b)
    assert np.abs(d[0] - d[1]).max() < 1e-9 and d.max(axis=0).min() < 0.1
    cert = certify_missions([a, b], tiny, MissionSpec())
    assert not cert.feasible and cert.separation.distance < 0.05


def test_a_horizontal_speed_change_that_applies_keeps_them_apart(tiny):
    a, b = crossing((CMD_DO_CHANGE_SPEED, (1, 2.5, -1, 0), None))  # applied: a is 4x slower
    assert a.legs[-1].motion.speeds[0] == 2.5
    d = distances_to_the_crossing(a, b)
    assert d.max(axis=0).min() > 5  # the two are never both near the crossing
    assert certify_missions([a, b], tiny, MissionSpec()).separation.distance > 2


@pytest.mark.parametrize("item, message, error", [
    ((CMD_DO_CHANGE_SPEED, (1, float("inf"), -1, 0), None), "speed \\(param2\\) is inf", InputError),
    ((CMD_DO_CHANGE_SPEED, (1, float("nan"), -1, 0), None), "speed \\(param2\\) is nan", InputError),
    ((CMD_DO_CHANGE_SPEED, (float("nan"), 5, -1, 0), None), "speed type \\(param1\\) is nan", InputError),
    ((CMD_NAV_WAYPOINT, (float("inf"), 0, 0, 0), (0, 0, 10)), "hold \\(param1\\) is inf", InputError),
    ((CMD_NAV_DELAY, (float("inf"), 0, 0, 0), None), "hold \\(param1\\) is inf", InputError),
    ((CMD_DO_CHANGE_SPEED, (4, 5, -1, 0), None), "param1: 4 is not modelled \\(only 0, 1, 2, 3\\)", NotCertifiable),
    ((CMD_DO_CHANGE_SPEED, (1, 25, -1, 0), None), "above the ardupilot limit 20 m/s", NotCertifiable),
    ((CMD_NAV_WAYPOINT, (-1, 0, 0, 0), (0, 0, 10)), "hold -1 s is outside", NotCertifiable),
    ((CMD_NAV_DELAY, (-1, 12, 0, 0), None), "depends on the vehicle's clock", NotCertifiable),
])
def test_speeds_holds_and_delays_the_model_cannot_certify_are_refused(item, message, error):
    # Numbers that are not numbers are bad input (exit 2); finite values outside the model are not certifiable (3).
    with pytest.raises(InputError, match=message) as info:
        mission([(CMD_NAV_TAKEOFF, (0,) * 4, (0, 0, 10)), item, (CMD_NAV_WAYPOINT, (0,) * 4, (10, 0, 10))])
    assert type(info.value) is error


def test_a_speed_change_on_a_leg_already_under_way_is_refused():
    # ArduCopter runs a DO_ item when the NAV item before it starts: here the leg to item 3, already under way
    # because item 2 is flown through.
    items = [(CMD_NAV_TAKEOFF, (0,) * 4, (0, 0, 10)), (CMD_NAV_WAYPOINT, (0,) * 4, (20, 0, 10)),
             (CMD_NAV_WAYPOINT, (0,) * 4, (40, 0, 10)), (CMD_DO_CHANGE_SPEED, (1, 3, -1, 0), None),
             (CMD_NAV_WAYPOINT, (0,) * 4, (60, 0, 10))]
    with pytest.raises(InputError, match="item 4: DO_CHANGE_SPEED runs while ArduCopter is already flying"):
        mission(items)
    items[1] = (CMD_NAV_WAYPOINT, (1, 0, 0, 0), (20, 0, 10))  # a hold at item 2: the leg to item 3 starts at rest
    legs = mission(items).legs
    assert [leg.motion.speeds[0] for leg in legs if leg.kind in ("transit", "path")] == [10, 3, 3]


def test_px4_applies_the_speed_from_the_next_leg_and_refuses_climb_types():
    legs = mission([(CMD_NAV_TAKEOFF, (0,) * 4, (0, 0, 10)), (CMD_DO_CHANGE_SPEED, (1, 4, -1, 0), None),
                    (CMD_NAV_WAYPOINT, (0,) * 4, (40, 0, 10))], PX4).legs
    assert legs[-1].duration == pytest.approx(10)  # PX4 legs stay at constant speed: 40 m at 4 m/s
    with pytest.raises(NotCertifiable, match="param1: 2 is not modelled \\(only 0, 1\\)"):
        mission([(CMD_NAV_TAKEOFF, (0,) * 4, (0, 0, 10)), (CMD_DO_CHANGE_SPEED, (2, 4, -1, 0), None)], PX4)


def test_gathering_delays_release_every_uav_together(bridge):
    heights = np.array([32.0, 29.0, 29.0])  # the bridge's first altitudes: uav1 climbs 3 m more
    delays = gather_delays(heights, ARDUPILOT)
    np.testing.assert_allclose(delays, [1.0, 2.2, 2.2])  # 3 m at WPNAV_SPEED_UP 2.5 m/s = 1.2 s, plus 1 s settle
    ends = [mission([(CMD_NAV_TAKEOFF, (0,) * 4, (0, 0, h)), (CMD_NAV_WAYPOINT, (0,) * 4, (0, 0, h)),
                     (CMD_NAV_DELAY, (d, 0, 0, 0), None)]).duration for h, d in zip(heights, delays)]
    np.testing.assert_allclose(ends, ends[0], atol=0.005)


def test_parameter_file_lists_the_model_in_firmware_units():
    values = ArduCopterParams().parm(rtl_alt=20)
    assert values["WPNAV_SPEED"] == 1000 and values["WPNAV_ACCEL"] == 250 and values["WPNAV_JERK"] == 1
    assert values["RTL_ALT"] == 2000 and values["LAND_SPEED"] == 50 and values["RTL_LOIT_TIME"] == 5000
    text = parm_text(values, "hello")
    assert text.startswith("# hello\n") and "\nWPNAV_RADIUS 200\n" in text
