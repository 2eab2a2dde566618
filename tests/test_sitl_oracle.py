"""The SITL oracle (thetaplan.autopilot.oracle): its comparison on tracks made from the model itself (known answers),
then the bridge and two benchmark sites flown on ArduCopter SITL (skipped with the reason when it is missing)."""

import sys
from pathlib import Path

import numpy as np
import pytest

from thetaplan.autopilot.link import CommandRejected, Vehicle, mavlink
from thetaplan.autopilot.oracle import (Flown, OracleSettings, Track, _mission_files, compare, fly_missions, held,
                                        model_arrivals, model_leaving, model_span, path_items, read_parm,
                                        stamped_command)
from thetaplan.export import ExportOptions
from thetaplan.export.mission import plan_missions
from thetaplan.mission import CMD_NAV_DELAY, CMD_NAV_WAYPOINT, gathering_item
from thetaplan.site.geodesy import LocalFrame
from thetaplan.separation import positions_at
from thetaplan.site.validity import segment_clearances
from sitl_support import needs_sitl, one_worker

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from sitl_oracle import recorded_plan  # noqa: E402

BRIDGE = recorded_plan("bridge")


def model_track(model, delay: float = 0.0, hz: float = 20.0, release: bool = False, lag: float = 0.0) -> Track:
    """The model's own trajectory sampled like telemetry, everything ``delay`` s late (on the ground meanwhile);
    ``release``: released from the gathering when the model's gathering delay ends, stamped ``lag`` s before."""
    times, points = model.trajectory()
    t = np.arange(0.0, times[-1] + delay + 1.0, 1.0 / hz)
    p = np.stack([np.interp(t - delay, times, points[:, i]) for i in range(3)], axis=1)
    arrivals = model_arrivals(model)
    reached = {seq: t0 + delay for seq, t0 in arrivals.items()}
    seqs = sorted(arrivals)
    events = [(model_leaving(model, a) + delay, "current", b) for a, b in zip(seqs, seqs[1:])]
    stamp = model.item_times()[gathering_item(model.items)] + delay - lag if release else float("nan")
    return Track(model.name, t, p, p[:, 2] - model.home[2], reached, events, release=stamp)


def flown_model(delays=(0.0, 0.0, 0.0), release: bool = False, lags=(0.0, 0.0, 0.0)) -> Flown:
    options = ExportOptions(end="reverse")
    models = [m.flown for _, m in plan_missions(BRIDGE, LocalFrame.of(BRIDGE.scenario), options)]
    return Flown(BRIDGE, options, models,
                 [model_track(m, d, release=release, lag=g) for m, d, g in zip(models, delays, lags)],
                 OracleSettings(), 0.0)


def test_the_model_flown_exactly_matches_itself():
    flown = flown_model()
    result = compare(flown)
    certificate = BRIDGE.with_mission(flown.options).mission_certificate
    assert result.separation == pytest.approx(result.model_separation, abs=1e-9)
    assert result.separation == pytest.approx(certificate.separation.distance, abs=1e-9)
    assert result.separation <= result.airborne_separation  # 3.00 m also in the air: a rigid formation
    assert result.airborne_separation == pytest.approx(3.0, abs=0.01)
    need = BRIDGE.scenario.formation.uav_radius
    legs = [segment_clearances(np.array([g.start for g in m.legs]), np.array([g.end for g in m.legs]), BRIDGE.scenario,
                               inflate=need).min() for m in flown.models]
    assert result.clearance == pytest.approx(min(legs), abs=0.02)  # the legs sampled at 20 Hz
    assert result.clearance >= certificate.clearance - 1e-9  # the legs (the swept corners are certified apart)
    # 0 up to rounding (the timeline is linear between sparse samples in cruise, interpolated at 20 Hz): < 1 µm
    assert result.formation_rms == pytest.approx(0, abs=1e-6) and result.formation_max == pytest.approx(0, abs=1e-6)
    for u, path, model in zip(result.uavs, BRIDGE.paths, flown.models):
        assert path[:, 2].min() <= u.height < path[:, 2].min() + 0.05  # lowest node, on flat ground, sampled
        assert u.deviation_max == pytest.approx(0, abs=1e-6)
        assert u.liftoff_delay == pytest.approx(model_span(model)[0], abs=0.05)  # the same rule, 20 Hz vs 100 Hz
        assert u.duration == pytest.approx(u.model_duration, abs=0.05)  # the same rule, at 20 Hz and at 100 Hz
        assert len(u.arrival_errors) == 23 and u.worst_arrival < 0.06  # 12 out, 11 back; lift-off 0.04 s late
        assert u.rate_hz == pytest.approx(20)


def test_a_late_uav_shows_as_formation_error_of_two_thirds_of_its_lag():
    """uav1 0.2 s late: where it is, it should have been 0.2 s earlier, d(t) = |q1(t) - q1(t - 0.2)| behind; relative
    to the centroid of three that is 2/3 d(t) (the others 1/3 d(t)); at up to 5 m/s d is up to about 1 m."""
    flown = flown_model((0.2, 0.0, 0.0))
    result = compare(flown)
    t = np.arange(result.cruise[0], result.cruise[1], 0.1)  # the formation error's samples
    lag = np.linalg.norm(positions_at(*flown.models[0].trajectory(), t)
                         - positions_at(*flown.models[0].trajectory(), t - 0.2), axis=1)
    assert 0.9 < lag.max() < 1.1  # 5 m/s horizontally, a little more along a climb
    assert result.formation_max == pytest.approx(2 / 3 * lag.max(), abs=0.005)
    # RMS over the three UAVs and the samples: (2/3)² + 2 (1/3)² = 2/3 of lag², over 3
    assert result.formation_rms == pytest.approx(np.sqrt(2 / 9 * np.mean(lag ** 2)), abs=0.005)
    assert result.uavs[0].worst_arrival < 0.06  # its own clock starts at its lift-off: on time


def test_a_release_puts_the_fleet_on_one_clock():
    """Each UAV's clock (its MISSION_START) 0.7, 0 and 0.3 s off — separate SITLs' clocks are — but all released
    together: aligned at the release the flight is the model's again (formation error 0, every arrival on time, the
    model's closest approach); without the release the same offsets show as formation error (0.7 s ≈ 2.3 m at
    5 m/s, two thirds of it relative to the centroid)."""
    delays = (0.7, 0.0, 0.3)
    result = compare(flown_model(delays, release=True))
    assert result.formation_rms == pytest.approx(0, abs=1e-6) and result.formation_max == pytest.approx(0, abs=1e-6)
    assert result.separation == pytest.approx(result.model_separation, abs=1e-6)
    for u in result.uavs:
        assert len(u.arrival_errors) == 23 and u.worst_arrival < 0.06  # from the lift-off, then from the release
        assert u.duration == pytest.approx(u.model_duration, abs=0.05)  # held exactly the delay: nothing taken off
    assert compare(flown_model(delays)).formation_max > 1.0


def test_the_fleet_is_aligned_at_its_departures_and_the_release_lags_are_reported():
    """SITL on a busy host starts a vehicle's motion up to ~0.14 s after its release's TIMESYNC stamp, unequally:
    here the stamps are 0.14, 0 and 0.05 s early. Aligned at the departures (0.3 m from the gathering) the flight
    is the model's again; the lags are reported, the same for all but for those offsets (the S-curve's first 0.3 m
    take the same time for every UAV)."""
    result = compare(flown_model((0.7, 0.0, 0.3), release=True, lags=(0.14, 0.0, 0.05)))
    assert result.formation_rms == pytest.approx(0, abs=1e-3) and result.formation_max == pytest.approx(0, abs=2e-3)
    lags = np.array(result.release_lags)
    assert lags - lags[1] == pytest.approx([0.14, 0.0, 0.05], abs=1e-3)
    assert 0.5 < lags[1] < 3.0  # the first 0.3 m of a start from rest, jerk-limited


def test_the_released_mission_differs_from_the_exported_one_only_in_its_gathering_delay():
    _, missions, _, _ = _mission_files(BRIDGE, ExportOptions(end="land"))
    models = [m.flown for _, m in plan_missions(BRIDGE, LocalFrame.of(BRIDGE.scenario), ExportOptions(end="land"))]
    for items, model in zip(missions, models):
        seq = gathering_item(model.items)
        assert seq == 4 and items[3].command == CMD_NAV_WAYPOINT and items[4].command == CMD_NAV_DELAY
        flown = held(items, seq, 600.0)
        assert flown[4].params[0] == 600.0 and flown[4].params[1:] == items[4].params[1:]
        assert flown[:4] == items[:4] and flown[5:] == items[5:]
    with pytest.raises(ValueError, match="item 3 is not a NAV_DELAY"):
        held(missions[0], 3, 600.0)
    assert gathering_item(models[0].items[:2]) is None  # take-off and speed: nothing to gather at


class _OneLink:
    """A connection that keeps every write and answers as ArduCopter does: a COMMAND_LONG with an ACK of ``result``, a
    TIMESYNC request with the vehicle's clock (``clock_ns``)."""

    def __init__(self, vehicle: Vehicle, clock_ns: int, result: int = mavlink.MAV_RESULT_ACCEPTED):
        self.vehicle, self.clock_ns, self.result, self.writes = vehicle, clock_ns, result, []
        self.mav = mavlink.MAVLink(self, srcSystem=255)
        self.parser = mavlink.MAVLink(None)

    def write(self, data: bytes) -> None:
        messages = self.parser.parse_buffer(bytes(data)) or []
        self.writes.append([m.get_type() for m in messages])
        for m in messages:
            self.vehicle._dispatch(mavlink.MAVLink_command_ack_message(m.command, self.result)
                                   if m.get_type() == "COMMAND_LONG" else
                                   mavlink.MAVLink_timesync_message(self.clock_ns, m.ts1))


def _one_link(clock_ns: int, result: int = mavlink.MAV_RESULT_ACCEPTED) -> tuple[Vehicle, _OneLink]:
    vehicle = Vehicle(None)
    vehicle.conn = _OneLink(vehicle, clock_ns, result)
    return vehicle, vehicle.conn


def test_a_command_is_stamped_by_the_timesync_in_the_same_write():
    """The command and its TIMESYNC leave in one write (the vehicle reads both in one pass); the answer's tc1 (ns of
    the vehicle's clock) is the command's time, in ms."""
    vehicle, link = _one_link(20_865_123_000)
    assert stamped_command(vehicle, mavlink.MAV_CMD_MISSION_START, timeout=1.0) == pytest.approx(20_865.123)
    assert link.writes == [["COMMAND_LONG", "TIMESYNC"]]
    vehicle, _ = _one_link(1, mavlink.MAV_RESULT_DENIED)
    with pytest.raises(CommandRejected, match="MISSION_START rejected"):
        stamped_command(vehicle, mavlink.MAV_CMD_MISSION_START, timeout=1.0)


def test_flown_clearance_uses_the_certificate_geometry():
    flown = flown_model()
    track = flown.tracks[1]
    need = BRIDGE.scenario.formation.uav_radius
    direct = segment_clearances(track.p[:-1], track.p[1:], BRIDGE.scenario, inflate=need).min(axis=0)
    report = compare(flown).uavs[1]
    assert report.obstacle_clearances.shape == (len(BRIDGE.scenario.obstacles),)
    assert np.array_equal(report.obstacle_clearances, direct) and report.clearance == direct.min()


# The bridge with its default end, and each other end once on the two shortest benchmark sites (about 80 s of SITL
# at --speedup 10 on a quiet machine: the criteria measured as at 5, e.g. the bridge's formation 0.079 / 0.213 m
# against 0.078 / 0.217 m, durations within 0.8 % at both; benchmarks/sitl_oracle.py flies every site with every
# certified end; wall-land was dropped from CI in session 9, forest-land covers the end `land`).
SITES = [("bridge", "reverse"), ("wall", "rtl"), ("forest", "land")]
SPEEDUP = 10


@needs_sitl
@one_worker
@pytest.mark.parametrize("site, end", SITES)
def test_missions_flown_on_arducopter_keep_their_certificate(site, end):
    """Every UAV of the site on its own SITL, the formation released together from its gathering: the issue's
    criteria — flown clearance and closest approach at least what was certified, the firmware timing model's duration
    within 5 % and its arrival time at every waypoint within 1 s, the formation error in cruise within 0.5 m RMS and
    1.0 m max — and telemetry >= 10 Hz of simulated time, every waypoint reached, the track within 2 m of the
    modelled legs, no breach of the exported geofence."""
    plan = recorded_plan(site)
    flown = fly_missions(plan, ExportOptions(end=end), OracleSettings(speedup=SPEEDUP))
    result = compare(flown)
    assert result.clearance >= result.required_clearance, result
    assert result.separation >= result.required_separation, result
    assert result.airborne_separation >= result.required_separation, result
    assert result.formation_rms <= 0.5 and result.formation_max <= 1.0, (result.formation_rms, result.formation_max)
    assert np.ptp(result.release_lags) <= 0.5, result.release_lags  # SITL's start after the stamp, unequal by load
    for u, model in zip(result.uavs, flown.models):
        assert u.rate_hz >= 10
        assert len(u.arrival_errors) == len(model_arrivals(model))  # every waypoint reached
        assert u.worst_arrival <= 1.0, (u.name, u.arrival_errors)
        assert abs(u.duration_error) <= 0.05, (u.name, u.duration, u.model_duration)
        assert u.deviation_max < 2.0  # corners cut within WPNAV_RADIUS (2 m)
        assert u.fence_breaches == 0  # its exported geofence, enforced by the autopilot (report only)


def test_parm_files_read_as_names_and_values():
    text = "# thetaplan: parameters\nWPNAV_SPEED 500\nRTL_ALT,1500 # cm\n\nLAND_SPEED\t50\n"
    assert read_parm(text) == {"WPNAV_SPEED": 500.0, "RTL_ALT": 1500.0, "LAND_SPEED": 50.0}
