//! What the runtime asks of an agent: the few step calls of core's [`Agent`],
//! in the order of the phases. Core's `Agent` implements it for every capacity;
//! a wrapper (logging, replay, a test double) can implement it too.
//!
//! Invariants: an implementation keeps the contract of the `Agent` method of the
//! same name.

use cosearch_core::agent::{Agent, AgentError, FuseReport};
use cosearch_core::msg::{Measurement, Message};
use cosearch_core::vehicle::{Dynamics, Kinematics};
use cosearch_core::Sensor;
use nalgebra::Vector2;

/// An agent of a team of up to `V` that a [`super::Vehicle`] can fly.
pub trait TeamAgent<const V: usize> {
    /// Own id ([`Agent::id`]).
    fn id(&self) -> usize;
    /// Current time step ([`Agent::step`]).
    fn step(&self) -> u32;
    /// Records the own measurement ([`Agent::sense`]).
    fn sense(&mut self, z: f32) -> Result<Measurement, AgentError>;
    /// Takes a peer's message ([`Agent::receive`]).
    fn receive(&mut self, msg: &Message<V>, tick: u64) -> Result<Option<Message<V>>, AgentError>;
    /// Fuses the queued measurements ([`Agent::fuse`]).
    fn fuse(&mut self) -> FuseReport;
    /// Starts planning this step ([`Agent::plan`]).
    fn plan(&mut self, tick: u64) -> Result<Option<Message<V>>, AgentError>;
    /// Advances the planner's clock ([`Agent::poll`]).
    fn poll(&mut self, tick: u64) -> Result<Option<Message<V>>, AgentError>;
    /// Whether this step's control is settled ([`Agent::is_planned`]).
    fn is_planned(&self) -> bool;
    /// The control to apply ([`Agent::control`]).
    fn control(&self) -> Option<Vector2<f32>>;
    /// Full braking ([`Agent::braking_control`]).
    fn braking_control(&self) -> Vector2<f32>;
    /// Applies `u` and moves to the next step ([`Agent::advance`]).
    fn advance(&mut self, u: Vector2<f32>) -> Kinematics;
    /// Jumps to the team's later step ([`Agent::rejoin`]).
    fn rejoin(&mut self, step: u32) -> Result<Kinematics, AgentError>;
    /// Teammates presumed failed, bit per id ([`Agent::presumed_lost`]).
    fn presumed_lost(&self) -> u32;
    /// Silent teammates not witnessed since a rejoin ([`Agent::blind_to`]).
    fn blind_to(&self) -> u32;
    /// The sightings answering a query about `about` ([`Agent::sightings`]).
    fn sightings(&self, about: u32) -> Option<Message<V>>;
    /// Whether the control is a confirmed agreed plan's ([`Agent::flies_agreed_plan`]).
    fn flies_agreed_plan(&self) -> bool;
    /// The query to broadcast this step, if any ([`Agent::query`]).
    fn query(&self) -> Option<Message<V>>;
    /// Overrides the own state with a navigation fix ([`Agent::set_kinematics`]).
    fn set_kinematics(&mut self, k: Kinematics) -> Result<(), AgentError>;
    /// Own state ([`Agent::kinematics`]).
    fn kinematics(&self) -> Kinematics;
    /// The vehicle dynamics ([`Agent::dynamics`]).
    fn dynamics(&self) -> Dynamics;
    /// Teammates that left the mission, bit per id ([`Agent::teammates_out`]).
    fn teammates_out(&self) -> u32;
}

impl<
        S: Sensor,
        const N: usize,
        const V: usize,
        const QMAX: usize,
        const TAPS: usize,
        const WORK: usize,
        const MEMO: usize,
    > TeamAgent<V> for Agent<S, N, V, QMAX, TAPS, WORK, MEMO>
{
    fn id(&self) -> usize {
        Agent::id(self)
    }
    fn step(&self) -> u32 {
        Agent::step(self)
    }
    fn sense(&mut self, z: f32) -> Result<Measurement, AgentError> {
        Agent::sense(self, z)
    }
    fn receive(&mut self, msg: &Message<V>, tick: u64) -> Result<Option<Message<V>>, AgentError> {
        Agent::receive(self, msg, tick)
    }
    fn fuse(&mut self) -> FuseReport {
        Agent::fuse(self)
    }
    fn plan(&mut self, tick: u64) -> Result<Option<Message<V>>, AgentError> {
        Agent::plan(self, tick)
    }
    fn poll(&mut self, tick: u64) -> Result<Option<Message<V>>, AgentError> {
        Agent::poll(self, tick)
    }
    fn is_planned(&self) -> bool {
        Agent::is_planned(self)
    }
    fn control(&self) -> Option<Vector2<f32>> {
        Agent::control(self)
    }
    fn braking_control(&self) -> Vector2<f32> {
        Agent::braking_control(self)
    }
    fn advance(&mut self, u: Vector2<f32>) -> Kinematics {
        Agent::advance(self, u)
    }
    fn rejoin(&mut self, step: u32) -> Result<Kinematics, AgentError> {
        Agent::rejoin(self, step)
    }
    fn presumed_lost(&self) -> u32 {
        Agent::presumed_lost(self)
    }
    fn blind_to(&self) -> u32 {
        Agent::blind_to(self)
    }
    fn sightings(&self, about: u32) -> Option<Message<V>> {
        Agent::sightings(self, about)
    }
    fn flies_agreed_plan(&self) -> bool {
        Agent::flies_agreed_plan(self)
    }
    fn query(&self) -> Option<Message<V>> {
        Agent::query(self)
    }
    fn set_kinematics(&mut self, k: Kinematics) -> Result<(), AgentError> {
        Agent::set_kinematics(self, k)
    }
    fn kinematics(&self) -> Kinematics {
        Agent::kinematics(self)
    }
    fn dynamics(&self) -> Dynamics {
        *Agent::dynamics(self)
    }
    fn teammates_out(&self) -> u32 {
        Agent::teammates_out(self)
    }
}
