//! The past of an integration for delay equations: the continuous output of every
//! accepted step that a delay can still reach, and a constant initial function before the
//! start.
//!
//! A delay equation `y' = f(y(t), y(t - tau))` integrated with steps `h <= tau` reads
//! `y(t - tau)` only where steps are done, so the delayed terms are known functions of
//! time within a step; the solver treats them as such ([`super::OdeSystem::time_dependent`]).
//! The continuous output of RODAS is continuous across steps and of order 3 (4 for
//! Rodas5P), which is the accuracy the history adds.

use std::collections::VecDeque;

use super::DenseStep;

/// One accepted step's continuous output.
#[derive(Clone, Debug, Default)]
pub struct Piece {
    t0: f64,
    t1: f64,
    y0: Vec<f64>,
    y1: Vec<f64>,
    rows: Vec<Vec<f64>>,
}

impl Piece {
    fn fill(&mut self, step: &DenseStep<'_>) {
        self.t0 = step.t0;
        self.t1 = step.t1;
        self.y0.clear();
        self.y0.extend_from_slice(step.y0);
        self.y1.clear();
        self.y1.extend_from_slice(step.y1);
        self.rows.resize_with(step.rows.len(), Vec::new);
        for (r, s) in self.rows.iter_mut().zip(step.rows) {
            r.clone_from(s);
        }
    }

    /// Component `i` and its time derivative at `t`.
    fn eval(&self, i: usize, t: f64) -> (f64, f64) {
        let dt = self.t1 - self.t0;
        let s = (t - self.t0) / dt;
        // q(s) = sum_m r_m s^m and q'(s), by Horner.
        let (mut q, mut dq) = (0.0, 0.0);
        for row in self.rows.iter().rev() {
            dq = q + s * dq;
            q = row[i] + s * q;
        }
        let (y0, y1) = (self.y0[i], self.y1[i]);
        let value = y0 * (1.0 - s) + s * (y1 + (1.0 - s) * q);
        let slope = y1 - y0 + (1.0 - 2.0 * s) * q + s * (1.0 - s) * dq;
        (value, slope / dt)
    }
}

/// The continuous output of the steps of the last `keep` time units, with the constant
/// initial function `initial` before `t_start`.
#[derive(Clone, Debug)]
pub struct History {
    t_start: f64,
    initial: Vec<f64>,
    keep: f64,
    pieces: VecDeque<Piece>,
    spare: Vec<Piece>,
}

impl History {
    /// A history that starts at `t_start` in state `initial` (also the value before it)
    /// and keeps what a delay of up to `keep` can reach.
    pub fn new(t_start: f64, initial: &[f64], keep: f64) -> Self {
        History {
            t_start,
            initial: initial.to_vec(),
            keep,
            pieces: VecDeque::new(),
            spare: Vec::new(),
        }
    }

    /// Record an accepted step (reusing the storage of steps no delay can reach any more).
    pub fn push(&mut self, step: &DenseStep<'_>) {
        while self
            .pieces
            .front()
            .is_some_and(|p| p.t1 < step.t1 - self.keep)
        {
            let old = self.pieces.pop_front().expect("front exists");
            self.spare.push(old);
        }
        let mut piece = self.spare.pop().unwrap_or_default();
        piece.fill(step);
        self.pieces.push_back(piece);
    }

    /// The time up to which the history is known.
    pub fn known_until(&self) -> f64 {
        self.pieces.back().map_or(self.t_start, |p| p.t1)
    }

    /// Component `i` at `t` and its time derivative (`(initial[i], 0)` before the start).
    /// `t` must lie within `keep` of the last step and at most at its end (beyond it the
    /// last step's polynomial is extrapolated: a caller's step larger than its delay).
    pub fn at(&self, i: usize, t: f64) -> (f64, f64) {
        self.locate(t).at(i)
    }

    /// The state at `t`, found once for reading several components ([`History::at`]).
    pub fn locate(&self, t: f64) -> Past<'_> {
        if t <= self.t_start {
            return Past::Initial(&self.initial);
        }
        let k = self.pieces.partition_point(|p| p.t1 < t);
        match self.pieces.get(k).or(self.pieces.back()) {
            Some(p) => {
                debug_assert!(t >= p.t0 - 1e-9 * p.t0.abs().max(1.0), "history pruned");
                Past::Step(p, t)
            }
            None => Past::Initial(&self.initial),
        }
    }
}

/// The history at one time ([`History::locate`]).
#[derive(Clone, Copy, Debug)]
pub enum Past<'a> {
    /// Before the start: the initial state, constant.
    Initial(&'a [f64]),
    /// Inside (or, extrapolated, after) a recorded step, at a time.
    Step(&'a Piece, f64),
}

impl Past<'_> {
    /// Component `i` and its time derivative.
    pub fn at(self, i: usize) -> (f64, f64) {
        match self {
            Past::Initial(y) => (y[i], 0.0),
            Past::Step(p, t) => p.eval(i, t),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::cell::RefCell;

    use super::*;
    use crate::solver::{
        FixedLu, Flow, JacobianWriter, NonAutonomous, OdeSystem, Options, Rodas, RODAS4, RODAS5P,
    };

    /// `y' = -y(t - 1)`, `y = 1` for `t <= 0` (plus an undelayed second component
    /// `z' = -z` so the system has a Jacobian).
    struct Decay<'a> {
        history: &'a RefCell<History>,
    }

    impl OdeSystem for Decay<'_> {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&self, _y: &[f64], _dy: &mut [f64]) {
            unreachable!("the solver calls rhs_at for a time-dependent system")
        }
        fn rhs_at(&self, t: f64, y: &[f64], dy: &mut [f64]) {
            dy[0] = -self.history.borrow().at(0, t - 1.0).0;
            dy[1] = -y[1];
        }
        fn jacobian<J: JacobianWriter>(&self, _y: &[f64], jac: &mut J) {
            jac.add(1, 1, -1.0);
        }
        fn time_dependent(&self) -> bool {
            true
        }
        fn dfdt(&self, t: f64, _y: &[f64], out: &mut [f64]) {
            out[0] = -self.history.borrow().at(0, t - 1.0).1;
            out[1] = 0.0;
        }
    }

    /// The exact solution by the method of steps: 1 - t on [0, 1],
    /// 1 - t + (t-1)^2/2 on [1, 2], and at t = 3 it is -1/6.
    fn exact(t: f64) -> f64 {
        if t <= 1.0 {
            1.0 - t
        } else if t <= 2.0 {
            1.0 - t + (t - 1.0).powi(2) / 2.0
        } else {
            let u = t - 2.0;
            // y(t) = -1/2 - int_1^(t-1) (1 - s + (s-1)^2/2) ds
            -0.5 - (u - (u + 1.0).powi(2) / 2.0 + 0.5 + u.powi(3) / 6.0)
        }
    }

    fn solve(rtol: f64, tableau: &'static crate::solver::Tableau) -> (f64, u64) {
        let history = RefCell::new(History::new(0.0, &[1.0, 1.0], 1.0));
        let sys = Decay { history: &history };
        let opts = Options {
            rtol,
            atol: rtol * 1e-3,
            method: tableau,
            h_max: 1.0,
            ..Options::default()
        };
        let mut solver = Rodas::new(2, opts, FixedLu::<2>::default());
        let (mut t, mut y) = (0.0, vec![1.0, 1.0]);
        // Pieces end at the delay's multiples, where the solution's derivatives jump.
        for end in [1.0, 2.0, 3.0] {
            solver
                .integrate(&sys, &mut t, &mut y, end, |step| {
                    history.borrow_mut().push(step);
                    Flow::Continue
                })
                .unwrap();
        }
        ((y[0] - exact(3.0)).abs(), solver.stats().steps)
    }

    #[test]
    fn the_exact_solution_is_correct() {
        assert!((exact(3.0) + 1.0 / 6.0).abs() < 1e-15);
        assert!((exact(2.0) + 0.5).abs() < 1e-15);
    }

    #[test]
    fn a_delay_equation_converges_to_its_exact_solution() {
        for tab in [&RODAS4, &RODAS5P] {
            let mut last = f64::INFINITY;
            for rtol in [1e-4, 1e-6, 1e-8, 1e-10] {
                let (err, steps) = solve(rtol, tab);
                eprintln!("{} rtol {rtol:e}: error {err:.3e}, {steps} steps", tab.name);
                assert!(err < 50.0 * rtol, "{}: rtol {rtol}: error {err}", tab.name);
                assert!(err < last || err < 1e-12, "{}: no convergence", tab.name);
                assert!(steps > 3);
                last = err;
            }
        }
    }

    #[test]
    fn the_non_autonomous_form_has_the_classic_stage_times() {
        // Hairer & Wanner's rodas.f: C2 = 0.386, C3 = 0.21, C4 = 0.63, C5 = C6 = 1.
        let na = NonAutonomous::of(&RODAS4);
        for (got, want) in na.stage_time.iter().zip([0.0, 0.386, 0.21, 0.63, 1.0, 1.0]) {
            assert!((got - want).abs() < 1e-12, "{:?}", na.stage_time);
        }
        // Time advances by exactly h: the new solution's time component is
        // sum_j a_sj theta_j + theta_s = 1 for both methods.
        for tab in [&RODAS4, &RODAS5P] {
            let na = NonAutonomous::of(tab);
            let s = tab.a.len() - 1;
            let end = na.stage_time[s] + na.theta[s];
            assert!((end - 1.0).abs() < 1e-12, "{}: {end}", tab.name);
            // The dense output is exact for the time component: its rows vanish.
            for row in tab.dense {
                let r: f64 = row.iter().zip(&na.theta).map(|(d, th)| d * th).sum();
                assert!(r.abs() < 1e-12, "{}: {r}", tab.name);
            }
        }
    }

    #[test]
    fn history_values_and_slopes_match_the_steps() {
        // Integrate z' = -z and compare the history's value and slope with exp(-t).
        struct Exp;
        impl OdeSystem for Exp {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(&self, y: &[f64], dy: &mut [f64]) {
                dy[0] = -y[0];
            }
            fn jacobian<J: JacobianWriter>(&self, _y: &[f64], jac: &mut J) {
                jac.add(0, 0, -1.0);
            }
        }
        let mut history = History::new(0.0, &[1.0], 0.75);
        let opts = Options {
            rtol: 1e-8,
            atol: 1e-11,
            ..Options::default()
        };
        let mut solver = Rodas::new(1, opts, FixedLu::<1>::default());
        let (mut t, mut y) = (0.0, vec![1.0]);
        solver
            .integrate(&Exp, &mut t, &mut y, 2.0, |s| {
                history.push(s);
                Flow::Continue
            })
            .unwrap();
        assert_eq!(history.known_until(), 2.0);
        for tq in [1.3, 1.5, 1.77, 2.0] {
            let (v, d) = history.at(0, tq);
            assert!((v - (-tq).exp()).abs() < 1e-7, "value at {tq}");
            assert!((d + (-tq).exp()).abs() < 1e-5, "slope at {tq}");
        }
        assert_eq!(history.at(0, -0.5), (1.0, 0.0));
        // Only what a delay of 0.75 reaches is kept.
        assert!(history.pieces.front().unwrap().t1 >= 2.0 - 0.75);
    }
}
