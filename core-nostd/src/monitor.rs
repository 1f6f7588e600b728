//! The consistency monitor: whether the readings a vehicle fuses still agree
//! with what its filter predicts for them, and what to do when they do not.
//!
//! A particle filter cannot see its own model fail. A prior that excludes the
//! truth, a sensor frozen on one reading or one with a bias all end in a
//! posterior that is narrow, confident and wrong. What gives it away is the
//! evidence of each update (Eq. 12's denominator): a reading the filter could
//! not have predicted. The monitor holds each reading to the filter's
//! prediction of it before the reading is fused, the way an EKF's innovation
//! gate holds an innovation to its predicted covariance.
//!
//! Per sender it keeps:
//! - **Repeats.** A reading bit-identical to the sender's previous one is
//!   *stuck*: sensor noise never repeats to the bit, and where the vehicle
//!   moved neither does the geometry. It is not fused (fusing it would count
//!   one reading twice, or a frozen one as new); the sender is reported stuck
//!   until a reading differs. The check assumes readings carry their noise at
//!   a resolution finer than it (the bearing line protocol's decimals must
//!   resolve far below sigma); a coarsely quantized sensor would lose the
//!   readings that happen to repeat.
//! - **Surprise.** `s = min(-ln u, SURPRISE_CAP)`, with `u` the reading's
//!   predictive tail mass (`Mi::surprise`), uniform on (0, 1] while the model
//!   holds, so `s` is then exponential with mean 1. A one-sided CUSUM,
//!   `C <- min(max(0, C + s - KAPPA), CUSUM_CAP)`, drifts down by about
//!   `KAPPA - 1` a reading while the model holds and climbs under readings the
//!   filter finds too unlikely.
//! - **Side.** `g`, the reading's predictive rank `r` (uniform while the model
//!   holds) as a score of mean 0 and variance 1, `sqrt(3) / pi ln(r / (1 -
//!   r))` clamped to +-3. Two CUSUMs, `U <- max(0, U + g - SIDE_KAPPA)` and
//!   `L <- max(0, L - g - SIDE_KAPPA)` (each capped at `SIDE_CAP`), climb
//!   under readings consistently to one side of the prediction, as a bias
//!   makes them, long before each is unlikely enough for the surprise.
//!
//! A sender is *alarmed* while `C > ALARM` (one reading with a tail mass
//! below about 2e-6 is enough), `U > SIDE_ALARM` or `L > SIDE_ALARM`. One
//! fusion (a step's readings) is judged at once, every reading against the
//! filter as it was before any of them (a one-step-ahead prediction). The
//! senders it distrusts are the alarmed and the suspect not yet released
//! (every sum fallen back: `C <= RELEASE`, `U, L <= SIDE_RELEASE`):
//! - If more than half the senders tested are distrusted, the filter is what
//!   is wrong: they cannot all be faulty at once, and trusting the few left
//!   would let the filter fit their readings alone. It is *widened*: a share
//!   [`WIDEN_SHARE`] of its particles drawn again uniformly over the field
//!   (`ParticleFilter::widen`); every sum restarts at 0, no sender is
//!   suspect, and the estimate is reported inconsistent for [`QUIET_STEPS`]
//!   steps. The readings are then fused into the widened filter. A lone
//!   vehicle is its own majority.
//! - Otherwise the distrusted senders are *suspect*: their readings are
//!   tested but not fused.
//!
//! Invariants: the monitor only reads the readings and the filter; it changes
//! the filter only by widening, which keeps the filter's invariants. The
//! estimate is reported consistent unless a widening happened within the
//! last [`QUIET_STEPS`] steps. A sender id beyond `V` is never judged.

use crate::info::Surprise;
use crate::mask::bit;
use crate::math;

/// The surprise CUSUM's allowance: what a reading may carry for free (nats).
pub const KAPPA: f32 = 3.0;
/// A sender whose surprise sum exceeds this is alarmed.
pub const ALARM: f32 = 10.0;
/// A suspect sender's surprise sum must fall to this to be trusted again.
pub const RELEASE: f32 = 6.0;
/// The surprise sum's ceiling.
pub const CUSUM_CAP: f32 = 24.0;
/// The largest surprise one reading counts for (a tail mass of about 1e-13).
pub const SURPRISE_CAP: f32 = 30.0;
/// The side CUSUMs' allowance (standard deviations of the score).
pub const SIDE_KAPPA: f32 = 0.5;
/// A sender whose side sum exceeds this is alarmed.
pub const SIDE_ALARM: f32 = 9.0;
/// A suspect sender's side sums must fall to this to be trusted again.
pub const SIDE_RELEASE: f32 = 4.0;
/// The side sums' ceiling.
pub const SIDE_CAP: f32 = 12.0;
/// The share of particles a widening draws again.
pub const WIDEN_SHARE: f32 = 0.5;
/// Steps after a widening during which the estimate is reported inconsistent.
pub const QUIET_STEPS: u32 = 3;

/// What the monitor says about a vehicle's estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Health {
    /// Whether the estimate can be trusted: no widening within the last
    /// [`QUIET_STEPS`] fusions' steps.
    pub consistent: bool,
    /// Senders whose latest reading repeated the one before (bit per id).
    pub stuck: u32,
    /// Senders whose readings are set aside (bit per id).
    pub suspect: u32,
    /// Widenings since the agent was configured.
    pub widenings: u16,
}

/// One sender's record.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sender {
    /// The last reading's bits (`None`: none yet).
    last: Option<u32>,
    /// The surprise sum C.
    surprise: f32,
    /// The side sums U and L.
    above: f32,
    below: f32,
}

impl Sender {
    const NEW: Self = Self {
        last: None,
        surprise: 0.0,
        above: 0.0,
        below: 0.0,
    };

    fn alarmed(&self) -> bool {
        self.surprise > ALARM || self.above > SIDE_ALARM || self.below > SIDE_ALARM
    }

    fn released(&self) -> bool {
        self.surprise <= RELEASE && self.above <= SIDE_RELEASE && self.below <= SIDE_RELEASE
    }

    fn restart(&mut self) {
        (self.surprise, self.above, self.below) = (0.0, 0.0, 0.0);
    }
}

/// How one fusion's readings are to be handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Judgement {
    /// Widen the filter before fusing.
    pub widen: bool,
    /// Senders whose readings are not fused (bit per id).
    pub set_aside: u32,
}

/// The monitor of a team of up to V senders (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Monitor<const V: usize> {
    senders: [Sender; V],
    stuck: u32,
    suspect: u32,
    /// The step of the last fusion judged, and of the last widening.
    judged_at: u32,
    widened_at: Option<u32>,
    widenings: u16,
}

impl<const V: usize> Default for Monitor<V> {
    fn default() -> Self {
        Self::new()
    }
}

/// `sqrt(3) / pi`: the logistic distribution's standard deviation is `pi /
/// sqrt(3)`.
const LOGIT_TO_UNIT: f32 = 0.551_328_9;

/// The rank `r` as a score of mean 0 and variance 1 under the uniform
/// (clamped to +-3, so one reading counts for at most 3).
fn side_score(rank: f32) -> f32 {
    if rank.is_nan() {
        return 0.0;
    }
    let r = math::clamp(rank, 1e-6, 1.0 - 1e-6);
    math::clamp(LOGIT_TO_UNIT * math::ln(r / (1.0 - r)), -3.0, 3.0)
}

impl<const V: usize> Monitor<V> {
    /// Senders are bits of a u32.
    const CAPACITY_OK: () = assert!(V <= 32);

    /// A monitor that has seen nothing.
    pub const fn new() -> Self {
        let () = Self::CAPACITY_OK;
        Self {
            senders: [Sender::NEW; V],
            stuck: 0,
            suspect: 0,
            judged_at: 0,
            widened_at: None,
            widenings: 0,
        }
    }

    /// The verdict after the last fusion: the estimate is inconsistent from a
    /// widening's step through the [`QUIET_STEPS`] - 1 steps after it, however
    /// long after its fusion it is read.
    pub fn health(&self) -> Health {
        let quiet = self
            .widened_at
            .is_none_or(|at| self.judged_at.wrapping_sub(at) >= QUIET_STEPS);
        Health {
            consistent: quiet,
            stuck: self.stuck,
            suspect: self.suspect,
            widenings: self.widenings,
        }
    }

    /// Records `sender`'s finite reading `z`; true when it is stuck (see the
    /// module docs). A sender beyond `V` is never stuck.
    pub fn repeats(&mut self, sender: usize, z: f32) -> bool {
        let Some(s) = self.senders.get_mut(sender) else {
            return false;
        };
        let bits = z.to_bits();
        let stuck = s.last == Some(bits);
        s.last = Some(bits);
        if stuck {
            self.stuck |= bit(sender);
        } else {
            self.stuck &= !bit(sender);
        }
        stuck
    }

    /// Judges one fusion of a team of `team` vehicles from each tested
    /// reading's `(sender, surprise)`, in order, at agent step `step` (see the
    /// module docs), and counts a widening.
    pub fn judge(
        &mut self,
        tested: impl Iterator<Item = (usize, Surprise)>,
        team: usize,
        step: u32,
    ) -> Judgement {
        self.judged_at = step;
        let mut seen = 0u32;
        for (sender, x) in tested {
            let Some(s) = self.senders.get_mut(sender) else {
                continue;
            };
            // -ln of a NaN or a value <= 0 is the cap: no density there.
            let surprise = if x.tail > 0.0 {
                (-math::ln(x.tail)).min(SURPRISE_CAP)
            } else {
                SURPRISE_CAP
            };
            let g = side_score(x.rank);
            s.surprise = math::clamp(s.surprise + surprise - KAPPA, 0.0, CUSUM_CAP);
            s.above = math::clamp(s.above + g - SIDE_KAPPA, 0.0, SIDE_CAP);
            s.below = math::clamp(s.below - g - SIDE_KAPPA, 0.0, SIDE_CAP);
            seen |= bit(sender);
        }
        let mut alarmed = 0u32;
        let mut released = 0u32;
        for (j, s) in self.senders.iter().enumerate() {
            if s.alarmed() {
                alarmed |= bit(j);
            } else if s.released() {
                released |= bit(j);
            }
        }
        // Whom the filter can no longer trust: the alarmed, and the suspect
        // not yet released. More than half of those tested, and it is the
        // filter (trusting a minority would let it fit their readings alone).
        // One reading is a majority only in a team of one: in a larger team
        // a fusion that tested one sender (the others' frames lost) cannot
        // tell a faulty sender from a wrong filter.
        let distrusted = (self.suspect | alarmed) & !released;
        let tested_now = seen.count_ones();
        let majority =
            (tested_now >= 2 || team == 1) && 2 * (distrusted & seen).count_ones() > tested_now;
        if majority {
            // The senders tested start afresh; one not heard this fusion keeps
            // its record and its suspicion.
            for (j, s) in self.senders.iter_mut().enumerate() {
                if seen & bit(j) != 0 {
                    s.restart();
                }
            }
            self.suspect = distrusted & !seen;
            self.widened_at = Some(step);
            self.widenings = self.widenings.saturating_add(1);
        } else {
            self.suspect = distrusted;
        }
        Judgement {
            widen: majority,
            set_aside: self.suspect,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_tail(tail: f32) -> Surprise {
        Surprise { tail, rank: 0.5 }
    }

    #[test]
    fn a_repeated_reading_is_stuck_and_a_new_one_clears_it() {
        let mut m = Monitor::<4>::new();
        assert!(!m.repeats(1, 0.5));
        assert!(!m.repeats(2, 0.5), "another sender's reading is its own");
        assert!(m.repeats(1, 0.5));
        assert!(m.repeats(1, 0.5));
        assert_eq!(m.health().stuck, 0b10);
        assert!(!m.repeats(1, 0.51));
        assert_eq!(m.health().stuck, 0);
        assert!(
            !m.repeats(9, 0.5) && !m.repeats(9, 0.5),
            "beyond V: never judged"
        );
    }

    #[test]
    fn readings_as_likely_as_predicted_never_alarm() {
        // Tail and rank uniform, independent: 10 000 fusions of four senders
        // widen at most a few times (each sender's false-alarm run length is
        // of the order of 1e4 readings: the surprise's about e^(0.94 12), the
        // side's, a CUSUM with k = 0.5 and h = 9 on the clamped logistic
        // score, longer).
        let mut m = Monitor::<4>::new();
        let mut rng = crate::Rng::new(7);
        let mut widened = 0;
        for step in 0..10_000 {
            let us: [Surprise; 4] = core::array::from_fn(|_| Surprise {
                tail: 1.0 - rng.uniform(),
                rank: rng.uniform(),
            });
            widened += u32::from(m.judge(us.into_iter().enumerate(), 4, step).widen);
        }
        assert!(widened <= 4, "widened {widened} times");
    }

    #[test]
    fn one_surprised_sender_is_set_aside_and_a_majority_widens() {
        let mut m = Monitor::<4>::new();
        let mut readings = [
            with_tail(1e-7),
            with_tail(0.5),
            with_tail(0.5),
            with_tail(0.5),
        ];
        let mut step = 0;
        // Sender 0 sees tail masses of 1e-7 (16 nats): alarmed on the first.
        let j = m.judge(readings.iter().copied().enumerate(), 4, step);
        assert_eq!(
            j,
            Judgement {
                widen: false,
                set_aside: 0b1
            }
        );
        let h = m.health();
        assert!(h.suspect == 0b1 && h.consistent && h.widenings == 0);
        // It stays suspect until its sum falls to RELEASE.
        readings[0] = with_tail(0.5);
        let mut released = None;
        for _ in 0..20 {
            step += 1;
            let j = m.judge(readings.iter().copied().enumerate(), 4, step);
            assert!(!j.widen);
            if j.set_aside == 0 {
                released = Some(step);
                break;
            }
        }
        assert!(released.is_some());
        assert!(m.health().consistent);
        // Three of four surprised at once: the filter is wrong.
        step += 1;
        let three = [
            with_tail(1e-7),
            with_tail(1e-7),
            with_tail(1e-7),
            with_tail(0.5),
        ];
        let j = m.judge(three.into_iter().enumerate(), 4, step);
        assert_eq!(
            j,
            Judgement {
                widen: true,
                set_aside: 0
            }
        );
        let h = m.health();
        assert!(!h.consistent && h.widenings == 1 && h.suspect == 0);
        for k in 1..=QUIET_STEPS {
            let quiet = [with_tail(0.5); 4];
            m.judge(quiet.into_iter().enumerate(), 4, step + k);
            assert_eq!(m.health().consistent, k == QUIET_STEPS, "{k}");
        }
    }

    #[test]
    fn readings_always_to_one_side_alarm_long_before_they_are_unlikely() {
        // Ranks of 0.9: each reading alone is unremarkable (tail 0.2), but a
        // bias puts them all on one side. Score 1.21 a reading, 0.71 over the
        // allowance: alarmed on the thirteenth.
        let mut m = Monitor::<4>::new();
        let biased = Surprise {
            tail: 0.2,
            rank: 0.9,
        };
        let fair = Surprise {
            tail: 0.5,
            rank: 0.5,
        };
        let mut first = None;
        for step in 0..20 {
            let j = m.judge([biased, fair, fair, fair].into_iter().enumerate(), 4, step);
            if j.set_aside == 0b1 {
                first.get_or_insert(step);
            }
        }
        assert_eq!(first, Some(12));
        // Two suspect of four is not yet a majority; a third distrusted is.
        let mut m = Monitor::<4>::new();
        let bad = with_tail(1e-7);
        let fair = with_tail(0.5);
        assert!(
            !m.judge([bad, bad, fair, fair].into_iter().enumerate(), 4, 0)
                .widen
        );
        assert_eq!(m.health().suspect, 0b11);
        let j = m.judge([fair, fair, bad, fair].into_iter().enumerate(), 4, 1);
        assert!(j.widen && j.set_aside == 0, "{j:?}");
        assert_eq!(side_score(0.5), 0.0);
        assert!(
            (side_score(0.9) - 1.2114).abs() < 1e-3,
            "{}",
            side_score(0.9)
        );
        assert_eq!(side_score(f32::NAN), 0.0);
        assert_eq!(side_score(1.0), 3.0);
    }

    #[test]
    fn a_lone_vehicle_is_its_own_majority_and_nan_counts_as_no_density() {
        let mut m = Monitor::<1>::new();
        let nan = Surprise {
            tail: f32::NAN,
            rank: f32::NAN,
        };
        assert!(m.judge([(0, nan)].into_iter(), 1, 4).widen);
        assert!(!m.health().consistent);
        // In a team of four, one sender tested alone (the others' frames
        // lost) is set aside, never taken for the majority.
        let mut m = Monitor::<4>::new();
        let j = m.judge([(2, nan)].into_iter(), 4, 0);
        assert_eq!(
            j,
            Judgement {
                widen: false,
                set_aside: 0b100
            }
        );
        // A widening the others make keeps the suspicion of one not heard.
        let bad = Surprise {
            tail: 1e-7,
            rank: 0.5,
        };
        let j = m.judge([(0, bad), (1, bad), (3, bad)].into_iter(), 4, 1);
        assert_eq!(
            j,
            Judgement {
                widen: true,
                set_aside: 0b100
            }
        );
    }
}
