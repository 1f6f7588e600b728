//! Host tests of the [`Vehicle`] runtime: two vehicles on the in-memory bus fly the
//! paper's scenario (small: N = 200 particles, Q = 64 bins) through the real
//! drivers (simulated bearing sensor behind the serial driver, COBS/CRC link over
//! the bus, simulated plant), cleanly and with faults injected: bad sensor replies,
//! garbage and truncated frames on the medium, a full transmitter.
//!
//! Invariant checked throughout: every vehicle finishes every step.

use crate::bearing::{BearingError, SerialBearing};
use crate::bus::{Bus, BusPort};
use crate::link::{encode_frame, link_buffer_len, LinkError, SerialLink};
use crate::runtime::{Event, Phase, RuntimeConfig, SealConfig, Vehicle, VehicleError};
use crate::sim::{SimBearing, SimPlant};
use crate::testutil::Throttle;
use crate::time::CellClock;
use cosearch_config::{paper, paper_agent_config};
use cosearch_core::agent::{Agent, AgentConfig, Strategy};
use cosearch_core::msg::{Heartbeat, Measurement, Message};
use cosearch_core::planner::PlannerConfig;
use cosearch_core::seal::{Reject, Sealer, TeamKey};
use cosearch_core::vehicle::{Dynamics, Kinematics};
use cosearch_core::BearingSensor;
use embedded_io::Write as _;
use std::cell::Cell;

const TEAM: usize = 2;
const STEPS: u32 = 3;
const TARGET: [f32; 2] = [30.0, 30.0];
const STARTS: [[f32; 2]; TEAM] = [paper::STARTS[0], paper::STARTS[1]];
const D_MIN: f32 = paper::PARAMS.planner.d_min;
const EPS: f32 = paper::PARAMS.planner.eps;
const BUS_CAP: usize = 2048;
/// Rounds (1 ms of the shared clock each) before a mission counts as hung.
const ROUND_CAP: u64 = 20_000;

type TestAgent = Agent<BearingSensor, 200, TEAM, 64>;
type Port<'a> = BusPort<'a, 3, BUS_CAP>;
type TestVehicle<'a> = Vehicle<
    'a,
    TestAgent,
    SerialBearing<SimBearing<'a, BearingSensor>>,
    SerialLink<Throttle<'a, Port<'a>>, { link_buffer_len(TEAM) }>,
    SimPlant<'a>,
    CellClock<'a>,
    TEAM,
>;

fn sensor() -> BearingSensor {
    paper::PARAMS.sensor().unwrap()
}

#[allow(dead_code)]
fn dynamics() -> Dynamics {
    paper::PARAMS.dynamics().unwrap()
}

fn at_rest(p: [f32; 2]) -> Kinematics {
    Kinematics {
        position: p.into(),
        velocity: [0.0, 0.0].into(),
    }
}

/// Vehicle `id` of the paper's pairwise team, small, with a planner that waits
/// 10 ticks for a silent teammate: the faults below stall a vehicle for several.
fn agent_config(id: u8) -> AgentConfig {
    let paper = paper_agent_config(id.into(), TEAM, Strategy::Pairwise, 11).unwrap();
    AgentConfig {
        planner: PlannerConfig {
            timeout_ticks: 10,
            ..paper.planner
        },
        particles: 200,
        bins: 64,
        pair_bins: 64,
        ..paper
    }
}

/// The team's key and digest: the simulated mission's, with this test's team.
fn seal() -> SealConfig {
    crate::mission::seal(TEAM, Strategy::Pairwise, 11)
}

/// `m` sealed as its sender would seal it, under `key`.
fn sealed(m: &Message<TEAM>, key: &[u8; 32]) -> Vec<u8> {
    let SealConfig { digest, .. } = seal();
    let mut sealer = Sealer::new(TeamKey::new(key), m.sender(), digest);
    let mut buf = [0u8; 256];
    sealer.seal(m, 1, &mut buf).unwrap().to_vec()
}

/// One wire frame (delimiters included) carrying `frame`.
fn wire(frame: &[u8]) -> Vec<u8> {
    let mut out = [0u8; link_buffer_len(TEAM)];
    let n = encode_frame::<{ link_buffer_len(TEAM) }>(frame, &mut out).unwrap();
    out[..n].to_vec()
}

fn runtime_config() -> RuntimeConfig {
    RuntimeConfig::simulated(TEAM)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Scenario {
    Clean,
    /// Vehicle 0 gets two bad replies at step 1; vehicle 1 three (all it asks for)
    /// at step 2.
    SensorFaults,
    /// A third station puts garbage, truncated, corrupt, oversize and foreign frames
    /// on the medium at steps 1 and 2.
    LinkGarbage,
    /// Vehicle 1's transmitter is full for 30 ms once it starts planning step 1.
    TxFull,
    /// Vehicle 1 seals with another configuration digest.
    Misconfigured,
}

/// What each vehicle reported, and where the vehicles ended.
struct Flight {
    events: [Vec<Event>; TEAM],
    errors: [Vec<VehicleError>; TEAM],
    truth: [Kinematics; TEAM],
    model: [Kinematics; TEAM],
}

fn fly(scenario: Scenario) -> Flight {
    let clock = Cell::new(0u64);
    let bus = Bus::<3, BUS_CAP>::new();
    let truth = STARTS.map(|p| Cell::new(at_rest(p)));
    let full = [Cell::new(false), Cell::new(false)];
    let mut agents: Vec<Box<TestAgent>> = (0..TEAM as u8)
        .map(|i| Box::new(TestAgent::new(&agent_config(i), sensor()).unwrap()))
        .collect();
    let mut injector: Port<'_> = bus.port(2).unwrap();
    let mut vehicles: Vec<TestVehicle<'_>> = agents
        .iter_mut()
        .enumerate()
        .map(|(i, a)| {
            let port = bus.port(i).unwrap();
            Vehicle::new(
                &mut **a,
                SerialBearing::new(SimBearing::new(sensor(), TARGET, &truth[i], 100 + i as u64)),
                SerialLink::new(Throttle {
                    io: port,
                    full: &full[i],
                }),
                SimPlant::new(&truth[i]),
                CellClock::new(&clock),
                runtime_config(),
                if scenario == Scenario::Misconfigured && i == 1 {
                    SealConfig {
                        digest: seal().digest ^ 1,
                        ..seal()
                    }
                } else {
                    seal()
                },
            )
            .unwrap()
        })
        .collect();

    // Fault scripts: (vehicle, step, replies injected one per request).
    let mut sensor_faults: Vec<(usize, u32, Vec<&'static [u8]>)> = match scenario {
        Scenario::SensorFaults => vec![
            (0, 1, vec![b"$BRG,2,0.1*00\r\n", b"garbage\r\n"]),
            (
                1,
                2,
                vec![
                    b"$BRG,9,nan*0F\r\n",
                    b"$BRG,9,4.0*44\r\n",
                    b"$BRG,9,0.0000000000000000000000000000000000000000000000000000000000000000000000000001*00\r\n",
                ],
            ),
        ],
        _ => Vec::new(),
    };
    let mut garbage_sent = [false; TEAM + 1];
    let mut throttle_until: Option<u64> = None;

    let mut events: [Vec<Event>; TEAM] = Default::default();
    let mut errors: [Vec<VehicleError>; TEAM] = Default::default();
    let mut rounds = 0;
    while vehicles.iter().any(|v| v.step() < STEPS) {
        rounds += 1;
        assert!(rounds < ROUND_CAP, "mission hung: {vehicles:?}");
        for (i, v) in vehicles.iter_mut().enumerate() {
            match v.poll() {
                Ok(Event::Waiting) => {}
                Ok(e) => events[i].push(e),
                Err(e) => errors[i].push(e),
            }
            // Sensor faults are loaded one at a time, each answering the next request.
            for (who, step, replies) in sensor_faults.iter_mut() {
                let now = v.step();
                let sim = v.bearing_mut().io_mut();
                if *who == i && now == *step && !sim.injection_pending() {
                    if let Some(r) = (!replies.is_empty()).then(|| replies.remove(0)) {
                        sim.inject_reply(r);
                    }
                }
            }
            if scenario == Scenario::TxFull
                && i == 1
                && v.step() == 1
                && v.phase() == Phase::Plan
                && throttle_until.is_none()
            {
                throttle_until = Some(clock.get() + 30);
                full[1].set(true);
            }
        }
        if throttle_until.is_some_and(|t| clock.get() >= t) {
            full[1].set(false);
        }
        if scenario == Scenario::LinkGarbage {
            let step = vehicles[0].step();
            let phase = vehicles[0].phase();
            if step == 1 && !garbage_sent[1] {
                garbage_sent[1] = true;
                put_garbage(&mut injector);
            }
            if step == 2 && phase == Phase::Plan && !garbage_sent[2] {
                garbage_sent[2] = true;
                put_garbage(&mut injector);
            }
        }
        clock.set(clock.get() + 1);
    }
    assert!(
        sensor_faults.iter().all(|f| f.2.is_empty()),
        "faults not all used"
    );
    Flight {
        events,
        errors,
        truth: [truth[0].get(), truth[1].get()],
        model: [
            vehicles[0].agent().kinematics(),
            vehicles[1].agent().kinematics(),
        ],
    }
}

/// Writes each kind of bad frame onto the medium, one write per kind: garbage,
/// a cut frame, a corrupt one, an oversize run, a frame forged without the key,
/// one from a sender outside the team, and a replay of a good one.
fn put_garbage(port: &mut Port<'_>) {
    let hb = |vehicle| Message::<TEAM>::Heartbeat(Heartbeat { vehicle, step: 1 });
    let good = wire(&sealed(&hb(1), &crate::mission::SIMULATION_KEY));
    let mut corrupt = good.clone();
    corrupt[3] ^= 0x40;
    let forged = wire(&sealed(&hb(1), &[7u8; 32]));
    // Vehicle 5 of this team's digest, with the team key: a sender outside it.
    let foreign = Message::<TEAM>::Measurement(Measurement {
        vehicle: 5,
        step: 1,
        position: [1.0, 1.0],
        velocity: [0.0, 0.0],
        z: 0.0,
    });
    let outside = wire(&sealed(&foreign, &crate::mission::SIMULATION_KEY));
    let oversize = [0x55u8; 400];
    for bytes in [
        &b"\x00\x05hello world\x00"[..],
        &good[..good.len() - 3],
        &corrupt,
        &oversize,
        &[0x00],
        &forged,
        &outside,
        &good,
        &good,
    ] {
        port.write(bytes).unwrap();
    }
}

fn advanced(events: &[Event]) -> Vec<(u32, bool, bool, [f32; 2])> {
    events
        .iter()
        .filter_map(|e| match *e {
            Event::Advanced {
                step,
                agreed,
                written,
                position,
                ..
            } => Some((step, agreed, written, position)),
            _ => None,
        })
        .collect()
}

/// Every vehicle flew steps 0, 1, 2 in order, wrote every setpoint, stayed apart,
/// and its model matches the plant.
fn assert_finished(f: &Flight) {
    let flown: Vec<_> = f.events.iter().map(|e| advanced(e)).collect();
    for (i, steps) in flown.iter().enumerate() {
        let ids: Vec<u32> = steps.iter().take(STEPS as usize).map(|s| s.0).collect();
        assert_eq!(ids, vec![0, 1, 2], "vehicle {i}: {:?}", f.events[i]);
        assert!(
            steps.iter().all(|s| s.2),
            "vehicle {i}: a setpoint was not written"
        );
        assert_eq!(
            f.truth[i], f.model[i],
            "vehicle {i}: plant and model disagree"
        );
    }
    for t in 0..STEPS as usize {
        let (a, b) = (flown[0][t].3, flown[1][t].3);
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        assert!(d >= D_MIN - EPS, "step {t}: {a:?} {b:?} only {d} m apart");
    }
}

fn fused(events: &[Event]) -> Vec<(u32, u8, bool, u8)> {
    events
        .iter()
        .filter_map(|e| match *e {
            Event::Fused {
                step,
                heard,
                timed_out,
                report,
            } => Some((step, heard, timed_out, report.fused)),
            _ => None,
        })
        .collect()
}

#[test]
fn two_vehicles_on_the_bus_fly_three_steps_of_the_paper_mission() {
    let f = fly(Scenario::Clean);
    assert_finished(&f);
    for i in 0..TEAM {
        assert_eq!(f.errors[i], vec![], "vehicle {i}");
        let flown = advanced(&f.events[i]);
        assert!(
            flown.iter().all(|s| s.1),
            "vehicle {i}: a plan was not agreed"
        );
        // Each step fused the own bearing and the peer's, heard before the timeout.
        let fu = fused(&f.events[i]);
        assert_eq!(
            &fu[..3],
            &[(0, 1, false, 2), (1, 1, false, 2), (2, 1, false, 2)]
        );
        let sensed = f.events[i]
            .iter()
            .filter(|e| matches!(e, Event::Sensed { z, .. } if z.is_finite()))
            .count();
        assert!(sensed >= 3);
    }
    // The vehicles moved.
    for i in 0..TEAM {
        assert_ne!(f.truth[i], at_rest(STARTS[i]));
    }
}

#[test]
fn bad_sensor_replies_are_typed_errors_and_every_step_still_completes() {
    let f = fly(Scenario::SensorFaults);
    assert_finished(&f);
    let bearing = |i: usize| -> Vec<BearingError> {
        f.errors[i]
            .iter()
            .filter_map(|e| match e {
                VehicleError::Bearing(b) => Some(*b),
                _ => None,
            })
            .collect()
    };
    assert_eq!(
        bearing(0),
        vec![BearingError::Checksum, BearingError::Malformed]
    );
    assert_eq!(
        bearing(1),
        vec![
            BearingError::NotFinite,
            BearingError::OutOfRange,
            BearingError::LineTooLong
        ]
    );
    // Vehicle 1 gave up its step-2 bearing and said so; vehicle 0 heard its
    // heartbeat, so it did not wait for the timeout, and fused its own bearing only.
    assert!(f.events[1].contains(&Event::NoMeasurement { step: 2 }));
    assert!(fused(&f.events[0]).contains(&(2, 1, false, 1)));
    assert!(fused(&f.events[1]).contains(&(2, 1, false, 1)));
}

#[test]
fn garbage_and_truncated_frames_are_typed_errors_and_every_step_still_completes() {
    let f = fly(Scenario::LinkGarbage);
    assert_finished(&f);
    for i in 0..TEAM {
        let link: Vec<LinkError> = f.errors[i]
            .iter()
            .filter_map(|e| match e {
                VehicleError::Link(l) => Some(*l),
                _ => None,
            })
            .collect();
        let rejected: Vec<Reject> = f.errors[i]
            .iter()
            .filter_map(|e| match e {
                VehicleError::Rejected(r) => Some(*r),
                _ => None,
            })
            .collect();
        // Twice each: garbage, the cut frame, the corrupt one, the oversize run;
        // the forged frame, the sender outside the team, and the good frame of
        // vehicle 1 played back: to 1 its own, to 0 older than its window.
        for want in [LinkError::Cobs, LinkError::Crc, LinkError::Oversize] {
            assert!(
                link.contains(&want),
                "vehicle {i}: {want:?} not in {link:?}"
            );
        }
        let replayed = if i == 0 {
            Reject::Replay
        } else {
            Reject::OwnId
        };
        for want in [Reject::Tag, Reject::UnknownSender, replayed] {
            assert!(
                rejected.contains(&want),
                "vehicle {i}: {want:?} not in {rejected:?}"
            );
        }
        assert!(link.len() >= 8, "vehicle {i}: {link:?}");
        assert!(
            f.errors[i]
                .iter()
                .all(|e| matches!(e, VehicleError::Link(_) | VehicleError::Rejected(_))),
            "{:?}",
            f.errors[i]
        );
    }
}

#[test]
fn a_full_transmitter_is_a_typed_error_and_every_step_still_completes() {
    let f = fly(Scenario::TxFull);
    assert_finished(&f);
    assert!(f.errors[1].contains(&VehicleError::Link(LinkError::TxFull)));
    assert!(f.errors[0].is_empty(), "{:?}", f.errors[0]);
}

/// A teammate of another configuration: each vehicle drops the other's frames
/// (counted as `wrong_config`), says so (`ConfigMismatch`, naming the other)
/// and never flies: every step it advances braking, so neither leaves its start.
#[test]
fn a_teammate_of_another_configuration_grounds_the_vehicle() {
    let f = fly(Scenario::Misconfigured);
    for (i, other) in [(0usize, 0b10u32), (1, 0b01)] {
        // The last step's event may wait behind its error in the outcome queue.
        assert!(advanced(&f.events[i]).len() >= STEPS as usize - 1);
        assert_eq!(f.truth[i], f.model[i]);
        assert!(
            f.errors[i].contains(&VehicleError::ConfigMismatch(other)),
            "vehicle {i}: {:?}",
            f.errors[i]
        );
        assert!(
            advanced(&f.events[i]).iter().all(|a| !a.1),
            "{:?}",
            f.events[i]
        );
        assert_eq!(f.truth[i], at_rest(STARTS[i]));
    }
}

#[test]
fn configurations_that_do_not_fit_the_agent_are_refused() {
    use crate::autopilot::{MavAutopilot, MavConfig};
    use crate::testutil::ScriptIo;
    use crate::time::StepClock;
    let mut agent = Box::new(TestAgent::new(&agent_config(1), sensor()).unwrap());
    let base = runtime_config();
    let bad = [
        RuntimeConfig { team: 0, ..base },
        RuntimeConfig { team: 3, ..base },
        RuntimeConfig { team: 1, ..base },
        RuntimeConfig { tick_ms: 0, ..base },
        RuntimeConfig {
            sensor_attempts: 0,
            ..base
        },
        RuntimeConfig {
            stream_ms: 0,
            ..base
        },
        RuntimeConfig {
            fence_margin_m: f32::NAN,
            ..base
        },
        RuntimeConfig {
            fence_margin_m: -1.0,
            ..base
        },
    ];
    let build = |agent: &mut TestAgent, config| {
        Vehicle::new(
            agent,
            SerialBearing::new(ScriptIo::new()),
            SerialLink::<_, 128>::new(ScriptIo::new()),
            MavAutopilot::new(ScriptIo::new(), MavConfig::new(2.0)),
            StepClock::new(0, 1),
            config,
            seal(),
        )
        .map(|_| ())
    };
    for (k, config) in bad.into_iter().enumerate() {
        assert_eq!(
            build(&mut agent, config),
            Err(VehicleError::Config),
            "config {k}"
        );
    }
    assert_eq!(build(&mut agent, base), Ok(()));
}

/// Frames of a far later step (here sealed with the team key, as a faulty
/// teammate would send them) are rejected as implausible, one by one, and never
/// fill the hold queue: no `Backlog`, and the next step's frames still get held.
#[test]
fn frames_of_far_later_steps_are_rejected_and_never_jam_the_hold_queue() {
    use crate::autopilot::{MavAutopilot, MavConfig};
    use crate::testutil::ScriptIo;
    use crate::time::StepClock;
    let mut agent = Box::new(TestAgent::new(&agent_config(0), sensor()).unwrap());
    let mut v = Vehicle::new(
        &mut *agent,
        SerialBearing::new(ScriptIo::new()),
        SerialLink::<_, 128>::new(ScriptIo::new()),
        MavAutopilot::new(ScriptIo::new(), MavConfig::new(2.0)),
        StepClock::new(0, 1),
        runtime_config(),
        seal(),
    )
    .unwrap();
    let SealConfig { key, digest, .. } = seal();
    let mut peer = Sealer::new(key, 1, digest);
    let mut buf = [0u8; 256];
    let flood = 2 * super::runtime::HOLD;
    for k in 0..flood {
        let far = Message::<TEAM>::Heartbeat(Heartbeat {
            vehicle: 1,
            step: u32::MAX - k as u32,
        });
        let frame = peer.seal(&far, 0, &mut buf).unwrap().to_vec();
        v.link_mut().io_mut().feed(&wire(&frame));
    }
    // The next step's measurement, after the flood: held, not refused.
    let next = Message::<TEAM>::Measurement(Measurement {
        vehicle: 1,
        step: 1,
        position: STARTS[1],
        velocity: [0.0, 0.0],
        z: 0.5,
    });
    let frame = peer.seal(&next, 0, &mut buf).unwrap().to_vec();
    v.link_mut().io_mut().feed(&wire(&frame));
    let mut errors = Vec::new();
    for _ in 0..4 * flood {
        if let Err(e) = v.poll() {
            errors.push(e);
        }
    }
    assert_eq!(v.rejected().get(Reject::Step), flood as u32, "{errors:?}");
    assert_eq!(v.rejected().total(), flood as u32, "{errors:?}");
    assert!(!errors.contains(&VehicleError::Backlog), "{errors:?}");
}

/// Vehicle `i` of the restart test, its plant `truth[i]`.
fn restartable<'a>(
    a: &'a mut TestAgent,
    i: usize,
    port: Port<'a>,
    runtime: RuntimeConfig,
    truth: &'a [Cell<Kinematics>; TEAM],
    full: &'a [Cell<bool>; TEAM],
    clock: &'a Cell<u64>,
) -> TestVehicle<'a> {
    Vehicle::new(
        a,
        SerialBearing::new(SimBearing::new(sensor(), TARGET, &truth[i], 300 + i as u64)),
        SerialLink::new(Throttle {
            io: port,
            full: &full[i],
        }),
        SimPlant::new(&truth[i]),
        CellClock::new(clock),
        runtime,
        seal(),
    )
    .unwrap()
}

/// A vehicle whose flight computer restarts mid-mission (a fresh agent at step 0,
/// its state from the plant; the autopilot's fixes go on) hears its
/// teammate's step while it listens (`join_ms`), rejoins it from the fix
/// instead of starting at 0 (it asks where its teammate is, and is told), and
/// flies agreed plans with it again: it is no longer presumed failed. The team
/// stays apart throughout.
#[test]
fn a_restarted_vehicle_rejoins_its_teams_step() {
    const DOWN_AT: u32 = 3;
    const UP_AT: u32 = 7;
    const END: u32 = 12;
    let clock = Cell::new(0u64);
    let bus = Bus::<3, BUS_CAP>::new();
    let truth = STARTS.map(|p| Cell::new(at_rest(p)));
    let full = [Cell::new(false), Cell::new(false)];
    let mut a0 = Box::new(TestAgent::new(&agent_config(0), sensor()).unwrap());
    let mut a1 = Box::new(TestAgent::new(&agent_config(1), sensor()).unwrap());
    // The restarted computer's memory: nothing of the first run's agent.
    let mut rebooted = Box::new(TestAgent::empty(sensor()));
    let mut spare = Some(&mut *rebooted);
    let make = |a, i, runtime| {
        let port = bus.port(i).unwrap();
        restartable(a, i, port, runtime, &truth, &full, &clock)
    };
    let mut v0 = make(&mut a0, 0, runtime_config());
    let mut v1 = Some(make(&mut a1, 1, runtime_config()));
    // The radio survives the computer's restart.
    let mut radio1 = None;
    let mut events1 = Vec::new();
    let mut flown0 = Vec::new();
    let mut rejoin_fixes = 0;
    let mut closest = f32::INFINITY;
    let mut rounds = 0;
    while v0.step() < END || v1.as_ref().is_some_and(|v| v.step() < END) {
        rounds += 1;
        assert!(rounds < 4 * ROUND_CAP, "mission hung: {v0:?} {v1:?}");
        if let Ok(Event::Advanced { step, agreed, .. }) = v0.poll() {
            flown0.push((step, agreed));
        }
        if let Some(v) = v1.as_mut() {
            match v.poll() {
                Ok(e @ (Event::Advanced { .. } | Event::Rejoined { .. })) => events1.push(e),
                // The step after a rejoin starts from the plant, not the
                // braked model.
                Ok(Event::Navigated { .. })
                    if matches!(events1.last(), Some(Event::Rejoined { .. })) =>
                {
                    assert_eq!(
                        v.agent().kinematics(),
                        truth[1].get(),
                        "rejoined off the plant"
                    );
                    rejoin_fixes += 1;
                }
                _ => {}
            }
        }
        if let Some(v) = v1.take_if(|v| v.step() == DOWN_AT && radio1.is_none() && spare.is_some())
        {
            // Killed: its agent's memory is gone with it.
            radio1 = Some(v.release().1.release().io);
        }
        if let Some(a1) = spare.take_if(|_| v1.is_none() && v0.step() == UP_AT) {
            // Rebooted: configured afresh, its own state from the plant.
            a1.init(&agent_config(1)).unwrap();
            a1.set_kinematics(truth[1].get()).unwrap();
            let listen = RuntimeConfig {
                join_ms: clock.get() + 200,
                ..runtime_config()
            };
            let port = radio1.take().unwrap();
            v1 = Some(restartable(a1, 1, port, listen, &truth, &full, &clock));
        }
        let d = (truth[0].get().position - truth[1].get().position).norm();
        closest = closest.min(d);
        clock.set(clock.get() + 1);
    }
    assert!(closest >= D_MIN - EPS, "closest approach {closest} m");
    let rejoined: Vec<_> = events1
        .iter()
        .filter_map(|e| match *e {
            Event::Rejoined { from, to } => Some((from, to)),
            _ => None,
        })
        .collect();
    // Straight from step 0 to the team's step, or through a step the radio
    // still held from before the restart.
    assert!(matches!(rejoined[..], [(0, _), ..]), "{events1:?}");
    assert!(
        rejoined.last().is_some_and(|r| r.1 >= UP_AT),
        "{rejoined:?}"
    );
    assert!(rejoin_fixes >= 1, "{events1:?}");
    // Back in the team: the last steps are agreed by both (vehicle 0 needs 1's
    // confirmation, so 1 is not presumed failed).
    let last1: Vec<_> = advanced(&events1)
        .iter()
        .rev()
        .take(2)
        .map(|s| s.1)
        .collect();
    assert_eq!(last1, vec![true, true], "{events1:?}");
    let last0: Vec<_> = flown0.iter().rev().take(2).map(|s| s.1).collect();
    assert_eq!(last0, vec![true, true], "{flown0:?}");
}

/// How the failing vehicle of the failsafe tests fails, from step 2 on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    /// Its autopilot stops sending positions.
    Navigation,
    /// Its autopilot stops sending heartbeats.
    Heartbeat,
    /// Its navigation solution puts it 5 m outside the field.
    Fence,
}

/// What the failsafe tests saw.
struct Failed {
    /// The failing vehicle's events, and its teammate's.
    events: Vec<Event>,
    teammate_events: Vec<Event>,
    /// The teammate's step at the end.
    teammate_steps: u32,
    closest: f32,
    plant: Kinematics,
    landed: bool,
    status: crate::autopilot::Status,
    hold_sent: u32,
    dynamics: cosearch_core::vehicle::Dynamics,
}

/// A 2-vehicle team whose vehicle `who` fails by `fault` at step 2.
fn fly_into_failsafe(fault: Fault, action: crate::runtime::FailsafeAction, who: usize) -> Failed {
    let clock = Cell::new(0u64);
    let bus = Bus::<3, BUS_CAP>::new();
    let truth = STARTS.map(|p| Cell::new(at_rest(p)));
    let full = [Cell::new(false), Cell::new(false)];
    let mut a0 = Box::new(TestAgent::new(&agent_config(0), sensor()).unwrap());
    let mut a1 = Box::new(TestAgent::new(&agent_config(1), sensor()).unwrap());
    let runtime = RuntimeConfig {
        nav_timeout_ms: 100,
        heartbeat_timeout_ms: 100,
        failsafe: action,
        ..runtime_config()
    };
    let mut vs = [(0, &mut a0), (1, &mut a1)]
        .map(|(id, a)| restartable(a, id, bus.port(id).unwrap(), runtime, &truth, &full, &clock));
    let other = 1 - who;
    let (mut events, mut teammate_events) = (Vec::new(), Vec::new());
    let mut injected = false;
    let mut closest = f32::INFINITY;
    let mut hold_from = None;
    let mut rounds = 0;
    // Long enough for every failsafe's timeout, and for the teammate to fly on.
    while vs[other].step() < 10 || clock.get() < 1_000 {
        rounds += 1;
        assert!(rounds < 2 * ROUND_CAP, "mission hung: {vs:?}");
        for (i, v) in vs.iter_mut().enumerate() {
            let Ok(e) = v.poll() else { continue };
            if i == who && matches!(e, Event::Failsafe { .. }) {
                hold_from = Some(v.autopilot().applied());
            }
            if e != Event::Waiting {
                if i == who {
                    &mut events
                } else {
                    &mut teammate_events
                }
                .push(e);
            }
        }
        if vs[who].step() == 2 && !injected {
            injected = true;
            let plant = vs[who].autopilot_mut();
            match fault {
                Fault::Navigation => plant.silence_navigation(true),
                Fault::Heartbeat => plant.silence_heartbeat(true),
                Fault::Fence => truth[who].set(at_rest([-5.0, STARTS[who][1]])),
            }
        }
        if fault != Fault::Fence {
            let d = (truth[0].get().position - truth[1].get().position).norm();
            closest = closest.min(d);
        }
        clock.set(clock.get() + 1);
    }
    let plant = vs[who].autopilot();
    Failed {
        events,
        teammate_events,
        teammate_steps: vs[other].step(),
        closest,
        plant: truth[who].get(),
        landed: plant.landed(),
        status: plant.status(),
        hold_sent: plant.applied() - hold_from.unwrap_or(plant.applied()),
        dynamics: *vs[who].agent().dynamics(),
    }
}

/// Each failsafe takes the vehicle out of the mission once, for good: it
/// stops at the step it was in, holds where its last fix put it (at rest,
/// setpoints streamed; where its segment is now when its navigation failed)
/// or lands, says so in its heartbeat, and tells its teammate it is out,
/// from a state whose reach holds where it ends up. The teammate reports it
/// once, keeps stepping (braking, when the one out is vehicle 0, which holds
/// the planning quorum's tie of a team of two), and the two stay apart.
#[test]
fn failsafes_hold_or_land_and_the_team_flies_on() {
    use crate::autopilot::Status;
    use crate::runtime::{FailsafeAction, FailsafeReason};
    for (fault, action, reason, who) in [
        (
            Fault::Navigation,
            FailsafeAction::Hold,
            FailsafeReason::NoNavigation,
            1,
        ),
        (
            Fault::Heartbeat,
            FailsafeAction::Land,
            FailsafeReason::NoHeartbeat,
            1,
        ),
        (
            Fault::Fence,
            FailsafeAction::Hold,
            FailsafeReason::Geofence,
            1,
        ),
        (
            Fault::Navigation,
            FailsafeAction::Land,
            FailsafeReason::NoNavigation,
            0,
        ),
    ] {
        let case = format!("{fault:?} of vehicle {who}");
        let f = fly_into_failsafe(fault, action, who);
        let outs: Vec<_> = f
            .events
            .iter()
            .filter_map(|e| match *e {
                Event::Failsafe { step, reason } => Some((step, reason)),
                _ => None,
            })
            .collect();
        let [(left, why)] = outs[..] else {
            panic!("{case}: {:?}", f.events);
        };
        assert!(left >= 2 && why == reason, "{case}: {:?}", f.events);
        let after = f
            .events
            .iter()
            .skip_while(|e| !matches!(e, Event::Failsafe { .. }))
            .filter(|e| matches!(e, Event::Advanced { .. } | Event::Planning { .. }))
            .count();
        assert_eq!(after, 0, "{case}: flew on after its failsafe");
        assert_eq!(f.status, Status::Failsafe, "{case}");
        assert!(f.teammate_steps >= 10, "{case}: the teammate stopped");
        // The teammate heard it leave, once, with where it holds.
        let heard: Vec<_> = f
            .teammate_events
            .iter()
            .filter_map(|e| match *e {
                Event::TeammateOut {
                    id,
                    step,
                    position,
                    velocity,
                    landing,
                } => Some((id, step, position, velocity, landing)),
                _ => None,
            })
            .collect();
        let [(id, step, position, velocity, landing)] = heard[..] else {
            panic!("{case}: {:?}", f.teammate_events);
        };
        // It left in the step it was flying (the failsafe came while it
        // was at that step, or just after it began that step's segment).
        assert_eq!(
            (usize::from(id), landing),
            (who, action == FailsafeAction::Land),
            "{case}"
        );
        assert!(step == left || step + 1 == left, "{case}: {step} {left}");
        // Where it ended up lies in the box its teammate plans around: one
        // step of any flight from the notice's state, then braking.
        let notice = Kinematics {
            position: position.into(),
            velocity: velocity.into(),
        };
        let (lo, hi) = f.dynamics.reach_box(&notice, 1);
        let fence = fault == Fault::Fence;
        if !fence {
            let p = f.plant.position;
            let inside = (0..2).all(|a| p[a] >= lo[a] - EPS && p[a] <= hi[a] + EPS);
            assert!(inside, "{case}: at {p:?}, box {lo:?} .. {hi:?}");
        }
        match action {
            FailsafeAction::Hold => {
                assert!(f.hold_sent >= 3, "{case}: {} holds", f.hold_sent);
                assert_eq!(f.plant.velocity, Kinematics::default().velocity, "{case}");
                assert!(!f.landed);
            }
            FailsafeAction::Land => assert!(f.landed, "{case}"),
        }
        if fence {
            assert_eq!(
                f.plant.position[0], -5.0,
                "held where the fence was crossed"
            );
            // The notice gives the state the step began in, inside the field.
            assert!(position[0] >= 0.0, "{case}: {position:?}");
        } else {
            assert!(f.closest >= D_MIN - EPS, "{case}: {} m", f.closest);
        }
    }
}

/// In real time a vehicle with no segment to fly (listening before its first
/// step, or after a rejoin) streams a hold where its fix is, at rest: an
/// autopilot can be put in offboard mode before the mission, and its stream
/// never lapses.
#[test]
fn with_no_segment_the_stream_holds_the_fix() {
    let clock = Cell::new(0u64);
    let bus = Bus::<3, BUS_CAP>::new();
    let truth = STARTS.map(|p| Cell::new(at_rest(p)));
    let full = [Cell::new(false), Cell::new(false)];
    let mut a0 = Box::new(TestAgent::new(&agent_config(0), sensor()).unwrap());
    let runtime = RuntimeConfig {
        step_period_ms: 1000,
        join_ms: 1000,
        ..runtime_config()
    };
    let mut v = restartable(
        &mut a0,
        0,
        bus.port(0).unwrap(),
        runtime,
        &truth,
        &full,
        &clock,
    );
    for _ in 0..900 {
        let _ = v.poll();
        clock.set(clock.get() + 1);
    }
    assert_eq!(v.step(), 0, "still listening");
    // One every stream_ms (50) from the first fix on.
    let holds = v.autopilot().applied();
    assert!((15..=19).contains(&holds), "{holds} holds in 900 ms");
    assert_eq!(truth[0].get(), at_rest(STARTS[0]), "held where it was");
}

/// The safe state after a restart mid-mission (the M4F image boots into it
/// after a watchdog reset): the vehicle holds where its autopilot says it is,
/// never moves it, and tells the team it is out at once, then again every
/// second with that position.
#[test]
fn after_a_restart_the_vehicle_holds_and_tells_the_team_it_is_out() {
    use crate::link::Link as _;
    use crate::mission::{self, MissionBus, TEAM};
    use cosearch_core::seal::Opener;
    let mut agent = Box::new(mission::build(0, TEAM, Strategy::Pairwise, mission::SEED).unwrap());
    let bus = MissionBus::new();
    let at = Kinematics {
        position: [12.0, 7.0].into(),
        velocity: [0.0, 0.0].into(),
    };
    let r = mission::recover(&mut agent, &bus, at, 3_000).unwrap();
    assert!(r.out, "{r:?}");
    // A hold every 50 ms for 3 s, and the autopilot never moved.
    assert!((55..=61).contains(&r.setpoints), "{r:?}");
    assert_eq!(r.moved_m, 0.0, "{r:?}");
    // Notices at 0, 1, 2 and 3 s at most: each one opens at a teammate as
    // an out notice of vehicle 0 at the fix.
    assert!((3..=4).contains(&r.notices), "{r:?}");
    let seal = mission::seal(TEAM, Strategy::Pairwise, mission::SEED);
    let mut opener = Opener::<TEAM>::new(seal.key, 1, TEAM, seal.digest);
    let mut link = SerialLink::<_, { link_buffer_len(TEAM) }>::new(bus.port(1).unwrap());
    let (mut opened, mut at_fix) = (0, 0);
    while let Ok(Some(frame)) = link.recv() {
        let (m, _) = opener.open(frame).unwrap();
        let Message::Out(o) = m else {
            panic!("{m:?}");
        };
        assert_eq!((o.vehicle, o.landing), (0, false));
        // The first goes out at once, before the autopilot's first fix:
        // its state is unknown then.
        if opened == 0 && o.state.iter().all(|x| x.is_nan()) {
            opened += 1;
            continue;
        }
        assert_eq!(o.state, [12.0, 7.0, 0.0, 0.0], "{o:?}");
        (opened, at_fix) = (opened + 1, at_fix + 1);
    }
    assert_eq!(opened, r.notices);
    assert!(at_fix >= 2, "{at_fix} notices at the fix");
}

/// A vehicle that leaves before any navigation fix (a restart whose
/// autopilot has not reported yet) still tells its team, with an unknown
/// (NaN) state: a teammate marks it out and keeps the state it last heard.
#[test]
fn a_vehicle_out_before_any_fix_still_tells_the_team() {
    use crate::link::Link as _;
    use crate::runtime::FailsafeReason;
    use cosearch_core::seal::Opener;
    let clock = Cell::new(0u64);
    let bus = Bus::<3, BUS_CAP>::new();
    let truth = STARTS.map(|p| Cell::new(at_rest(p)));
    let full = [Cell::new(false), Cell::new(false)];
    let mut a1 = Box::new(TestAgent::new(&agent_config(1), sensor()).unwrap());
    let mut v = restartable(
        &mut a1,
        1,
        bus.port(1).unwrap(),
        runtime_config(),
        &truth,
        &full,
        &clock,
    );
    v.autopilot_mut().silence_navigation(true);
    v.leave_mission(FailsafeReason::Restarted);
    for _ in 0..1_500 {
        let _ = v.poll();
        clock.set(clock.get() + 1);
    }
    assert_eq!(v.phase(), Phase::Failsafe);
    let SealConfig { key, digest, .. } = seal();
    let mut opener = Opener::<TEAM>::new(key, 0, TEAM, digest);
    let mut link = SerialLink::<_, { link_buffer_len(TEAM) }>::new(bus.port(0).unwrap());
    let mut a0 = TestAgent::new(&agent_config(0), sensor()).unwrap();
    let mut notices = 0;
    while let Ok(Some(frame)) = link.recv() {
        let (m, _) = opener.open(frame).unwrap();
        let Message::Out(o) = m else {
            panic!("{m:?}");
        };
        assert!(o.state.iter().all(|x| x.is_nan()), "{o:?}");
        a0.receive(&m, 0).unwrap();
        notices += 1;
    }
    assert_eq!(notices, 2, "at 0 and 1 s");
    assert_eq!(a0.teammates_out(), 0b10);
    assert_eq!(a0.presumed_lost(), 0b10);
}
