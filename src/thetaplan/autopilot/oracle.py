"""The real autopilot as the oracle: fly a plan's exported missions on ArduCopter SITL and compare flown with
certified (docs/simulation.md, "ArduCopter SITL as the oracle").

:func:`fly_missions` starts one SITL per UAV at its mission's home, sets the vehicle parameters the certificate
assumed (the ``.plan``'s ``thetaplan.parameters`` and the ``.parm`` file), uploads each ``.waypoints`` file as
exported (read back and verified; with a release, its gathering NAV_DELAY lengthened: :func:`held`), arms all in
GUIDED, switches all to AUTO and sends MISSION_START to each in turn, releases all from their gathering at once
(:func:`_release`), logs every vehicle's position on its own clock (``time_boot_ms``, simulated time) until all have
landed and disarmed, and stops SITL. :func:`compare` measures the flown tracks with the project's own exact functions
— obstacle clearance (:func:`thetaplan.site.validity.segment_clearances`), separation of every pair over time
(:func:`thetaplan.separation.min_separation`) — and against the mission model: arrival at each waypoint, duration,
formation error in cruise, deviation from the modelled legs.

Time: each vehicle's track starts at its own MISSION_START (t = 0), stamped on its clock by a TIMESYNC sent right
behind the command (:func:`stamped_command`). SITL processes run on separate clocks; for the fleet's measures
(separation, formation) released tracks are put on one clock by making their departures from the gathering
simultaneous (:func:`fleet_clock`), unreleased ones are compared from their MISSION_STARTs.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np

from thetaplan.autopilot.link import (FENCE, CommandRejected, Recorder, Vehicle, fence_items, mavlink,
                                      read_waypoints)
from thetaplan.autopilot.sitl import Home, SitlFleet
from thetaplan.export import FORMATS, ExportOptions, render
from thetaplan.export.mission import plan_missions
from thetaplan.mission import CMD_NAV_WAYPOINT, GATHER_SETTLE, UavMission, gathering_item
from thetaplan.plans import Plan
from thetaplan.separation import min_separation, positions_at
from thetaplan.site.geodesy import LocalFrame
from thetaplan.site.validity import segment_clearances

AIRBORNE = 0.1  # m above home: lift-off and touchdown are where the relative altitude crosses this
FORMATION_HZ = 10.0  # samples per second of the formation error
# The exported fence, enforced as polygons and circles (FENCE_TYPE 4; not the home-centred circle FENCE_RADIUS),
# breaches reported only (FENCE_ACTION 0): the flight is the mission's, the breaches are measured.
FENCE_REPORT_ONLY = {"FENCE_TYPE": 4, "FENCE_ACTION": 0, "FENCE_ENABLE": 1}


@dataclass(frozen=True)
class OracleSettings:
    """How the missions are flown on SITL."""

    speedup: float = 5.0  # SITL --speedup; lower it on a loaded machine
    telemetry_hz: float = 20.0  # GLOBAL_POSITION_INT / LOCAL_POSITION_NED rate of vehicle time
    ready_timeout: float = 120.0  # wall s for GPS, EKF and pre-arm checks
    slack: float = 2.0  # the flight may last this many times the modelled duration (+ 60 s) of vehicle time
    params: dict[str, float] = field(default_factory=dict)  # more vehicle parameters, set after the .plan's
    fence: bool = True  # upload each UAV's geofence, enabled in report-only mode: breaches are counted, not acted on
    release: bool = True  # a hold released together: every UAV waits at its gathering NAV_DELAY until all have been
    # there GATHER_SETTLE s, then all are moved on at once (DO_SET_MISSION_CURRENT); False: the exported delays alone
    release_hold: float = 600.0  # s: the gathering NAV_DELAY as flown with a release (the release comes first)
    release_settle: float = GATHER_SETTLE  # s every vehicle has been in its gathering item before the release


@dataclass
class Track:
    """What one vehicle flew: ``t`` (S,) s since its MISSION_START on its own clock, ``p`` (S, 3) local metres,
    ``relative_alt`` (S,) m above home, the mission items reached ``{seq: t}`` and the log of events."""

    name: str
    t: np.ndarray
    p: np.ndarray
    relative_alt: np.ndarray
    reached: dict[int, float]
    events: list[tuple[float, str, object]]
    firmware: str = ""
    release: float = float("nan")  # s since MISSION_START when it accepted the release (NaN: not released)

    @property
    def rate_hz(self) -> float:
        return float((len(self.t) - 1) / (self.t[-1] - self.t[0])) if len(self.t) > 1 else 0.0

    def span(self) -> tuple[float, float]:
        """Lift-off and touchdown, s (:func:`airborne_span`)."""
        return airborne_span(self.t, self.relative_alt)


def airborne_span(t: np.ndarray, height: np.ndarray) -> tuple[float, float]:
    """Lift-off and touchdown of samples ``t (S,)`` at ``height (S,)`` above home: the first sample above
    :data:`AIRBORNE` and the first after the last one above (NaN if never above)."""
    up = np.flatnonzero(height > AIRBORNE)
    if not len(up):
        return float("nan"), float("nan")
    return float(t[up[0]]), float(t[min(up[-1] + 1, len(t) - 1)])


@dataclass
class Flown:
    """A fleet's flight: one :class:`Track` per UAV, the models it is compared with, and the settings."""

    plan: Plan
    options: ExportOptions
    models: list[UavMission]
    tracks: list[Track]
    settings: OracleSettings
    wall_s: float


def read_parm(text: str) -> dict[str, float]:
    """A ``.parm`` file (``NAME VALUE`` or ``NAME,VALUE`` per line, ``#`` comments) as ``{name: value}``."""
    values = {}
    for line in text.splitlines():
        fields = line.split("#", 1)[0].replace(",", " ").split()
        if len(fields) >= 2:
            values[fields[0]] = float(fields[1])
    return values


def _mission_files(plan: Plan, options: ExportOptions) -> tuple[list[str], list[list], list[dict], list[list]]:
    """Per UAV: its name, the items of its exported ``.waypoints`` (home first), the vehicle parameters its
    certificate assumed (the ``.plan``'s ``thetaplan.parameters``, then its ``.parm`` file where that format
    exists) and its ``.plan`` geofence as fence items."""
    formats = ["waypoints", "plan"] + (["parm"] if "parm" in FORMATS else [])
    files = render(plan, formats, options)
    names, items, params, fences = [], [], [], []
    for name in plan.names:
        stem = next(f for f in files if f.endswith(f"-{name}.waypoints"))[: -len(".waypoints")]
        names.append(name)
        items.append(read_waypoints(files[f"{stem}.waypoints"]))
        qgc = json.loads(files[f"{stem}.plan"])
        params.append({**qgc.get("thetaplan", {}).get("parameters", {}), **read_parm(files.get(f"{stem}.parm", ""))})
        fences.append(fence_items(qgc.get("geoFence", {})))
    return names, items, params, fences


def fly_missions(plan: Plan, options: ExportOptions = ExportOptions(), settings: OracleSettings = OracleSettings(),
                 log=None) -> Flown:
    """Fly ``plan``'s missions (exported with ``options``) on one SITL per UAV; the tracks logged. ``log``: a
    ``print``-like callable for progress lines."""
    say = log or (lambda *a: None)
    frame = LocalFrame.of(plan.scenario)
    missions = plan_missions(plan, frame, options)
    names, items, params, fences = _mission_files(plan, options)
    gathering = [gathering_item(m.flown.items) for _, m in missions] if settings.release else []
    if settings.release:
        certificate = plan.with_mission(options).mission_certificate
        if not certificate.releasable:
            raise ValueError(f"a hold released together is not certified for these missions: the gathering columns "
                             f"are {certificate.release_separation:.2f} m apart (need "
                             f"{certificate.required_separation:g} m; NaN: no gathering straight above home)")
        items = [held(its, seq, settings.release_hold) for its, seq in zip(items, gathering)]
    homes = [Home(*m.home, 0.0) for _, m in missions]
    started = time.monotonic()
    with SitlFleet(homes, speedup=settings.speedup) as fleet:
        vehicles = [Vehicle.connect(p.url, alive=p.alive, name=n) for p, n in zip(fleet, names)]
        try:
            recorders, releases = _fly(vehicles, fleet, items, params, fences, settings,
                                       [m.flown.duration for _, m in missions], gathering, say)
        finally:
            for v in vehicles:
                v.close()
    tracks = [_track(rec, start, frame, name, release)
              for (rec, start), name, release in zip(recorders, names, releases)]
    return Flown(plan, options, [m.flown for _, m in missions], tracks, settings, time.monotonic() - started)


def held(items: list, seq: int, hold: float) -> list:
    """A mission's items (home first) with the NAV_DELAY ``seq`` lengthened to ``hold`` s: the gathering as flown
    with a release (the ground station moves the vehicle on before the delay ends)."""
    delay = items[seq]
    if delay.command != mavlink.MAV_CMD_NAV_DELAY:
        raise ValueError(f"item {seq} is not a NAV_DELAY")
    return items[:seq] + [replace(delay, params=(float(hold), *delay.params[1:]))] + items[seq + 1:]


def _parallel(function, vehicles: list[Vehicle]) -> list:
    """``function(vehicle)`` for every vehicle in its own thread (waits overlap); the first exception re-raised."""
    results: list = [None] * len(vehicles)
    errors: list[BaseException] = []

    def run(i: int) -> None:
        try:
            results[i] = function(vehicles[i])
        except BaseException as exc:  # noqa: BLE001 - re-raised below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(i,), daemon=True) for i in range(len(vehicles))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]
    return results


def _fly(vehicles, fleet, items, params, fences, settings: OracleSettings, durations: list[float],
         gathering: list[int], say):
    """Prepare every vehicle, start all, release them from their ``gathering`` items (if any), wait until all
    disarmed: ``([(recorder, start time_boot_ms)], [release time_boot_ms or None])``."""
    def prepare(v: Vehicle) -> str:
        i = vehicles.index(v)
        info = v.autopilot_info()
        v.wait_ready(settings.ready_timeout)
        v.set_params({**params[i], **settings.params})
        v.upload_mission(items[i])
        if settings.fence and fences[i]:
            v.upload_mission(fences[i], FENCE)
            v.set_params(FENCE_REPORT_ONLY)
            v.set_message_rate("FENCE_STATUS", 2.0)
        v.stream_position(settings.telemetry_hz)
        return info.describe()

    firmware = _parallel(prepare, vehicles)
    say(f"sitl: {len(vehicles)} × {firmware[0]} ready, missions uploaded")
    recorders = [Recorder(v) for v in vehicles]
    for v, rec in zip(vehicles, recorders):
        v.add_listener(rec)
    _parallel(lambda v: v.arm(settings.ready_timeout), vehicles)
    for v in vehicles:
        v.set_mode("AUTO")
    starts = []
    for v in vehicles:
        starts.append(stamped_command(v, mavlink.MAV_CMD_MISSION_START))  # t = 0 of its track, on its own clock
    say("sitl: missions started")
    budget = (settings.slack * max(durations) + 60.0) / settings.speedup + 60.0
    deadline = time.monotonic() + budget
    releases: list = [None] * len(vehicles)
    if gathering:
        releases = _release(vehicles, recorders, gathering, fleet, deadline, settings.release_settle)
        say("sitl: released from the gathering together")
    while not all(not v.armed for v in vehicles):
        fleet.check_alive()
        if time.monotonic() > deadline:
            raise TimeoutError(f"sitl: the missions did not end within {budget:.0f} s "
                               f"({', '.join(f'{v.name} {v.mode}' for v in vehicles if v.armed)} still armed)")
        time.sleep(0.2)
    for v, rec in zip(vehicles, recorders):
        v.remove_listener(rec)
        rec.firmware = firmware[vehicles.index(v)]
    return list(zip(recorders, starts)), releases


def _release(vehicles: list[Vehicle], recorders: list[Recorder], gathering: list[int], fleet, deadline: float,
             settle: float, poll: float = 0.01) -> list[float]:
    """Wait until every vehicle has been in its gathering item ``settle`` s of its own clock, then move all on to
    the next item at once (DO_SET_MISSION_CURRENT, one thread each): each one's clock then (:func:`stamped_command`),
    ms."""
    def settled(v: Vehicle, rec: Recorder, seq: int) -> bool:
        current = v.latest.get("MISSION_CURRENT")
        if current is not None and current.seq > seq:
            raise RuntimeError(f"sitl: {v.name} left its gathering item {seq} before the release")
        entered = rec.event_time("current", seq)
        return entered is not None and v.time_boot_ms - entered >= 1000 * settle

    while not all(settled(v, rec, seq) for v, rec, seq in zip(vehicles, recorders, gathering)):
        fleet.check_alive()
        if time.monotonic() > deadline:
            raise TimeoutError("sitl: the vehicles did not all reach their gathering items: "
                               + ", ".join(f"{v.name} at item {getattr(v.latest.get('MISSION_CURRENT'), 'seq', '?')}"
                                           for v in vehicles))
        time.sleep(poll)
    after = dict(zip(map(id, vehicles), gathering))
    return _parallel(lambda v: stamped_command(v, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, after[id(v)] + 1), vehicles)


def stamped_command(v: Vehicle, command: int, *params: float, timeout: float = 10.0) -> float:
    """COMMAND_LONG and, right behind it in the same write, a TIMESYNC request: the vehicle handles both in one pass
    over its MAVLink input, so its TIMESYNC answer (tc1, ns of its clock) stamps the command to about one loop
    (2.5 ms at 400 Hz) rather than to the 50 ms between telemetry samples. The command's time on the vehicle's
    clock, ms since boot (``time_boot_ms``'s clock); CommandRejected unless ACCEPTED."""
    token = time.monotonic_ns()
    values = [float(p) for p in params] + [0.0] * (7 - len(params))
    with v.expect("COMMAND_ACK", lambda m: m.command == command) as acks, \
            v.expect("TIMESYNC", lambda m: m.tc1 != 0 and m.ts1 == token) as syncs:
        mav = v.conn.mav
        v.send_together(mav.command_long_encode(v.target_system, v.target_component, command, 0, *values),
                        mav.timesync_encode(0, token))
        ack = acks.get(timeout, f"{v.name}: command {command}")
        sync = syncs.get(timeout, f"{v.name}: TIMESYNC")
    if ack.result != mavlink.MAV_RESULT_ACCEPTED:
        raise CommandRejected(command, ack.result, v.name)
    return sync.tc1 / 1e6


def _track(rec: Recorder, start_ms: float, frame: LocalFrame, name: str, release_ms: float | None = None) -> Track:
    rows = np.array(rec.global_rows, dtype=float)
    rows = rows[rows[:, 0] >= start_ms]
    t = (rows[:, 0] - start_ms) / 1000.0
    keep = np.concatenate([[True], np.diff(t) > 0])  # one row per vehicle timestamp
    p = frame.to_local(rows[keep][:, 1:4], amsl=True)
    reached: dict[int, float] = {}
    for stamp, kind, value in rec.events:
        if kind == "reached" and stamp >= start_ms:
            reached.setdefault(int(value), (stamp - start_ms) / 1000.0)
    events = [((s - start_ms) / 1000.0, k, v) for s, k, v in rec.events]
    release = float("nan") if release_ms is None else (release_ms - start_ms) / 1000.0
    return Track(name, t[keep], p, rows[keep][:, 4], reached, events, getattr(rec, "firmware", ""), release)


# --- flown vs certified ---------------------------------------------------------------------------------------------


def model_arrivals(model: UavMission) -> dict[int, float]:
    """Modelled arrival time (s from the mission's t = 0) at each NAV_WAYPOINT item, by item number: when the
    model's mission moves past it (:meth:`UavMission.item_times`), the moment the vehicle reports as
    MISSION_ITEM_REACHED — at rest for a stop, the middle of the blend for a waypoint flown through, and for the first
    waypoint (above home) after the take-off's completion, not when the climb first reaches its altitude."""
    times = model.item_times()
    return {it.seq: times[it.seq] for it in model.items if it.command == CMD_NAV_WAYPOINT and it.seq in times}


def model_span(model: UavMission, hz: float = 100.0) -> tuple[float, float]:
    """The model's lift-off and touchdown by the same rule as the flown ones (:func:`airborne_span`), s."""
    times, points = model.trajectory()
    t = np.arange(times[0], times[-1] + 1.0 / hz, 1.0 / hz)
    return airborne_span(t, np.interp(t, times, points[:, 2]) - model.home[2])


def path_items(model: UavMission, path: np.ndarray) -> tuple[int, int]:
    """Item numbers of the UAV's first path node (where the formation starts) and of its target: the first
    NAV_WAYPOINT at the target, and the last one at the path's first node before it."""
    waypoints = [it for it in model.items if it.command == CMD_NAV_WAYPOINT and it.position is not None]
    at = [np.linalg.norm(np.array([it.position for it in waypoints]) - node, axis=1) < 1e-6 for node in path[[0, -1]]]
    target = int(np.flatnonzero(at[1])[0])
    first = int(np.flatnonzero(at[0][:target])[-1])
    return waypoints[first].seq, waypoints[target].seq


def model_leaving(model: UavMission, seq: int) -> float:
    """When the model leaves item ``seq`` (its arrival plus any hold there), s."""
    times, points = model.trajectory()
    k = int(np.searchsorted(times, model_arrivals(model)[seq]))
    while k + 1 < len(points) and np.array_equal(points[k + 1], points[k]):
        k += 1
    return float(times[k])


def _leaving(track: Track, model: UavMission, seq: int) -> float:
    """When the vehicle moved on from item ``seq`` towards the next NAV_WAYPOINT (its MISSION_CURRENT reached that
    item: a NAV_DELAY or a hold in between is waited out first), s."""
    after = next(it.seq for it in model.items if it.command == CMD_NAV_WAYPOINT and it.seq > seq)
    return next((t for t, kind, value in track.events if kind == "current" and value >= after), np.nan)


def cruise_windows(tracks: list[Track], models: list[UavMission], paths: np.ndarray
                   ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Cruise, flown and modelled: from the last UAV leaving its first path node to the first reaching its target
    (``paths`` ``(N, L, 3)``: the UAVs' planned paths)."""
    items = [path_items(m, path) for m, path in zip(models, paths)]
    flown = (max(_leaving(t, m, a) for t, m, (a, _) in zip(tracks, models, items)),
             min(t.reached.get(b, np.nan) for t, (_, b) in zip(tracks, items)))
    model = (max(model_leaving(m, a) for m, (a, _) in zip(models, items)),
             min(model_arrivals(m)[b] for m, (_, b) in zip(models, items)))
    return flown, model


def _deviation(track: Track, model: UavMission, window: tuple[float, float], chunk: int = 256) -> np.ndarray:
    """Distance of each flown sample in ``window`` from the modelled trajectory (the nearest point of its polyline,
    pieces of no length left out), m; ``chunk`` samples at a time, so memory stays (chunk, pieces, 3)."""
    _, points = model.trajectory()
    a, b = points[:-1], points[1:]
    moving = np.any(a != b, axis=1)
    a, ab = a[moving], (b - a)[moving]
    den = np.einsum("ij,ij->i", ab, ab)
    q = track.p[(track.t >= window[0]) & (track.t <= window[1])]
    out = np.empty(len(q))
    for k in range(0, len(q), chunk):
        d = q[k:k + chunk, None, :] - a[None]  # (c, P, 3)
        s = np.clip(np.einsum("sij,ij->si", d, ab) / den, 0.0, 1.0)
        out[k:k + chunk] = np.linalg.norm(d - s[..., None] * ab[None], axis=2).min(axis=1)
    return out


@dataclass(frozen=True)
class UavReport:
    """One UAV, flown vs model."""

    name: str
    clearance: float  # smallest surface clearance of the flown track to any obstacle, m
    obstacle_clearances: np.ndarray  # (K,) the same to each obstacle, in the scenario's order
    height: float  # lowest flown height above the ground between the first and the last waypoint, m (over a DEM
    # exact to its cells, TerrainGrid.segment_clearance of every flown segment)
    liftoff_delay: float  # s from MISSION_START to lift-off
    duration: float  # s lift-off to touchdown, flown; released: less its hold beyond the model's gathering delay
    model_duration: float  # s, the same in the model
    arrival_errors: dict[int, float]  # item → flown − modelled arrival (both from lift-off), s
    deviation_max: float  # m from the modelled legs, between the first and the last waypoint
    deviation_rms: float
    rate_hz: float  # telemetry samples per second of vehicle time
    fence_breaches: int  # breaches of the UAV's exported geofence counted by the autopilot (FENCE_STATUS)

    @property
    def duration_error(self) -> float:
        """(flown − model) / model."""
        return (self.duration - self.model_duration) / self.model_duration

    @property
    def worst_arrival(self) -> float:
        return max((abs(e) for e in self.arrival_errors.values()), default=0.0)


@dataclass(frozen=True)
class Comparison:
    """The fleet, flown vs certified (see :func:`compare`)."""

    uavs: list[UavReport]
    required_clearance: float  # uav_radius + margin
    separation: float  # closest approach of two flown tracks over time, m
    separation_pair: tuple[str, str]
    separation_time: float  # s after MISSION_START
    required_separation: float  # 2·uav_radius + separation margin
    model_separation: float
    formation_rms: float  # m, in cruise
    formation_max: float
    cruise: tuple[float, float]  # the cruise window, s after MISSION_START
    airborne_separation: float  # closest approach while all UAVs are in the air (last lift-off to first touchdown)
    release_lags: list[float] = field(default_factory=list)  # s, each released UAV's departure after its stamp

    @property
    def clearance(self) -> float:
        return min(u.clearance for u in self.uavs)

    def safe(self) -> bool:
        """Flown clearance and separation at least what was required."""
        return self.clearance >= self.required_clearance and self.separation >= self.required_separation


def compare(flown: Flown) -> Comparison:
    """Measure the flown tracks against the site and the mission model."""
    scenario, spec = flown.plan.scenario, flown.options
    need = scenario.formation.uav_radius + spec.margin
    uavs = [_uav_report(track, model, scenario, need) for track, model in zip(flown.tracks, flown.models)]
    tracks = fleet_clock(flown.tracks)
    cruise, model_cruise = cruise_windows(tracks, flown.models, flown.plan.paths)
    approach = min_separation([(tr.t, tr.p) for tr in tracks])
    spans = [tr.span() for tr in tracks]
    aloft = (max(lo for lo, _ in spans), min(hi for _, hi in spans))
    airborne = min_separation([_trim(tr, *aloft) for tr in tracks]) if aloft[1] > aloft[0] else approach
    model_approach = min_separation([m.trajectory() for m in flown.models])
    rms, worst = _formation_error(tracks, flown.models, cruise, model_cruise)
    names = [t.name for t in tracks]
    pair = (names[approach.pair[0]], names[approach.pair[1]]) if len(names) > 1 else ("", "")
    return Comparison(uavs, need, approach.distance, pair, approach.time,
                      2 * scenario.formation.uav_radius + spec.separation_margin, model_approach.distance, rms, worst,
                      cruise, airborne.distance, release_lags(flown.tracks))


DEPARTURE_M = 0.3  # m from its place at the release: a released vehicle has left its gathering (fleet_clock)


def fleet_clock(tracks: list[Track]) -> list[Track]:
    """The tracks on one clock for the fleet's measures (separation, cruise, formation). Each SITL runs its own
    simulated clock, each track from its own MISSION_START; a release happened at one instant for all, so released
    tracks are shifted to make their departures from the gathering simultaneous (at the latest one's time since its
    MISSION_START; :func:`departure`). Not the releases' TIMESYNC stamps: SITL on a loaded host starts a vehicle's
    motion up to 0.14 s of its own simulated time after the stamp, unequally (docs/simulation.md), which alone made
    the formation error in cruise 0.24 m RMS on a quiet host and 0.43-0.57 m on a busy one. Without a release they
    stay as they are (their MISSION_STARTs taken as simultaneous)."""
    if not tracks or not all(np.isfinite(tr.release) for tr in tracks):
        return tracks
    starts = [departure(tr) for tr in tracks]
    ref = max(starts)
    return [replace(tr, t=tr.t + (ref - start), reached={k: v + ref - start for k, v in tr.reached.items()},
                    events=[(t + ref - start, kind, v) for t, kind, v in tr.events], release=tr.release + ref - start)
            for tr, start in zip(tracks, starts)]


def departure(track: Track) -> float:
    """When a released ``track`` is first ``DEPARTURE_M`` from where it was at its release (linear between
    samples), s on its clock; its release time if it never gets that far."""
    at = positions_at(track.t, track.p, np.array([track.release]))[0]
    far = np.linalg.norm(track.p - at, axis=1) - DEPARTURE_M
    after = np.flatnonzero((track.t > track.release) & (far >= 0.0))
    if not len(after):
        return track.release
    i = int(after[0])
    if i == 0 or track.t[i - 1] < track.release:
        return float(track.t[i])
    return float(track.t[i - 1] + (track.t[i] - track.t[i - 1]) * -far[i - 1] / (far[i] - far[i - 1]))


def release_lags(tracks: list[Track]) -> list[float]:
    """Each released track's departure (:func:`departure`) after its release's TIMESYNC stamp, s."""
    return [departure(tr) - tr.release for tr in tracks if np.isfinite(tr.release)]


def _trim(track: Track, start: float, end: float) -> tuple[np.ndarray, np.ndarray]:
    """The track's polyline between times ``start`` and ``end`` (interpolated at both): ``(t, p)``."""
    t = np.concatenate([[start], track.t[(track.t > start) & (track.t < end)], [end]])
    return t, positions_at(track.t, track.p, t)


def _uav_report(track: Track, model: UavMission, scenario, need: float) -> UavReport:
    c = segment_clearances(track.p[:-1], track.p[1:], scenario, inflate=need)  # (S - 1, K)
    per_obstacle = c.min(axis=0) if len(c) else np.full(len(scenario.obstacles), np.inf)
    model_arr = model_arrivals(model)
    seqs = sorted(model_arr)
    window = (track.reached.get(seqs[0], np.nan), track.reached.get(seqs[-1], np.nan))
    height = _lowest_height(track, scenario, window)
    (liftoff, touchdown), (m_liftoff, m_touchdown) = track.span(), model_span(model)
    gathering = gathering_item(model.items) if np.isfinite(track.release) else None

    def error(seq: int, t: float) -> float:
        """Flown − modelled arrival: after a release both from the release (the model's: its gathering delay's
        end), before it both from the lift-off."""
        if gathering is not None and seq > gathering:
            return (track.reached[seq] - track.release) - (t - model.item_times()[gathering])
        return (track.reached[seq] - liftoff) - (t - m_liftoff)

    errors = {seq: error(seq, t) for seq, t in model_arr.items() if seq in track.reached}
    duration = touchdown - liftoff
    if gathering is not None:  # the hold lasted as long as the ground station waited, not the certified delay
        node = max(seq for seq in model_arr if seq < gathering)
        duration -= (track.release - track.reached[node]) - (model.item_times()[gathering] - model_arr[node])
    dev = _deviation(track, model, window)
    return UavReport(track.name, float(per_obstacle.min(initial=np.inf)), per_obstacle, height, liftoff,
                     duration, m_touchdown - m_liftoff, errors,
                     float(dev.max()) if dev.size else float("nan"),
                     float(np.sqrt(np.mean(dev ** 2))) if dev.size else float("nan"), track.rate_hz,
                     max((int(v) for _, kind, v in track.events if kind == "fence"), default=0))


def _lowest_height(track: Track, scenario, window: tuple[float, float]) -> float:
    """Lowest height of the flown track above the ground between ``window``'s times (first and last waypoint)."""
    inside = np.flatnonzero((track.t >= window[0]) & (track.t <= window[1]))
    if not len(inside):
        return float("nan")
    grid, p = scenario.terrain_grid, track.p[inside]
    if grid is None or len(p) < 2:
        return float(np.min(p[:, 2] - scenario.ground_height(p[:, :2])))
    return float(min(grid.segment_clearance(a, b) for a, b in zip(p[:-1], p[1:])))


def _formation_error(tracks: list[Track], models: list[UavMission], cruise: tuple[float, float],
                     model_cruise: tuple[float, float]) -> tuple[float, float]:
    """RMS and max over the flown cruise of each UAV's distance from its planned place relative to the formation's
    centroid, ``|(p_i − mean p) − (q_i − mean q)|``: p flown at t, q modelled at the same fraction of the modelled
    cruise (the shape planned there, whatever the clocks)."""
    if len(tracks) < 2 or not cruise[1] > cruise[0]:
        return float("nan"), float("nan")
    t = np.arange(cruise[0], cruise[1], 1.0 / FORMATION_HZ)
    tau = model_cruise[0] + (t - cruise[0]) * (model_cruise[1] - model_cruise[0]) / (cruise[1] - cruise[0])
    p = np.stack([positions_at(tr.t, tr.p, t) for tr in tracks])  # (N, T, 3)
    q = np.stack([positions_at(*m.trajectory(), tau) for m in models])
    err = np.linalg.norm((p - p.mean(axis=0)) - (q - q.mean(axis=0)), axis=2)
    return float(np.sqrt(np.mean(err ** 2))), float(err.max())
