//! The master's run over many windows: the whole crossing, in segments
//! between checkpoints, its state at a checkpoint and the restore from one.

use super::*;

impl<T: TrackParticipant> Master<T> {
    /// Couple the whole run, `total_steps` in windows of `window_steps`,
    /// handing each committed window's reports to `on_window` in order.
    ///
    /// With exact responses that cover two windows the exchanges are
    /// pipelined (lookahead): the vehicles predict two windows at a time, the
    /// master solves a window with the prediction it received one window
    /// earlier — corrected through the response for the forces it committed
    /// since — and sends the commit with the next request, so the round trip
    /// to the vehicles overlaps the track's solve. The answer is the same to
    /// rounding; the committed accelerations arrive a window later.
    pub fn run(
        &mut self,
        total_steps: u64,
        on_window: &mut dyn FnMut(&[StepReport]),
    ) -> Result<(), CouplingError> {
        self.run_until(total_steps, on_window, &|| false)
            .map(|_| ())
    }

    /// As [`Master::run`], but ends at a window's end once `stop()` says so
    /// (a user's SIGTERM): every window reported is committed. Returns the
    /// steps committed.
    pub fn run_until(
        &mut self,
        total_steps: u64,
        on_window: &mut dyn FnMut(&[StepReport]),
        stop: &dyn Fn() -> bool,
    ) -> Result<u64, CouplingError> {
        self.run_checkpointed(total_steps, 0, on_window, &mut |_| {}, stop)
    }

    /// Steps between checkpoints for `every` (0: none): rounded up to whole
    /// windows, so that a checkpoint falls where a window ends.
    pub fn checkpoint_span(&self, every: u64) -> u64 {
        crate::checkpoint_span(every, self.settings.window_steps)
    }

    /// As [`Master::run_until`] up to `total_steps` committed steps in all
    /// (a restored master goes on from its step), in segments of
    /// [`Master::checkpoint_span`]`(every)` steps: between two segments
    /// nothing is in flight — the vehicles have committed what the track has
    /// and no advance is out — so [`Master::state`], the track's and the
    /// vehicles' states are the whole run's state, and `on_checkpoint` sees
    /// it. The lookahead starts again after each checkpoint: a resumed run
    /// and an uninterrupted one take the same path, hence the same bits.
    pub fn run_checkpointed(
        &mut self,
        total_steps: u64,
        every: u64,
        on_window: &mut dyn FnMut(&[StepReport]),
        on_checkpoint: &mut dyn FnMut(&Self),
        stop: &dyn Fn() -> bool,
    ) -> Result<u64, CouplingError> {
        let span = match self.checkpoint_span(every) {
            0 => total_steps,
            n => n,
        };
        while self.step < total_steps && !stop() {
            // Segments are counted from step 0, not from a restored step.
            let end = ((self.step / span + 1) * span).min(total_steps);
            self.run_segment(end - self.step, on_window, stop)?;
            if self.step < total_steps && self.step == end {
                on_checkpoint(self);
            }
        }
        Ok(self.step)
    }

    /// The coupling's own state at a checkpoint (see [`Master::run_checkpointed`]).
    pub fn state(&self) -> CouplingState {
        CouplingState {
            step: self.step,
            forces_n: self.forces.clone(),
            previous_forces_n: self.previous.clone(),
        }
    }

    /// Continue from a checkpoint's state; the track and the vehicles must
    /// be brought to the same step by their owners.
    pub fn restore(&mut self, st: CouplingState) -> Result<(), CouplingError> {
        let n = self.forces.len();
        let bad = |got: usize| CouplingError::Shape {
            step: st.step,
            what: "the checkpoint's forces".into(),
            got,
            expected: n,
        };
        if st.forces_n.len() != n {
            return Err(bad(st.forces_n.len()));
        }
        if let Some(p) = st.previous_forces_n.as_ref().filter(|p| p.len() != n) {
            return Err(bad(p.len()));
        }
        self.step = st.step;
        self.forces = st.forces_n;
        self.previous = st.previous_forces_n;
        self.in_flight = None;
        self.answers.iter_mut().for_each(|a| *a = None);
        Ok(())
    }

    /// One segment of `total_steps` from a state with nothing in flight.
    fn run_segment(
        &mut self,
        total_steps: u64,
        on_window: &mut dyn FnMut(&[StepReport]),
        stop: &dyn Fn() -> bool,
    ) -> Result<u64, CouplingError> {
        if total_steps == 0 {
            return Ok(0);
        }
        let k = self.settings.window_steps.max(1) as u64;
        let mut sizes = Vec::new();
        let mut done = 0;
        while done < total_steps {
            let this = k.min(total_steps - done);
            sizes.push(this as usize);
            done += this;
        }
        let span =
            |w: usize| sizes.get(w).copied().unwrap_or(0) + sizes.get(w + 1).copied().unwrap_or(0);
        let ahead = self
            .exact
            .is_some_and(|l| self.blocks.is_empty() || l >= 2 * k as usize);
        if !ahead {
            for w in 0..sizes.len() {
                if stop() {
                    break;
                }
                let next = sizes.get(w + 1).copied().unwrap_or(0);
                on_window(&self.window(sizes[w], next)?);
            }
            return Ok(self.step);
        }
        let tolerance = self.settings.tolerance;
        // The prediction the next window is solved with: (forces, free
        // wheels) from the committed step before `prefix`'s steps.
        let f0 = self.predict(span(0));
        self.begin_all(&f0, 1)?;
        let mut trajectory = (f0, self.finish_all(span(0), 1)?);
        let mut prefix: Vec<Vec<f64>> = Vec::new();
        // The committed window whose accelerations are still on their way.
        let mut awaiting: Option<Committed> = None;
        for (w, &kw) in sizes.iter().enumerate() {
            if stop() {
                // The window in flight is committed and reported below.
                break;
            }
            // Exact: no window is solved twice, nothing to mark.
            let first = self.step + 1;
            let mut solves = vec![0usize; kw];
            let (forces, free) = &trajectory;
            let (ft, used, mut track, residual) =
                self.pass(forces, free, &prefix, kw, &mut solves, 1)?;
            track.push(self.commit_track(first + kw as u64 - 1, 1)?);
            // What came during the solve: the last commit's accelerations,
            // and the prediction the next window is solved with.
            if let Some(done) = awaiting.take() {
                let cars = self.finish_commit_all(done.first, done.forces.len(), 1)?;
                on_window(&Self::reports(done, cars));
            }
            // Exchanges this window needed: the first request serves windows 0 and 1.
            let exchanges = if w == 1 { 0 } else { 1 };
            if w >= 1 && w + 1 < sizes.len() {
                let next = (
                    self.in_flight.take().unwrap_or_default(),
                    self.finish_all(span(w), 1)?,
                );
                // The new answer's first window is the one just solved: the
                // response must have predicted it from the old answer.
                self.check_exact(&trajectory, &prefix, &ft, &next, first)?;
                trajectory = next;
            }
            self.begin_commit_all(&ft, true, 1)?;
            self.committed(&ft);
            prefix = ft.clone();
            if w + 2 < sizes.len() {
                // Windows w+1 and w+2 from the state just committed; used for w+2.
                let f = self.predict(span(w + 1));
                self.begin_all(&f, 1)?;
                self.in_flight = Some(f);
            }
            awaiting = Some(Committed {
                first,
                forces: ft,
                wheels: used,
                track,
                solves,
                exchanges,
                residual,
                tolerance,
            });
        }
        if let Some(done) = awaiting.take() {
            let cars = self.finish_commit_all(done.first, done.forces.len(), 1)?;
            on_window(&Self::reports(done, cars));
        }
        Ok(self.step)
    }
}
