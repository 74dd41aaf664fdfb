//! L_A⁻¹ e_d by DOF d, for the rail's current factor: what the wheels'
//! columns are combined from.

use railcosim_dynamics::ForwardColumn;

/// L_A⁻¹ e_d of the DOFs the wheels touched lately, in a table indexed by
/// DOF (a step looks up some 160 of them: a map's search was a tenth of
/// the contact basis, issue 30). Every column present lies in `lo..hi`;
/// a dropped column's storage is kept for the next one.
#[derive(Default)]
pub(in crate::system) struct Columns {
    by_dof: Vec<Option<ForwardColumn>>,
    lo: usize,
    hi: usize,
    /// The most rows a column formed here has had.
    longest: usize,
    spare: Vec<ForwardColumn>,
}

impl Columns {
    /// The column of DOF `d` (present).
    pub fn get(&self, d: usize) -> &ForwardColumn {
        self.by_dof
            .get(d)
            .and_then(Option::as_ref)
            .expect("the column of a wheel's DOF is formed before it is read")
    }

    /// DOF `d`'s column, formed by `form` (into a spare column's storage)
    /// when absent.
    pub fn ensure(&mut self, d: usize, form: impl FnOnce(&mut ForwardColumn)) {
        if self.by_dof.len() <= d {
            self.by_dof.resize_with(d + 1, || None);
        }
        if self.by_dof[d].is_none() {
            let mut c = self.spare.pop().unwrap_or_default();
            form(&mut c);
            self.longest = self.longest.max(c.values.len());
            self.by_dof[d] = Some(c);
            if self.lo == self.hi {
                (self.lo, self.hi) = (d, d + 1);
            } else {
                (self.lo, self.hi) = (self.lo.min(d), self.hi.max(d + 1));
            }
        }
    }

    /// Keep the columns that lie within the rows `kept` (a column that
    /// reaches its end may have been cut there: it goes too). Only the
    /// columns near its two ends are looked at: one starting past
    /// `kept.start` and a column's length before `kept.end` lies within.
    pub fn keep_within(&mut self, kept: std::ops::Range<usize>) {
        let inside = |c: &ForwardColumn| kept.contains(&c.start) && c.rows().end < kept.end;
        let head = self.lo..kept.start.min(self.hi);
        let tail = kept.end.saturating_sub(self.longest).max(head.end)..self.hi;
        for d in head.chain(tail) {
            if self.by_dof[d].as_ref().is_some_and(|c| !inside(c)) {
                let c = self.by_dof[d].take().expect("present");
                self.spare.push(c);
            }
        }
        self.shrink();
    }

    /// Drop the columns of the DOFs before `d`.
    pub fn drop_before(&mut self, d: usize) {
        for e in self.lo..d.min(self.hi) {
            if let Some(c) = self.by_dof[e].take() {
                self.spare.push(c);
            }
        }
        self.shrink();
    }

    pub fn clear(&mut self) {
        self.drop_before(self.hi);
    }

    /// The columns present, by DOF.
    #[cfg(test)]
    pub fn iter(&self) -> impl Iterator<Item = (usize, &ForwardColumn)> {
        (self.lo..self.hi).filter_map(|d| self.by_dof[d].as_ref().map(|c| (d, c)))
    }

    /// `lo..hi` narrowed to the columns present.
    fn shrink(&mut self) {
        while self.lo < self.hi && self.by_dof[self.lo].is_none() {
            self.lo += 1;
        }
        while self.hi > self.lo && self.by_dof[self.hi - 1].is_none() {
            self.hi -= 1;
        }
    }
}
