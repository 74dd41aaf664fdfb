//! The committed state: a step's commit (the new displacement, velocity
//! and acceleration, the contacts' report) and the coupling window's mark
//! and rewind.

use super::stepper::Answer;
use super::{TrackBridge, TrackState};
use crate::TrackError;
use railcosim_coupling::TrackReport;
use railcosim_dynamics::simd;

impl TrackBridge {
    /// Remember the committed state as a coupling window's start.
    pub fn mark(&mut self) {
        match &mut self.marked {
            // Reuse the storage: a window marks every K steps.
            Some((st, contact, losses, moving)) => {
                st.clone_from(&self.committed);
                contact.clone_from(&self.in_contact);
                *losses = self.contact_loss_events;
                *moving = self.moving.clone();
            }
            None => {
                self.marked = Some((
                    self.committed.clone(),
                    self.in_contact.clone(),
                    self.contact_loss_events,
                    self.moving.clone(),
                ))
            }
        }
    }

    /// Back to the marked state. With nothing committed since the mark the
    /// last solve is kept: the step's next solve starts from it.
    pub fn rewind(&mut self) {
        let Some((st, contact, losses, moving)) = &self.marked else {
            return;
        };
        if st.step == self.committed.step {
            return;
        }
        self.committed.clone_from(st);
        self.moving = moving.clone();
        self.in_contact.clone_from(contact);
        self.contact_loss_events = *losses;
        self.pending = None;
        // The cached matrix and rhs belong to a state that is gone (no step 0 is solved).
        if let Some(c) = &mut self.cache {
            c.step = 0;
        }
        if let Some(c) = &mut self.contact_step {
            c.step = 0;
        }
        if let Some(c) = &mut self.cubic_step {
            c.step = 0;
        }
    }

    /// Commit the last solve; report the bridge and the contacts.
    pub fn commit(&mut self) -> Result<TrackReport, TrackError> {
        let solved = self.pending.take().ok_or(TrackError::NothingToCommit)?;
        let (n, m) = (self.n, self.m);
        // The new displacement: a whole vector, or the window's rows and
        // the modes (the rest of the rail keeps its place).
        enum New {
            Whole(Vec<f64>),
            Window(Vec<f64>, Vec<f64>),
        }
        let (new, rows) = match solved.answer {
            Answer::Full { u, rows } => (New::Whole(u), rows),
            Answer::Contacts(c) => {
                let (t, b, rows) = self
                    .take_contact_answer(solved.step, &c)
                    .ok_or(TrackError::NothingToCommit)?;
                (New::Window(t, b), rows)
            }
        };
        // Outside the window the rail is held at rest (v = a = 0): the old
        // state's vectors already are, but for the rows that left the window.
        let prev = std::mem::replace(&mut self.moving, rows.clone());
        let mut v_new = std::mem::take(&mut self.committed.v);
        let mut a_new = std::mem::take(&mut self.committed.a);
        for r in [
            prev.start..prev.end.min(rows.start),
            prev.start.max(rows.end)..prev.end,
        ] {
            if r.start < r.end {
                v_new[r.clone()].fill(0.0);
                a_new[r].fill(0.0);
            }
        }
        let (top, modes): (&[f64], &[f64]) = match &new {
            New::Whole(u) => (&u[rows.clone()], &u[n..]),
            New::Window(t, b) => (&t[rows.clone()], b),
        };
        // The old displacement becomes the new one row by row as its
        // velocity and acceleration are updated (for a whole answer it is
        // overwritten on the window only, and dropped).
        let mut u_next = std::mem::take(&mut self.committed.u);
        let cf = &self.coeffs;
        for (r, u1) in [(rows.clone(), top), (n..n + m, modes)] {
            let (v, a) = (&mut v_new[r.clone()], &mut a_new[r.clone()]);
            simd::newmark_update(cf, &mut u_next[r], v, a, u1);
        }
        let u = match new {
            New::Whole(u) => {
                self.buffers.recycle(u_next);
                u
            }
            New::Window(t, _) => {
                self.buffers.recycle(t);
                u_next
            }
        };
        let next = TrackState {
            step: solved.step,
            u,
            v: v_new,
            a: a_new,
            wheels: solved.wheels,
            forces: solved.forces,
        };
        let mut out = 0;
        for (j, f) in next.forces.iter().enumerate() {
            let prescribed = next.wheels[j].prescribed_force_n.is_some();
            let touching = prescribed || *f > 0.0;
            if !touching {
                out += 1;
                if self.in_contact[j] {
                    self.contact_loss_events += 1;
                }
            }
            self.in_contact[j] = touching;
        }
        let mid = |v: &[f64]| {
            self.midspan
                .iter()
                .zip(&v[n..])
                .map(|(p, q)| p * q)
                .sum::<f64>()
        };
        let report = TrackReport {
            midspan_deflection_m: mid(&next.u),
            midspan_acc_ms2: mid(&next.a),
            irregularity_front_m: next
                .wheels
                .first()
                .map(|w| self.profile.at(w.x_m))
                .unwrap_or(0.0),
            wheels_out_of_contact: out,
        };
        let old = std::mem::replace(&mut self.committed, next);
        for v in [old.u, old.v, old.a] {
            self.buffers.recycle(v);
        }
        Ok(report)
    }
}
