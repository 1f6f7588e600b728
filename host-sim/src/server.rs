//! The world as a server for a team of vehicle processes (`cosearch world`,
//! and inside `cosearch team`): each vehicle's plant, its bearing sensor and
//! the target, behind one TCP listener per vehicle, and the team's radio as a
//! UDP relay that applies the scenario's impairments ([`crate::relay`]).
//!
//! On a vehicle's sensor stream the world answers each `$BRQ` with a `$BRG`
//! drawn from core's sensor model with the vehicle's own noise stream
//! (`stream::sensor(i)`, the one `cosearch run` and the flight missions draw).
//! Each vehicle's autopilot is a MAVLink 2 endpoint on its own UDP port
//! (`cosearch_firmware::sim::SimAutopilot`, a perfect autopilot): the plant
//! becomes each position + velocity setpoint and reports its position in
//! reply, and answers each heartbeat with its own. A restarted process thus
//! starts where its plant is. While a vehicle's sensor stream is closed (its
//! process died) its plant brakes, one step per step period, as an autopilot
//! that lost its offboard stream would.
//!
//! Every datagram to the relay's socket from a vehicle's radio address is that
//! vehicle's frame; the relay decides which teammates get it and when, and the
//! world sends each copy from the relay's socket to the teammate's address.
//! The relay reads the scenario's radio schedule at each frame's own step.
//!
//! Invariants: nothing blocks but the 1 ms sleep of an idle loop; a line that is
//! not a request is ignored; a non-finite setpoint moves nothing; every change
//! of a plant's position is kept with its time, so the closest pass of any two
//! plants is read over the whole mission, at every instant.

use crate::relay::{Relay, RelayStats};
use crate::scenario::Scenario;
use cosearch_core::rng::{stream, stream_seed};
use cosearch_core::vehicle::{Dynamics, Kinematics};
use cosearch_core::BearingSensor;
use cosearch_firmware::bearing::REQUEST;
use cosearch_firmware::line::{Feed, LineBuffer, LINE_MAX};
use cosearch_firmware::process::config::{
    AutopilotSpec, DevicesSpec, MissionSpec, RadioSpec as VehicleRadio, ReportSpec, TimingSpec,
    VehicleConfig,
};
use cosearch_firmware::sim::{AnyMotion, Motion as _, Perfect, SimAutopilot, SimBearing, Tracking};
use embedded_io::{Read as _, Write as _};
use serde::Serialize;
use std::cell::Cell;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How a team's processes are timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeamTiming {
    /// The step period is `dt / time_scale`.
    pub time_scale: f32,
}

/// The world's sockets and the vehicles' configurations, before it serves.
pub struct WorldSetup {
    listeners: Vec<TcpListener>,
    autopilots: Vec<UdpSocket>,
    relay_socket: UdpSocket,
    radios: Vec<SocketAddr>,
    /// Each vehicle's configuration, by id.
    pub configs: Vec<VehicleConfig>,
    /// The step period, ms.
    pub step_ms: u64,
}

/// What the world saw of a mission.
#[derive(Debug, Clone, Default, Serialize)]
pub struct WorldReport {
    /// Each plant's positions with the world's time (ms): one entry per
    /// change, from its start.
    pub track: Vec<Vec<(u64, [f32; 2])>>,
    /// Each plant's positions after each step it braked through while no
    /// process flew it, one list per time its process was down, in order.
    pub braked: Vec<Vec<Vec<[f32; 2]>>>,
    /// Connections accepted per vehicle (a restart is a second one).
    pub connections: Vec<u32>,
    /// Bearing requests answered per vehicle.
    pub answered: Vec<u32>,
    /// The relay's counts.
    pub relay: RelayStats,
}

fn io_err(what: &str) -> impl Fn(io::Error) -> String + '_ {
    move |e| format!("{what}: {e}")
}

/// A free UDP port on loopback (bound and released: the vehicle binds it).
fn free_udp() -> Result<SocketAddr, String> {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map_err(io_err("udp port"))
}

/// The team key file's text: 64 hex digits from the system's random source.
pub fn new_key_hex() -> Result<String, String> {
    let mut key = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut key))
        .map_err(io_err("/dev/urandom"))?;
    Ok(key.iter().map(|b| format!("{b:02x}")).collect::<String>() + "\n")
}

impl WorldSetup {
    /// Binds the world's sockets on loopback and writes the vehicles'
    /// configurations for scenario `s` flown from seed `seed`.
    pub fn new(s: &Scenario, seed: u64, timing: TeamTiming) -> Result<Self, String> {
        s.validate().map_err(|e| e.to_string())?;
        let strategy = match s.strategy.name() {
            name @ ("single" | "pairwise" | "joint") => name.to_string(),
            other => {
                return Err(format!(
                    "strategy {other}: a team of processes flies single, pairwise or joint"
                ))
            }
        };
        if s.sensor_faults != Default::default()
            || s.wrong_prior.is_some()
            || !s.failures.is_empty()
            || !s.restarts.is_empty()
        {
            return Err(
                "a team of processes simulates no sensor faults, wrong priors, failures or \
                 restarts: use --kill and --restart"
                    .into(),
            );
        }
        if !(timing.time_scale.is_finite() && timing.time_scale > 0.0) {
            return Err("--time-scale: must be finite and positive".into());
        }
        let n = s.team.starts.len();
        let listeners = (0..n)
            .map(|_| {
                let l = TcpListener::bind("127.0.0.1:0")?;
                l.set_nonblocking(true)?;
                Ok(l)
            })
            .collect::<io::Result<Vec<_>>>()
            .map_err(io_err("device listener"))?;
        let relay_socket = UdpSocket::bind("127.0.0.1:0").map_err(io_err("relay"))?;
        relay_socket
            .set_nonblocking(true)
            .map_err(io_err("relay"))?;
        let relay = relay_socket.local_addr().map_err(io_err("relay"))?;
        let radios = (0..n).map(|_| free_udp()).collect::<Result<Vec<_>, _>>()?;
        let autopilots = (0..n)
            .map(|_| {
                let s = UdpSocket::bind("127.0.0.1:0")?;
                s.set_nonblocking(true)?;
                Ok(s)
            })
            .collect::<io::Result<Vec<_>>>()
            .map_err(io_err("autopilot socket"))?;
        let step_ms = (f64::from(s.dt) * 1000.0 / f64::from(timing.time_scale))
            .round()
            .max(1.0) as u64;
        let mut configs = Vec::new();
        for (id, ((l, radio), ap)) in listeners.iter().zip(&radios).zip(&autopilots).enumerate() {
            let device = l.local_addr().map_err(io_err("device listener"))?;
            let autopilot = ap.local_addr().map_err(io_err("autopilot socket"))?;
            configs.push(VehicleConfig {
                id,
                key_file: PathBuf::from("team.key"),
                mission: MissionSpec {
                    team: n,
                    strategy: strategy.clone(),
                    seed,
                    steps: s.steps,
                    starts: s.team.starts.clone(),
                },
                params: s.vehicle_params(id),
                radio: VehicleRadio {
                    bind: *radio,
                    peers: vec![relay],
                },
                devices: DevicesSpec { sensor: device },
                autopilot: AutopilotSpec {
                    address: autopilot,
                    bind: SocketAddr::from(([127, 0, 0, 1], 0)),
                    ..world_autopilot()
                },
                timing: team_timing(timing.time_scale, step_ms),
                report: ReportSpec {
                    d_side: s.localization.d_side,
                    entropy_cell: s.localization.entropy_cell,
                    snapshot_steps: crate::world::SNAPSHOT_STEPS.to_vec(),
                },
            });
        }
        Ok(Self {
            listeners,
            autopilots,
            relay_socket,
            radios,
            configs,
            step_ms,
        })
    }

    /// Writes `team.key` (a fresh random key) and `vehicle-<id>.toml` into
    /// `dir`; returns the configuration files.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, String> {
        std::fs::create_dir_all(dir).map_err(io_err(&dir.display().to_string()))?;
        let key = dir.join("team.key");
        std::fs::write(&key, new_key_hex()?).map_err(io_err("team.key"))?;
        let mut files = Vec::new();
        for c in &self.configs {
            let path = dir.join(format!("vehicle-{}.toml", c.id));
            let text = toml::to_string(c).map_err(|e| format!("vehicle-{}.toml: {e}", c.id))?;
            std::fs::write(&path, text).map_err(io_err(&path.display().to_string()))?;
            files.push(path);
        }
        Ok(files)
    }
}

/// Mixed into a vehicle's sensor stream seed for its autopilot's gusts and noise.
const AUTOPILOT_STREAM: u64 = 0x6175_746f_7069_6c74;

/// How the world's autopilots meet their vehicles: system 1, the field at the
/// local origin, 10 m up (exact in f32: a perfect autopilot reports the model).
fn world_autopilot() -> AutopilotSpec {
    AutopilotSpec {
        address: SocketAddr::from(([127, 0, 0, 1], 0)),
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        system_id: 1,
        component_id: cosearch_firmware::autopilot::mav::ONBOARD_COMPUTER,
        autopilot_component: 1,
        altitude_m: 10.0,
        origin_ned: [0.0, 0.0],
    }
}

/// A team vehicle's wait for its teammates' measurements, ms.
const COLLECT_MS: u64 = 1_000;

/// The runtime timing of a team's vehicles: the paper's waits, made generous
/// so that on a loaded host a clean step still ends by agreement (planner
/// ticks of 50 ms: a teammate computing its proposal is not skipped as
/// silent), and a join longer than a collection and three step periods, so a
/// restarted vehicle hears its team before it would fly step 0.
fn team_timing(time_scale: f32, step_ms: u64) -> TimingSpec {
    TimingSpec {
        time_scale,
        tick_ms: 50,
        sensor_timeout_ms: 500,
        sensor_attempts: 3,
        collect_timeout_ms: COLLECT_MS,
        plan_timeout_ms: 10_000,
        join_ms: COLLECT_MS + 3 * step_ms,
        linger_ms: (4 * step_ms).max(500),
        // A step's fix and bearing may take the three sensor timeouts: the
        // perfect autopilot reports only in answer to the vehicle.
        nav_timeout_ms: 5_000,
        heartbeat_timeout_ms: 5_000,
        ..TimingSpec::default()
    }
}

/// One vehicle's end of the world.
struct Station<'a> {
    listener: TcpListener,
    stream: Option<TcpStream>,
    line: LineBuffer<LINE_MAX>,
    sensor: SimBearing<'a, BearingSensor>,
    mav: UdpSocket,
    autopilot: SimAutopilot<'a, AnyMotion>,
    /// Where the vehicle's MAVLink datagrams come from.
    vehicle: Option<SocketAddr>,
    truth: &'a Cell<Kinematics>,
    track: Vec<(u64, [f32; 2])>,
    braked: Vec<Vec<[f32; 2]>>,
    connections: u32,
    /// When the plant last braked on its own.
    braked_at: u64,
}

impl Station<'_> {
    fn position(&self) -> [f32; 2] {
        let p = self.truth.get().position;
        [p[0], p[1]]
    }

    /// Keeps the plant's position if it changed.
    fn record(&mut self, now: u64) {
        let p = self.position();
        if self.track.last().is_none_or(|&(_, q)| q != p) {
            self.track.push((now, p));
        }
    }

    /// Accepts a (new) sensor connection: the old one is dropped.
    fn accept(&mut self) {
        let Ok((stream, _)) = self.listener.accept() else {
            return;
        };
        if stream.set_nodelay(true).is_err() || stream.set_nonblocking(true).is_err() {
            return;
        }
        self.stream = Some(stream);
        self.line.clear();
        self.connections += 1;
    }

    /// Serves what the vehicle sent; `now` is the world's clock (ms), `sim_ms`
    /// the simulated time the autopilot flies in (the clock times the time
    /// scale: a vehicle's step lasts dt of it).
    fn serve(&mut self, now: u64, sim_ms: u64) {
        self.serve_autopilot();
        self.autopilot.tick(sim_ms);
        self.send_replies();
        self.record(now);
        let mut buf = [0u8; 512];
        let Some(stream) = self.stream.as_mut() else {
            return;
        };
        let n = match stream.read(&mut buf) {
            Ok(0) => {
                self.stream = None;
                self.braked_at = now;
                return;
            }
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
            Err(_) => {
                self.stream = None;
                self.braked_at = now;
                return;
            }
        };
        for &b in &buf[..n] {
            if self.line.push(b) != Feed::Line {
                continue;
            }
            let line = self.line.line();
            if line.starts_with(b"$") && line[1..].starts_with(REQUEST.as_bytes()) {
                let _ = self.sensor.write(line);
                let _ = self.sensor.write(b"\r\n");
                let mut reply = [0u8; LINE_MAX];
                let k = self.sensor.read(&mut reply).unwrap_or(0);
                if let Some(s) = self.stream.as_mut() {
                    if s.write_all(&reply[..k]).is_err() {
                        self.stream = None;
                        self.braked_at = now;
                        return;
                    }
                }
            }
        }
    }

    /// Feeds the vehicle's MAVLink datagrams to its autopilot and sends the
    /// replies back, all of them before the next datagram is read: a reply
    /// always reflects every setpoint before it.
    fn serve_autopilot(&mut self) {
        let mut datagram = [0u8; 2048];
        loop {
            match self.mav.recv_from(&mut datagram) {
                Ok((n, from)) => {
                    self.vehicle = Some(from);
                    let _ = self.autopilot.write(&datagram[..n]);
                    self.send_replies();
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(_) => return,
            }
        }
    }

    /// Sends what the autopilot has to say to the vehicle (a vehicle that is
    /// down loses it).
    fn send_replies(&mut self) {
        let mut reply = [0u8; 512];
        loop {
            let k = self.autopilot.read(&mut reply).unwrap_or(0);
            if k == 0 {
                return;
            }
            if let Some(to) = self.vehicle {
                let _ = self.mav.send_to(&reply[..k], to);
            }
        }
    }

    /// Brakes the plant one step per period while no process flies it.
    fn hold(&mut self, now: u64, step_ms: u64, dynamics: &Dynamics) {
        if self.stream.is_some() || self.connections == 0 {
            return;
        }
        if !self.autopilot.motion().replies() {
            // A tracking autopilot holds on its own: told once, it flies there.
            if self.braked_at != u64::MAX {
                self.braked_at = u64::MAX;
                self.autopilot.hold();
            }
            return;
        }
        if self.braked.len() < self.connections as usize {
            self.braked.push(Vec::new());
        }
        while now.saturating_sub(self.braked_at) >= step_ms {
            self.braked_at += step_ms;
            let k = self.truth.get();
            let u = dynamics.braking_control(&k);
            self.truth.set(dynamics.step(&k, u));
            self.record(self.braked_at);
            let p = self.position();
            if let Some(episode) = self.braked.last_mut() {
                episode.push(p);
            }
        }
    }
}

impl WorldSetup {
    /// Serves the mission until `stop` is set (or, with `until_all_left`, until
    /// every vehicle has connected and every stream is closed): target at
    /// `target`, plants from the starts, the radio of `s` seeded from `seed`.
    pub fn serve(
        self,
        s: &Scenario,
        seed: u64,
        target: [f32; 2],
        stop: Arc<AtomicBool>,
        until_all_left: bool,
    ) -> Result<WorldReport, String> {
        let n = self.configs.len();
        let params = s.params();
        let sensor = params.sensor().map_err(|e| e.to_string())?;
        let dynamics = params.dynamics().map_err(|e| e.to_string())?;
        let digest = self
            .configs
            .first()
            .map_or(0, |c| params.team_digest(n, c.strategy(), seed));
        let truth: Vec<Cell<Kinematics>> = s
            .team
            .starts
            .iter()
            .map(|p| {
                Cell::new(Kinematics {
                    position: (*p).into(),
                    velocity: [0.0, 0.0].into(),
                })
            })
            .collect();
        let mav = world_autopilot();
        let mav = cosearch_firmware::process::config::AutopilotSpec::mav(&mav);
        let mut stations: Vec<Station<'_>> = self
            .listeners
            .into_iter()
            .zip(self.autopilots)
            .zip(&truth)
            .enumerate()
            .map(|(i, ((listener, socket), t))| Station {
                listener,
                stream: None,
                line: LineBuffer::new(),
                sensor: SimBearing::new(
                    sensor.clone(),
                    target,
                    t,
                    stream_seed(seed, stream::sensor(i as u8)),
                ),
                mav: socket,
                autopilot: SimAutopilot::with_motion(
                    t,
                    &mav,
                    if s.autopilot.is_perfect() {
                        AnyMotion::Perfect(Perfect)
                    } else {
                        AnyMotion::Tracking(Tracking::new(
                            s.autopilot.tracking(),
                            stream_seed(seed, stream::sensor(i as u8)) ^ AUTOPILOT_STREAM,
                        ))
                    },
                ),
                vehicle: None,
                truth: t,
                track: vec![(0, [t.get().position[0], t.get().position[1]])],
                braked: Vec::new(),
                connections: 0,
                braked_at: 0,
            })
            .collect();
        let mut relay = Relay::new(&s.radio, n, seed, digest);
        let socket = self.relay_socket;
        let start = Instant::now();
        let mut datagram = vec![0u8; 4096];
        while !stop.load(Ordering::Relaxed) {
            let now = u64::try_from(start.elapsed().as_millis()).unwrap_or(u64::MAX);
            // dt of simulated time per step period of the clock's.
            let sim_ms = (start.elapsed().as_secs_f64() * 1000.0 * f64::from(s.dt) * 1000.0
                / self.step_ms.max(1) as f64) as u64;
            let mut busy = false;
            for st in stations.iter_mut() {
                st.accept();
                st.serve(now, sim_ms);
                st.hold(now, self.step_ms, &dynamics);
            }
            loop {
                match socket.recv_from(&mut datagram) {
                    Ok((len, from)) => {
                        busy = true;
                        match self.radios.iter().position(|&a| a == from) {
                            Some(i) => relay.offer(i, &datagram[..len], now),
                            None => relay.offer(usize::MAX, &datagram[..len], now),
                        }
                    }
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                    // A vehicle that is down (ICMP unreachable): its loss.
                    Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => continue,
                    Err(e) => return Err(format!("relay: {e}")),
                }
            }
            for (to, frame) in relay.due(now) {
                busy = true;
                if let Some(addr) = self.radios.get(to) {
                    // A receiver that is down loses the frame, as on the air.
                    let _ = socket.send_to(&frame, addr);
                }
            }
            let all_left = stations
                .iter()
                .all(|st| st.connections > 0 && st.stream.is_none());
            if until_all_left && all_left {
                break;
            }
            if !busy {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        Ok(WorldReport {
            track: stations.iter().map(|s| s.track.clone()).collect(),
            braked: stations.iter().map(|s| s.braked.clone()).collect(),
            connections: stations.iter().map(|s| s.connections).collect(),
            answered: stations.iter().map(|s| s.sensor.answered()).collect(),
            relay: relay.stats(),
        })
    }
}
