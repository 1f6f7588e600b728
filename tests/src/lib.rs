//! f64 reference implementations that the f32 core is held to, and shared helpers
//! for the cross-crate property and accuracy tests in `tests/tests/`.

pub mod filter_ref;
pub mod grid_ref;

/// MI scratch work no call on up to `particles` particles and grids of up to
/// `qmax` bins can outgrow, whatever the noise width: the fast pairwise sweep's at
/// most Q pending rows plus 8 rows of Q floats (`Mi::pair_work_floats`), or the
/// joint MI of three's predictions and one deposit (`Mi::joint_work_floats`).
pub const fn full_work(particles: usize, qmax: usize) -> usize {
    let pair = (qmax + 8) * qmax;
    let joint = 3 * particles + 3 * qmax;
    if pair > joint {
        pair
    } else {
        joint
    }
}
pub mod mi_ref;
pub mod range_ref;

use cosearch_core::msg::Message;
use cosearch_core::planner::Proposal;

/// Every field of a message as bits (floats by their bit pattern, so NaN compares
/// equal to itself; independent of the team capacity V), for exact comparison.
pub fn message_bits<const V: usize>(m: &Message<V>) -> Vec<u32> {
    match m {
        Message::Measurement(m) => vec![
            0,
            u32::from(m.vehicle),
            m.step,
            m.position[0].to_bits(),
            m.position[1].to_bits(),
            m.velocity[0].to_bits(),
            m.velocity[1].to_bits(),
            m.z.to_bits(),
        ],
        Message::Heartbeat(h) => vec![1, u32::from(h.vehicle), h.step],
        Message::Proposal(w) => {
            let p = Proposal::from_wire(w).expect("a decoded proposal is well formed");
            let mut v = vec![2];
            v.extend(proposal_bits(&p, usize::from(p.n)));
            v
        }
        Message::Query(q) => vec![3, u32::from(q.vehicle), q.step, q.about],
        Message::Sightings(s) => {
            let mut v = vec![4, u32::from(s.vehicle), s.step];
            for x in &s.seen {
                v.extend([u32::from(x.about), x.heard]);
                v.extend(x.state.map(f32::to_bits));
                v.extend([
                    u32::from(x.flown_until.is_some()),
                    x.flown_until.unwrap_or(0),
                    u32::from(x.out),
                ]);
            }
            v
        }
        Message::Out(o) => {
            let mut v = vec![5, u32::from(o.vehicle), o.step];
            v.extend(o.state.map(f32::to_bits));
            v.push(u32::from(o.landing));
            v
        }
    }
}

/// Every field of a proposal as bits, the per-vehicle arrays' first `entries`
/// entries (the team's `n` to compare what the wire carries, V for a whole state).
pub fn proposal_bits<const V: usize>(p: &Proposal<V>, entries: usize) -> Vec<u32> {
    let (x, v) = (p.state.position, p.state.velocity);
    let mut bits = vec![
        u32::from(p.from),
        p.step,
        u32::from(p.round),
        p.beta.to_bits(),
        u32::from(p.done),
        u32::from(p.n),
        x[0].to_bits(),
        x[1].to_bits(),
        v[0].to_bits(),
        v[1].to_bits(),
        p.stale,
        p.lost,
    ];
    for (c, r) in p.controls.iter().zip(&p.reference).take(entries) {
        bits.extend([c[0], c[1], r[0], r[1]].map(f32::to_bits));
    }
    bits
}
