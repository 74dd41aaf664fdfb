//! The moving window: the rail rows a step solves (the rest held at rest).

use super::TrackBridge;
use railcosim_coupling::WheelState;
use std::ops::Range;

impl TrackBridge {
    /// Banded rows solved in a step with these wheels: the rail nodes within
    /// the window margin of the outermost wheels and of a flexible bridge
    /// (whose rail moves with it whether a wheel is near or not), with their
    /// sleepers.
    pub(super) fn window(&self, wheels: &[WheelState]) -> Range<usize> {
        let (Some(margin), Some(el)) = (self.window_margin_m, &self.element) else {
            return 0..self.n;
        };
        let bridge = self.bridge.as_ref().map(|b| (0.0, b.length_m));
        let (lo_x, hi_x) = wheels
            .iter()
            .map(|w| (w.x_m, w.x_m))
            .chain(bridge)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (l, h)| {
                (a.min(l), b.max(h))
            });
        if !lo_x.is_finite() || !hi_x.is_finite() {
            return 0..self.n;
        }
        let (x0, last) = (self.node_x[0], self.node_x.len() - 1);
        let k0 = (((lo_x - margin - x0) / el.l).ceil().max(0.0) as usize).min(last);
        let k1 = (((hi_x + margin - x0) / el.l).floor().max(0.0) as usize).min(last);
        let hi = if k1 < last {
            self.dof_w[k1 + 1]
        } else {
            self.n
        };
        self.dof_w[k0.min(k1)]..hi
    }

    /// The unknowns a step with the window `rows` solves: those rows and the
    /// bridge's modes.
    pub(super) fn solved(&self, rows: &Range<usize>) -> impl Iterator<Item = usize> {
        rows.clone().chain(self.n..self.n + self.m)
    }
}
