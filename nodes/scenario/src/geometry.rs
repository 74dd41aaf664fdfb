//! Numbers derived from a scenario: loads, axle positions, the crossing's
//! steps and the rail it needs, and the train's split by car.

use crate::{Scenario, GRAVITY_MS2};
use std::fmt;

/// The cars `first..=last` of the train (1-based) that one vehicle
/// participant owns: a train can be split over processes by car.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CarRange {
    pub first: usize,
    pub last: usize,
}

impl CarRange {
    /// The whole train of `s`.
    pub fn all(s: &Scenario) -> Self {
        CarRange {
            first: 1,
            last: s.train.cars,
        }
    }

    pub fn count(&self) -> usize {
        self.last + 1 - self.first
    }

    /// Index of the first wheelset in the train (0-based).
    pub fn first_wheelset(&self) -> usize {
        4 * (self.first - 1)
    }

    /// `A-B` or `A` (1-based, inclusive) or `all`, within a train of `cars`.
    pub fn parse(text: &str, cars: usize) -> Result<Self, String> {
        let bad = || format!("`{text}`: expected A-B or A with 1 <= A <= B <= {cars}, or `all`");
        if text.trim() == "all" {
            return Ok(CarRange {
                first: 1,
                last: cars,
            });
        }
        let (a, b) = match text.split_once('-') {
            Some((a, b)) => (a, b),
            None => (text, text),
        };
        let first: usize = a.trim().parse().map_err(|_| bad())?;
        let last: usize = b.trim().parse().map_err(|_| bad())?;
        if first == 0 || first > last || last > cars {
            return Err(bad());
        }
        Ok(CarRange { first, last })
    }
}

impl fmt::Display for CarRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}-{}", self.first, self.last)
    }
}

impl Scenario {
    /// The run this scenario describes, from its values (its `name` is free
    /// text that overrides do not change): train, suspension, track,
    /// bridge, speed.
    pub fn description(&self) -> String {
        let track = if self.track.present {
            format!(
                "{} track, class {}",
                self.track.model,
                self.track.irregularity.label()
            )
        } else {
            "no track".to_string()
        };
        let bridge = if self.bridge.rigid {
            "rigid bridge".to_string()
        } else if self.bridge.support == crate::BridgeSupport::Elastic {
            format!(
                "{} bridge (γ_sup = {})",
                self.bridge.support, self.bridge.support_ratio
            )
        } else {
            format!("{} bridge", self.bridge.support)
        };
        format!(
            "{} × {} (suspension type {}), {track}, {bridge}, {} km/h",
            self.train.cars, self.train.model, self.train.suspension, self.run.speed_kmh
        )
    }

    /// Static load of one wheelset (N): a quarter body, half a bogie, the wheelset.
    pub fn static_axle_load_n(&self) -> f64 {
        let c = &self.train.car;
        (c.body_mass_kg / 4.0 + c.bogie_mass_kg / 2.0 + c.wheelset_mass_kg) * GRAVITY_MS2
    }

    /// Linearised Hertz stiffness of one wheelset at its static load (N/m):
    /// n contacts in parallel, each dF/dδ = 1.5·C_H^(2/3)·P^(1/3).
    pub fn linear_contact_stiffness_n_per_m(&self) -> f64 {
        let n = self.contact.contacts_per_wheelset.max(1) as f64;
        let p = self.static_axle_load_n() / n;
        n * 1.5 * self.contact.hertz_constant_n_per_m1_5.powf(2.0 / 3.0) * p.powf(1.0 / 3.0)
    }

    /// Offsets of the four wheelsets of a car from its centre (m, forward
    /// positive): front bogie front/rear axle, rear bogie front/rear axle.
    pub fn car_axle_offsets_m(&self) -> [f64; 4] {
        let (lc, lt) = (
            self.train.car.half_bogie_distance_m,
            self.train.car.half_wheelbase_m,
        );
        [lc + lt, lc - lt, -lc + lt, -lc - lt]
    }

    /// Distance of every wheelset behind the leading one (m), car by car, front to rear.
    pub fn axle_offsets_m(&self) -> Vec<f64> {
        let o = self.car_axle_offsets_m();
        (0..self.train.cars)
            .flat_map(|i| o.map(|x| o[0] - x + i as f64 * self.train.car_spacing_m))
            .collect()
    }

    /// Distance behind the train's leading wheelset (m) of the wheelsets of `cars`.
    pub fn axle_offsets_of_m(&self, cars: CarRange) -> Vec<f64> {
        self.axle_offsets_m()[cars.first_wheelset()..4 * cars.last].to_vec()
    }

    /// Leading wheelset to last wheelset (m).
    pub fn axle_span_m(&self) -> f64 {
        self.axle_offsets_m().last().copied().unwrap_or(0.0)
    }

    /// Track coordinate of the leading wheelset at t = 0 (m): the bridge
    /// entrance is x = 0 and the train runs towards +x.
    pub fn front_axle_start_m(&self) -> f64 {
        -self.run.approach_m
    }

    /// Steps of the run: from the start until the last wheelset is
    /// `settling_m` past the bridge exit, or `run.stop_after_steps` if fewer.
    pub fn run_steps(&self) -> u64 {
        self.run_steps_f64() as u64
    }

    /// [`Scenario::run_steps`] before it is an integer (no saturation: the
    /// budget check compares it with its limit).
    pub fn run_steps_f64(&self) -> f64 {
        let dist =
            self.run.approach_m + self.bridge.length_m + self.axle_span_m() + self.run.settling_m;
        let crossing = (dist / self.run.speed_ms() / self.run.dt_s).ceil();
        match self.run.stop_after_steps {
            0 => crossing,
            n => crossing.min(n as f64),
        }
    }

    /// Rail extent (m): from behind the last wheelset at start to ahead of the
    /// leading wheelset at the end, each with `rail_margin_m` to spare.
    pub fn rail_extent_m(&self) -> (f64, f64) {
        let start = self.front_axle_start_m() - self.axle_span_m() - self.run.rail_margin_m;
        let end = self.front_axle_start_m()
            + self.run_steps() as f64 * self.run.dt_s * self.run.speed_ms()
            + self.run.rail_margin_m;
        (start, end)
    }

    /// Natural frequency of a wheelset on its linearised contact (Hz).
    pub fn contact_frequency_hz(&self) -> f64 {
        (self.linear_contact_stiffness_n_per_m() / self.train.car.wheelset_mass_kg).sqrt()
            / (2.0 * std::f64::consts::PI)
    }
}
