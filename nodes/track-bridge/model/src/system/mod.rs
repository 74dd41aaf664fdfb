//! The assembled track-bridge subsystem: lumped rail (Timoshenko elements)
//! on pads, sleepers and ballast, the ballast on rigid ground or on the
//! bridge's modes, and Hertz contact under each wheel. One job a file:
//! `assembly` (mesh, numbering, matrices, static equilibrium), `contact`
//! (Hertz), `window` (the rows a step solves), `stepper` (Newmark with
//! Newton on the contacts and cubic springs, commit), `contact_space`
//! (the linear track's Newton on the contact unknowns alone),
//! `contact_cubic` (the same with the nonlinear track's springs iterated).
//!
//! Unknowns: the rail and sleeper DOFs (banded, numbered along the track)
//! and the bridge's modal coordinates (the border). A step solves the Newmark
//! equations with Newton iterations on the nonlinear contact (and cubic pad
//! and ballast). Within a step, the iteration matrix is factorised once (at
//! the first request) and later requests start from the previous answer: a
//! solve depends on the committed state and the requests of the step so
//! far. The master's sequence of requests is deterministic, so a run, its
//! distributed twin and a replay give the same bits.

use crate::bridge::BridgeModes;
use crate::irregularity::Profile;
use crate::rail::Element;
use crate::TrackError;
use railcosim_coupling::WheelState;

mod assembly;
mod commit;
mod contact;
mod contact_cubic;
mod contact_space;
mod cubic;
mod stepper;
mod window;

use railcosim_dynamics::{BandRows, BorderedSpd, NewmarkCoeffs, SparseRows};
use railcosim_scenario::Scenario;

/// Modified-Newton iterations before the contact-space path refreshes its
/// matrix at the iterate (then full Newton; the global iterations decide by
/// their observed contraction, stepper.rs `refresh_due`). The contact forces swing from step to step on a rough
/// rail, so the step's first tangent contracts the error by only ~0.03-0.1 per
/// iteration; one refresh after 3 cuts a step's first solve from 9.3 to ~6
/// iterations on the default crossing (docs/performance.md).
const NEWTON_REFRESH: usize = 3;

/// Newton iterations of one wheel's contact with its own compliance.
const HERTZ_ITERATIONS: usize = 60;

/// Reused full-length buffers: a step's n-long vectors come from here and
/// go back, so the allocator neither hands out fresh pages (zeroed by page
/// faults) nor returns them to the system, thousands of times a second.
#[derive(Default)]
struct Buffers(std::cell::RefCell<Vec<Vec<f64>>>);

impl Buffers {
    /// A pooled buffer (any length, any values), or a new empty one.
    fn take(&self) -> Vec<f64> {
        self.0.borrow_mut().pop().unwrap_or_default()
    }
    /// `len` entries of unspecified values (a recycled buffer's): for a
    /// caller that writes every entry it reads.
    fn stale(&self, len: usize) -> Vec<f64> {
        let mut v = self.take();
        v.resize(len, 0.0);
        v
    }
    fn copy_of(&self, src: &[f64]) -> Vec<f64> {
        let mut v = self.take();
        v.clear();
        v.extend_from_slice(src);
        v
    }
    fn recycle(&self, v: Vec<f64>) {
        let mut pool = self.0.borrow_mut();
        if pool.len() < 16 {
            pool.push(v);
        }
    }
}

/// Where a wheel acts: weights on the banded DOFs and on the modes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Location {
    pub top: Vec<(usize, f64)>,
    pub bottom: Vec<f64>,
}

impl Location {
    fn value(&self, top: &[f64], bottom: &[f64]) -> f64 {
        let a: f64 = self.top.iter().map(|&(i, w)| w * top[i]).sum();
        let b: f64 = self.bottom.iter().zip(bottom).map(|(w, q)| w * q).sum();
        a + b
    }
    fn add(&self, f: f64, top: &mut [f64], bottom: &mut [f64]) {
        for &(i, w) in &self.top {
            top[i] += w * f;
        }
        for (b, w) in bottom.iter_mut().zip(&self.bottom) {
            *b += w * f;
        }
    }
    /// k·l·lᵀ into the bordered matrix.
    fn add_outer(&self, k: f64, a: &mut BorderedSpd) {
        for &(i, wi) in &self.top {
            for &(j, wj) in &self.top {
                if j <= i {
                    a.band.add(i, j, k * wi * wj);
                }
            }
            for (c, wc) in self.bottom.iter().enumerate() {
                a.border[(i, c)] += k * wi * wc;
            }
        }
        for (c, wc) in self.bottom.iter().enumerate() {
            for (d, wd) in self.bottom.iter().enumerate() {
                a.corner[(c, d)] += k * wc * wd;
            }
        }
    }
}

/// Committed state.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackState {
    pub step: u64,
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    /// Wheel states the step was solved for.
    pub wheels: Vec<WheelState>,
    pub forces: Vec<f64>,
}

/// The track-bridge model and its committed state.
pub struct TrackBridge {
    n: usize,
    m: usize,
    coeffs: NewmarkCoeffs,
    /// a0·M + a1·C + K of the linear parts (unfactored).
    j_lin: BorderedSpd,
    k_lin: BorderedSpd,
    mass: BorderedSpd,
    /// `mass`'s band by diagonals (the right-hand side's product; the
    /// track's half-bandwidth only).
    mass_rows: Option<BandRows>,
    damp: BorderedSpd,
    /// `damp`'s band by its non-zeros (for the right-hand side).
    damp_rows: SparseRows,
    cubic: cubic::CubicSprings,
    pub bridge: Option<BridgeModes>,
    pub profile: Profile,
    /// Rail nodes (m); empty without track.
    node_x: Vec<f64>,
    element: Option<Element>,
    dof_w: Vec<usize>,
    dof_t: Vec<usize>,
    /// n_c · C_H (N/m^1.5)
    hertz: f64,
    /// Wheel reference heights: wheel position = y0 + w_w (m).
    y0: Vec<f64>,
    newton_max: usize,
    newton_tol: f64,
    /// Use the wheels' reported step compliance (coupling.wheel_compliance).
    use_compliance: bool,
    /// Moving window: rail within this distance of the outermost wheels is
    /// solved, the rest held at rest (run.moving_window); None: all of it.
    window_margin_m: Option<f64>,
    midspan: Vec<f64>,
    pub committed: TrackState,
    /// Rows where the committed v and a may be non-zero: the last commit's
    /// window (held rows are at rest), or all of them when unknown. A
    /// commit then clears only the rows that left the window, not n + m.
    moving: std::ops::Range<usize>,
    /// The last solve of the step being solved (committed by `commit`).
    pending: Option<stepper::Solved>,
    /// Where the coupling window started: the committed state, the contacts
    /// and the loss count (what a rewind restores).
    marked: Option<(TrackState, Vec<bool>, u64, std::ops::Range<usize>)>,
    /// The step's factorised iteration matrix and right-hand side.
    cache: Option<stepper::StepCache>,
    /// Newton on the contact unknowns where it applies (integration.contact_newton).
    contact_newton: bool,
    /// Steps between the run's checkpoints (0: none): a resumed run starts
    /// at a segment's first step, so nothing kept across steps may outlive
    /// a segment (contact_cubic.rs).
    segment_steps: u64,
    /// The linear part factored on a window (kept while the window stays).
    rail: Option<railcosim_dynamics::BorderedCholesky>,
    /// Reused full-length buffers.
    buffers: Buffers,
    /// The wheels' last places: x (m), where they act, the roughness (m).
    places: Option<(Vec<f64>, Vec<Location>, Vec<f64>)>,
    /// L⁻¹e_d of the rail's factor for the DOFs under the wheels.
    columns: std::cell::RefCell<contact_space::Columns>,
    /// The contact Newton's vectors (s, forces, stiffnesses, residual, ds,
    /// Δc), kept across solves: contents never outlive one.
    newton_scratch: std::cell::RefCell<[Vec<f64>; 6]>,
    /// The step seen from the contacts (contact_space.rs).
    contact_step: Option<contact_space::ContactStep>,
    /// The nonlinear track's step seen from the contacts (contact_cubic.rs).
    cubic_step: Option<contact_cubic::CubicStep>,
    /// Storage for a refreshed tangent (its contents never outlive a solve).
    refresh_storage: Option<BorderedSpd>,
    in_contact: Vec<bool>,
    pub contact_loss_events: u64,
    pub newton_iterations_max: usize,
    /// Solves and Newton iterations so far (for benchmarks).
    pub solves: u64,
    pub newton_iterations_total: u64,
}

/// The scenario's irregularity profile over the modelled rail (with the
/// fade-in ramp at the start): what the wheels roll over.
pub fn irregularity_profile(s: &Scenario) -> Profile {
    let (x_start, x_end) = s.rail_extent_m();
    Profile::generate(
        s.track.irregularity,
        &s.track.psd,
        s.track.seed,
        x_start - 1.0,
        x_end + 1.0,
    )
    .with_ramp(s.front_axle_start_m(), s.track.psd.ramp_m)
}

impl TrackBridge {
    pub fn dofs(&self) -> (usize, usize) {
        (self.n, self.m)
    }

    pub fn rail_nodes(&self) -> &[f64] {
        &self.node_x
    }

    /// Where the running surface under x is: the rail (track present), the
    /// bridge beam (no track, on the bridge) or rigid ground.
    pub fn location(&self, x: f64) -> Result<Location, TrackError> {
        let mut l = Location::default();
        self.locate(x, &mut l)?;
        Ok(l)
    }

    /// [`TrackBridge::location`] into `out`'s storage (a step moves every
    /// wheel: its 40 locations were as many allocations).
    pub(super) fn locate(&self, x: f64, out: &mut Location) -> Result<(), TrackError> {
        out.top.clear();
        out.bottom.clear();
        if let Some(el) = &self.element {
            let x0 = self.node_x[0];
            let last = self.node_x.len() - 1;
            let s = (x - x0) / el.l;
            if !(0.0..=last as f64).contains(&s) {
                return Err(TrackError::OffRail {
                    x_m: x,
                    start_m: x0,
                    end_m: self.node_x[last],
                });
            }
            let k = (s.floor() as usize).min(last - 1);
            let xi = s - k as f64;
            let nsh = el.shape(xi);
            out.top.extend([
                (self.dof_w[k], nsh[0]),
                (self.dof_t[k], nsh[1]),
                (self.dof_w[k + 1], nsh[2]),
                (self.dof_t[k + 1], nsh[3]),
            ]);
            return Ok(());
        }
        if let Some(b) = &self.bridge {
            out.bottom.extend(b.deflections(x));
        }
        Ok(())
    }

    /// Rail-surface deflection at x of the committed state (m).
    pub fn surface_deflection(&self, x: f64) -> Result<f64, TrackError> {
        let loc = self.location(x)?;
        let (t, b) = self.committed.u.split_at(self.n);
        Ok(loc.value(t, b))
    }
}

/// The track-bridge's state between two coupling windows: with the model
/// built again from the same scenario, [`TrackBridge::restore`] of it goes
/// on with the same bits (a checkpoint).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSnapshot {
    pub committed: TrackState,
    pub in_contact: Vec<bool>,
    pub contact_loss_events: u64,
    pub newton_iterations_max: usize,
    pub solves: u64,
    pub newton_iterations_total: u64,
}

impl TrackBridge {
    /// The committed state and the counters (nothing else changes over a run).
    pub fn snapshot(&self) -> TrackSnapshot {
        TrackSnapshot {
            committed: self.committed.clone(),
            in_contact: self.in_contact.clone(),
            contact_loss_events: self.contact_loss_events,
            newton_iterations_max: self.newton_iterations_max,
            solves: self.solves,
            newton_iterations_total: self.newton_iterations_total,
        }
    }

    /// Continue from `s`, taken of a model of the same scenario. The cached
    /// iteration matrix is dropped: it is rebuilt from the committed state
    /// at the next solve, as after any step.
    pub fn restore(&mut self, s: TrackSnapshot) -> Result<(), TrackError> {
        let dofs = self.n + self.m;
        let wheels = self.y0.len();
        let st = &s.committed;
        let counts = [
            ("u", st.u.len(), dofs),
            ("v", st.v.len(), dofs),
            ("a", st.a.len(), dofs),
            ("wheels", st.wheels.len(), wheels),
            ("forces", st.forces.len(), wheels),
            ("in_contact", s.in_contact.len(), wheels),
        ];
        if let Some((what, got, expected)) = counts.iter().find(|(_, g, e)| g != e) {
            return Err(TrackError::Snapshot(format!(
                "{what} has {got} values, this model has {expected}: a checkpoint of another scenario"
            )));
        }
        self.committed = s.committed;
        self.moving = 0..self.n;
        self.in_contact = s.in_contact;
        self.contact_loss_events = s.contact_loss_events;
        self.newton_iterations_max = s.newton_iterations_max;
        self.solves = s.solves;
        self.newton_iterations_total = s.newton_iterations_total;
        self.pending = None;
        self.marked = None;
        self.cache = None;
        self.contact_step = None;
        self.cubic_step = None;
        // Caches of the window's factor: a restored model starts as a new one.
        self.rail = None;
        self.columns.borrow_mut().clear();
        self.places = None;
        Ok(())
    }
}
