//! The vehicle process's configuration file (TOML) and its team key file.
//!
//! ```toml
//! id = 1
//! key_file = "team.key"          # 64 hex digits; relative to this file's folder
//!
//! [mission]
//! team = 4
//! strategy = "pairwise"          # single | pairwise | joint
//! seed = 7                       # the mission id: the digest and every stream
//! steps = 10
//! starts = [[5.0, 5.0], [9.0, 5.0], [5.0, 9.0], [9.0, 9.0]]
//!
//! [params]                       # cosearch-config's Params, as in presets/paper.toml
//! dt = 1.0
//! # [params.field], [params.prior], [params.sensor], [params.dynamics], ...
//!
//! [radio]
//! bind = "127.0.0.1:0"
//! peers = ["127.0.0.1:40000"]    # every frame goes to each
//!
//! [devices]
//! sensor = "127.0.0.1:41001"     # bearing line protocol ($BRQ / $BRG), TCP
//!
//! [autopilot]                    # MAVLink 2 on UDP; every field but `address` optional
//! address = "127.0.0.1:14580"    # where the autopilot listens (PX4 SITL's offboard port)
//! bind = "0.0.0.0:0"             # the vehicle's own UDP address
//! system_id = 1                  # the autopilot's system, which the vehicle shares
//! component_id = 191             # MAV_COMP_ID_ONBOARD_COMPUTER
//! autopilot_component = 1        # MAV_COMP_ID_AUTOPILOT1
//! altitude_m = 10.0              # flight altitude; NED z = -altitude
//! origin_ned = [0.0, 0.0]        # the field's origin in local NED (north, east)
//!
//! [timing]                       # every field optional (defaults below)
//! time_scale = 1.0               # the step period is dt / time_scale
//! failsafe = "hold"              # hold | land
//!
//! [report]                       # every field optional
//! d_side = 2.0
//! entropy_cell = 1.0
//! snapshot_steps = [1, 3, 5, 10]
//! ```
//!
//! Invariants: [`VehicleConfig::load`] returns a configuration whose vehicle
//! can be built: the id inside the team, one start per vehicle, parameters that
//! [`Params::validate`] accepts, a finite positive time scale, and a key read
//! from its file; every refusal names the file and the key at fault.

use cosearch_config::Params;
use cosearch_core::agent::Strategy;
use cosearch_core::capacity::flight;
use cosearch_core::seal::TeamKey;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// Why a configuration or its key was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError(pub String);

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

/// One vehicle process's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleConfig {
    /// This vehicle's id in the team.
    pub id: usize,
    /// The team key's file (64 hex digits), relative to the configuration's
    /// folder unless absolute.
    pub key_file: PathBuf,
    /// The mission the team flies.
    pub mission: MissionSpec,
    /// What every vehicle of the team is built from.
    pub params: Params,
    /// The radio.
    pub radio: RadioSpec,
    /// The bearing sensor.
    pub devices: DevicesSpec,
    /// The autopilot.
    pub autopilot: AutopilotSpec,
    /// Timing of the runtime.
    #[serde(default)]
    pub timing: TimingSpec,
    /// What each step's report line carries.
    #[serde(default)]
    pub report: ReportSpec,
}

/// The mission: what every teammate must share for their frames to agree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSpec {
    /// Team size.
    pub team: usize,
    /// `single`, `pairwise` or `joint`.
    pub strategy: String,
    /// The mission id: seeds every stream and enters the team digest.
    pub seed: u64,
    /// Steps to fly.
    pub steps: u32,
    /// Every vehicle's start, by id.
    pub starts: Vec<[f32; 2]>,
}

/// The radio: UDP datagrams, one sealed frame each.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadioSpec {
    /// Address to bind.
    pub bind: SocketAddr,
    /// Every frame is sent to each of these (teammates or a relay).
    pub peers: Vec<SocketAddr>,
}

/// The devices, each a TCP stream.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DevicesSpec {
    /// The bearing sensor.
    pub sensor: SocketAddr,
}

/// The autopilot: MAVLink 2 in UDP datagrams ([`crate::autopilot::mav`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutopilotSpec {
    /// Where the autopilot listens.
    pub address: SocketAddr,
    /// The vehicle's own address.
    #[serde(default = "any_address")]
    pub bind: SocketAddr,
    /// The autopilot's system id, which the vehicle shares.
    #[serde(default = "one")]
    pub system_id: u8,
    /// The vehicle's component id.
    #[serde(default = "onboard_computer")]
    pub component_id: u8,
    /// The autopilot's component id.
    #[serde(default = "one")]
    pub autopilot_component: u8,
    /// Flight altitude, m.
    #[serde(default = "ten")]
    pub altitude_m: f32,
    /// The field's origin in the autopilot's local NED frame, m (north, east).
    #[serde(default)]
    pub origin_ned: [f32; 2],
}

fn any_address() -> SocketAddr {
    SocketAddr::from(([0, 0, 0, 0], 0))
}
fn one() -> u8 {
    1
}
fn onboard_computer() -> u8 {
    crate::autopilot::mav::ONBOARD_COMPUTER
}
fn ten() -> f32 {
    10.0
}

impl AutopilotSpec {
    /// The link's configuration.
    pub fn mav(&self) -> crate::MavConfig {
        crate::MavConfig {
            system_id: self.system_id,
            component_id: self.component_id,
            autopilot_component: self.autopilot_component,
            frame: crate::autopilot::FieldFrame {
                origin_ned: self.origin_ned,
                altitude_m: self.altitude_m,
            },
            ..crate::MavConfig::new(self.altitude_m)
        }
    }
}

/// Timing of the runtime ([`crate::RuntimeConfig`]), in real milliseconds but
/// for the step period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingSpec {
    /// The step period is `dt / time_scale` (a simulated world may run faster
    /// than real time); the waits below are not scaled.
    pub time_scale: f32,
    /// Planner tick, ms.
    pub tick_ms: u64,
    /// Wait for one bearing reply, ms.
    pub sensor_timeout_ms: u64,
    /// Bearing requests per step.
    pub sensor_attempts: u8,
    /// Wait for the teammates' measurements, ms.
    pub collect_timeout_ms: u64,
    /// Planning budget, ms.
    pub plan_timeout_ms: u64,
    /// Listening before the first step, ms.
    pub join_ms: u64,
    /// After the last step, keep answering teammates this long, ms.
    pub linger_ms: u64,
    /// Setpoint stream period, ms.
    pub stream_ms: u64,
    /// Wait for the step's navigation fix, ms.
    pub nav_wait_ms: u64,
    /// No fix for this long: failsafe, ms.
    pub nav_timeout_ms: u64,
    /// No autopilot heartbeat for this long: failsafe, ms.
    pub heartbeat_timeout_ms: u64,
    /// `hold` or `land`.
    pub failsafe: String,
    /// Geofence margin around the field, m.
    pub fence_margin_m: f32,
}

impl Default for TimingSpec {
    /// The paper's runtime defaults ([`crate::RuntimeConfig::paper`]), in real
    /// time, lingering one second.
    fn default() -> Self {
        let p = crate::RuntimeConfig::paper(1);
        Self {
            time_scale: 1.0,
            tick_ms: p.tick_ms,
            sensor_timeout_ms: p.sensor_timeout_ms,
            sensor_attempts: p.sensor_attempts,
            collect_timeout_ms: p.collect_timeout_ms,
            plan_timeout_ms: p.plan_timeout_ms,
            join_ms: p.join_ms,
            linger_ms: 1000,
            stream_ms: p.stream_ms,
            nav_wait_ms: p.nav_wait_ms,
            nav_timeout_ms: p.nav_timeout_ms,
            heartbeat_timeout_ms: p.heartbeat_timeout_ms,
            failsafe: "hold".into(),
            fence_margin_m: p.fence_margin_m,
        }
    }
}

/// What each step's report line carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReportSpec {
    /// Side of the square D around the estimate, metres.
    pub d_side: f32,
    /// Entropy histogram cell side, metres.
    pub entropy_cell: f32,
    /// Steps (from 1) whose particle set is reported.
    pub snapshot_steps: Vec<u32>,
}

impl Default for ReportSpec {
    fn default() -> Self {
        Self {
            d_side: 2.0,
            entropy_cell: 1.0,
            snapshot_steps: vec![1, 3, 5, 10],
        }
    }
}

/// A strategy by its name.
pub fn strategy(name: &str) -> Option<Strategy> {
    match name {
        "single" => Some(Strategy::Single),
        "pairwise" => Some(Strategy::Pairwise),
        "joint" => Some(Strategy::Joint),
        _ => None,
    }
}

/// Reads the team key from `path`: 64 hex digits, whitespace around them
/// ignored. The message says what is wrong without showing the key.
pub fn read_key(path: &Path) -> Result<TeamKey, ConfigError> {
    let text = std::fs::read(path)
        .map_err(|e| ConfigError(format!("team key {}: {e}", path.display())))?;
    TeamKey::from_hex(&text).map_err(|e| ConfigError(format!("team key {}: {e}", path.display())))
}

impl VehicleConfig {
    /// Reads and checks the configuration at `path`, and its key.
    pub fn load(path: &Path) -> Result<(Self, TeamKey), ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("{}: {e}", path.display())))?;
        let config: Self =
            toml::from_str(&text).map_err(|e| ConfigError(format!("{}: {e}", path.display())))?;
        config
            .check()
            .map_err(|e| ConfigError(format!("{}: {e}", path.display())))?;
        let key_path = path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&config.key_file);
        let key = read_key(&key_path)?;
        Ok((config, key))
    }

    /// The strategy named in the mission (checked by [`Self::load`]).
    pub fn strategy(&self) -> Strategy {
        strategy(&self.mission.strategy).unwrap_or(Strategy::Pairwise)
    }

    /// The runtime's timing: the step period is `dt / time_scale` in ms.
    pub fn runtime(&self) -> crate::RuntimeConfig {
        let t = &self.timing;
        let period = f64::from(self.params.dt) * 1000.0 / f64::from(t.time_scale);
        crate::RuntimeConfig {
            team: self.mission.team,
            tick_ms: t.tick_ms,
            // Checked finite and positive; the cast saturates.
            step_period_ms: period.round() as u64,
            sensor_timeout_ms: t.sensor_timeout_ms,
            sensor_attempts: t.sensor_attempts,
            collect_timeout_ms: t.collect_timeout_ms,
            plan_timeout_ms: t.plan_timeout_ms,
            join_ms: t.join_ms,
            stream_ms: t.stream_ms,
            nav_wait_ms: t.nav_wait_ms,
            nav_timeout_ms: t.nav_timeout_ms,
            heartbeat_timeout_ms: t.heartbeat_timeout_ms,
            failsafe: if t.failsafe == "land" {
                crate::runtime::FailsafeAction::Land
            } else {
                crate::runtime::FailsafeAction::Hold
            },
            fence_margin_m: t.fence_margin_m,
        }
    }

    /// Every check but the key's.
    fn check(&self) -> Result<(), String> {
        let m = &self.mission;
        if !(1..=flight::TEAM).contains(&m.team) {
            return Err(format!(
                "mission.team: must be in 1..={} (the flight capacity), got {}",
                flight::TEAM,
                m.team
            ));
        }
        if self.id >= m.team {
            return Err(format!("id: must be below mission.team, got {}", self.id));
        }
        if m.starts.len() != m.team {
            return Err(format!(
                "mission.starts: one per vehicle: {} for a team of {}",
                m.starts.len(),
                m.team
            ));
        }
        if m.starts.iter().flatten().any(|v| !v.is_finite()) {
            return Err("mission.starts: must be finite".into());
        }
        if strategy(&m.strategy).is_none() {
            return Err(format!(
                "mission.strategy: single, pairwise or joint, got {:?}",
                m.strategy
            ));
        }
        self.params.validate().map_err(|e| format!("params.{e}"))?;
        let t = &self.timing;
        if !(t.time_scale.is_finite() && t.time_scale > 0.0) {
            return Err(format!(
                "timing.time_scale: must be finite and positive, got {}",
                t.time_scale
            ));
        }
        if t.tick_ms == 0 || t.sensor_attempts == 0 || t.stream_ms == 0 {
            return Err(
                "timing.tick_ms, timing.sensor_attempts and timing.stream_ms: must be at least 1"
                    .into(),
            );
        }
        if t.failsafe != "hold" && t.failsafe != "land" {
            return Err(format!(
                "timing.failsafe: hold or land, got {:?}",
                t.failsafe
            ));
        }
        if !(t.fence_margin_m.is_finite() && t.fence_margin_m >= 0.0) {
            return Err("timing.fence_margin_m: must be finite and at least 0".into());
        }
        if t.nav_timeout_ms == 0 || t.heartbeat_timeout_ms == 0 {
            return Err(
                "timing.nav_timeout_ms and timing.heartbeat_timeout_ms: must be at least 1".into(),
            );
        }
        let a = &self.autopilot;
        if !(a.altitude_m.is_finite() && a.altitude_m > 0.0) {
            return Err(format!(
                "autopilot.altitude_m: must be finite and above 0 (NED z = -altitude), got {}",
                a.altitude_m
            ));
        }
        if a.origin_ned.iter().any(|v| !v.is_finite()) {
            return Err("autopilot.origin_ned: must be finite".into());
        }
        let r = &self.report;
        if !(r.d_side.is_finite() && r.d_side > 0.0) {
            return Err("report.d_side: must be finite and positive".into());
        }
        if !(r.entropy_cell.is_finite() && r.entropy_cell > 0.0) {
            return Err("report.entropy_cell: must be finite and positive".into());
        }
        if self.radio.peers.is_empty() && m.team > 1 {
            return Err("radio.peers: a team needs at least one".into());
        }
        Ok(())
    }
}
