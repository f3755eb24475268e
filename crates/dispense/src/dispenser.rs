//! Dispenser logic: minimum spacing between drops along the track, inventory countdown, and
//! what to do when a dispenser is empty. One [`Dispenser`] per side with per-side fusion,
//! one for the boat with unified fusion.

use rgs_log::Gps;

/// Mean Earth radius (m), for great-circle distances.
const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// Great-circle distance between two fixes (haversine), in metres.
pub fn distance_m(a: Gps, b: Gps) -> f64 {
    let (la1, la2) = (a.lat.to_radians(), b.lat.to_radians());
    let dla = la2 - la1;
    let dlo = (b.lon - a.lon).to_radians();
    let h = (dla / 2.0).sin().powi(2) + la1.cos() * la2.cos() * (dlo / 2.0).sin().powi(2);
    2.0 * EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
}

/// Where the vessel is when a frame set is decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// GPS fix, when the frames carry one.
    pub gps: Option<Gps>,
    /// Survey time in ms (frame timestamps, or elapsed time when frames have none).
    pub time_ms: i64,
}

/// What the dispenser did with a decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// A device was dropped.
    Deployed,
    /// The policy said not to deploy.
    NoDeploy,
    /// Deploy was asked but the last drop is closer than the minimum spacing.
    TooClose,
    /// Deploy was asked but the dispenser is empty.
    Empty,
}

impl Outcome {
    /// The name written in the decision log.
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Deployed => "deployed",
            Outcome::NoDeploy => "no-deploy",
            Outcome::TooClose => "too-close",
            Outcome::Empty => "empty",
        }
    }
}

/// One dispenser's state.
#[derive(Debug, Clone)]
pub struct Dispenser {
    name: String,
    min_spacing_m: f64,
    speed_mps: f64,
    inventory: u32,
    last_drop: Option<TrackPoint>,
    /// The latest drops, oldest first (at most [`RECENT_DROPS`]): a timed drop given back
    /// ([`Dispenser::give_back`]) leaves the one before it as the last.
    recent: std::collections::VecDeque<TrackPoint>,
}

/// How many of the latest drops a dispenser remembers for [`Dispenser::give_back`].
pub const RECENT_DROPS: usize = 64;

impl Dispenser {
    /// A loaded dispenser.
    pub fn new(
        name: impl Into<String>,
        min_spacing_m: f64,
        speed_mps: f64,
        inventory: u32,
    ) -> Self {
        Dispenser {
            name: name.into(),
            min_spacing_m,
            speed_mps,
            inventory,
            last_drop: None,
            recent: std::collections::VecDeque::new(),
        }
    }

    /// Its name (`port`, `starboard`, `boat`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Devices left.
    pub fn inventory(&self) -> u32 {
        self.inventory
    }

    /// True when no device is left.
    pub fn is_empty(&self) -> bool {
        self.inventory == 0
    }

    /// Distance along the track from the last drop: GPS distance when both points have a
    /// fix, else elapsed time x speed.
    pub fn distance_from_last_drop(&self, at: TrackPoint) -> Option<f64> {
        let last = self.last_drop?;
        Some(match (last.gps, at.gps) {
            (Some(a), Some(b)) => distance_m(a, b),
            _ => (at.time_ms - last.time_ms).max(0) as f64 / 1000.0 * self.speed_mps,
        })
    }

    /// Decides whether a deploy decision becomes a drop, and counts it. The caller sends
    /// the trigger for [`Outcome::Deployed`] and calls [`Dispenser::undo_drop`] if sending
    /// failed, so that inventory and spacing only count devices that really left.
    pub fn consider(&mut self, deploy: bool, at: TrackPoint) -> Outcome {
        if !deploy {
            return Outcome::NoDeploy;
        }
        if self.inventory == 0 {
            return Outcome::Empty;
        }
        if let Some(d) = self.distance_from_last_drop(at)
            && d < self.min_spacing_m
        {
            return Outcome::TooClose;
        }
        self.inventory -= 1;
        self.last_drop = Some(at);
        if self.recent.len() == RECENT_DROPS {
            self.recent.pop_front();
        }
        self.recent.push_back(at);
        Outcome::Deployed
    }

    /// Gives back a drop counted at `at` whose device never left (a timed drop's trigger
    /// was cancelled or refused): the device is counted again and spacing is measured from
    /// the drop before it.
    pub fn give_back(&mut self, at: TrackPoint) {
        if let Some(i) = self.recent.iter().rposition(|p| *p == at) {
            self.recent.remove(i);
            self.inventory += 1;
            if self.last_drop == Some(at) {
                self.last_drop = self.recent.back().copied();
            }
        }
    }

    /// Takes back the last drop (its trigger could not be sent).
    pub fn undo_drop(&mut self, previous_last: Option<TrackPoint>) {
        self.inventory += 1;
        self.recent.pop_back();
        self.last_drop = previous_last;
    }

    /// The last drop's position (to restore with [`Dispenser::undo_drop`]).
    pub fn last_drop(&self) -> Option<TrackPoint> {
        self.last_drop
    }

    /// Restores the state after a resume: devices already dropped and where the last was.
    pub fn restore(&mut self, dropped: u32, last_drop: Option<TrackPoint>) {
        self.inventory = self.inventory.saturating_sub(dropped);
        self.last_drop = last_drop;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t: i64) -> TrackPoint {
        TrackPoint {
            gps: None,
            time_ms: t,
        }
    }

    #[test]
    fn spacing_by_time_and_speed() {
        let mut d = Dispenser::new("boat", 2.0, 1.0, 10);
        assert_eq!(d.consider(true, at(0)), Outcome::Deployed);
        assert_eq!(d.consider(true, at(1999)), Outcome::TooClose);
        assert_eq!(d.consider(true, at(2000)), Outcome::Deployed);
        assert_eq!(d.consider(false, at(9000)), Outcome::NoDeploy);
        assert_eq!(d.inventory(), 8);
    }

    #[test]
    fn spacing_by_gps_wins_over_time() {
        let mut d = Dispenser::new("port", 5.0, 1.0, 10);
        let p = |lat: f64, t: i64| TrackPoint {
            gps: Some(Gps { lat, lon: -149.8 }),
            time_ms: t,
        };
        assert_eq!(d.consider(true, p(-17.48, 0)), Outcome::Deployed);
        // 60 s later but only ~3.3 m further: the boat drifted, GPS says too close.
        assert_eq!(d.consider(true, p(-17.48003, 60_000)), Outcome::TooClose);
        assert_eq!(d.consider(true, p(-17.48006, 61_000)), Outcome::Deployed);
    }

    #[test]
    fn inventory_runs_out() {
        let mut d = Dispenser::new("boat", 0.0, 1.0, 2);
        assert_eq!(d.consider(true, at(0)), Outcome::Deployed);
        assert_eq!(d.consider(true, at(1)), Outcome::Deployed);
        assert_eq!(d.consider(true, at(2)), Outcome::Empty);
        assert!(d.is_empty());
    }

    #[test]
    fn a_drop_given_back_counts_again_and_spacing_goes_back_to_the_one_before() {
        let mut d = Dispenser::new("boat", 2.0, 1.0, 5);
        assert_eq!(d.consider(true, at(0)), Outcome::Deployed);
        assert_eq!(d.consider(true, at(3000)), Outcome::Deployed);
        assert_eq!(d.inventory(), 3);
        d.give_back(at(3000));
        assert_eq!(d.inventory(), 4);
        assert_eq!(d.last_drop(), Some(at(0)));
        // A point that was never a drop changes nothing.
        d.give_back(at(7));
        assert_eq!(d.inventory(), 4);
        assert_eq!(d.consider(true, at(1500)), Outcome::TooClose);
    }

    #[test]
    fn haversine_one_degree_of_latitude() {
        let d = distance_m(Gps { lat: 0.0, lon: 0.0 }, Gps { lat: 1.0, lon: 0.0 });
        assert!((d - 111_195.0).abs() < 10.0, "{d}");
    }
}
