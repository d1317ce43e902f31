//! RODAS: a 6-stage Rosenbrock method of order 4(3), L-stable and stiffly accurate, with
//! a continuous output of order 3 (Hairer & Wanner, *Solving Ordinary Differential
//! Equations II*, 2nd ed., section IV.7; coefficients of their code `rodas.f`, METH = 1).
//!
//! In the transformed variables of that code, with `E = I/(h gamma) - J(y_n)`:
//!
//! ```text
//! E k_i = f(y_n + sum_j a_ij k_j) + sum_j (c_ij / h) k_j,    i = 1..6
//! y_(n+1) = y_n + sum_j a_6j k_j + k_6    (stages 5 and 6 are the embedded / final
//!                                          solutions; k_6 is the error estimate)
//! y(t_n + s h) = (1-s) y_n + s ( y_(n+1) + (1-s) (d2 + s d3) )
//! ```
//!
//! Step-size control: `h_new = h / clamp(err^(1/4) / 0.9, 1/6, 5)` with Gustafsson's
//! predictive controller, as in `rodas.f`.

use thiserror::Error;

use super::linalg::LinearSolver;
use super::OdeSystem;

/// The coefficients of a Rosenbrock method in the transformed form of `rodas.f`:
/// stage `i` solves `(I/(h gamma) - J) k_i = f(y + sum_j a_ij k_j) + sum_j (c_ij / h) k_j`;
/// the last stage's increment is the error estimate and `y_new = y + sum_j a_sj k_j + k_s`;
/// the dense output is `(1-s) y0 + s (y1 + (1-s) (r_0 + s (r_1 + s r_2 ...)))` with
/// `r_m = sum_j dense[m][j] k_j`.
#[derive(Debug)]
pub struct Tableau {
    /// Name of the method.
    pub name: &'static str,
    /// Order of the solution.
    pub order: u32,
    /// `gamma`, the diagonal of the method.
    pub gamma: f64,
    /// `a[i][j]`, `j < i` (row `i` has `i` entries).
    pub a: &'static [&'static [f64]],
    /// `c[i][j]`, `j < i` (row `i` has `i` entries).
    pub c: &'static [&'static [f64]],
    /// Dense-output rows.
    pub dense: &'static [&'static [f64]],
}

/// RODAS (Hairer & Wanner), order 4(3), 6 stages; dense output of order 3.
pub const RODAS4: Tableau = Tableau {
    name: "rodas4",
    order: 4,
    gamma: 0.25,
    a: &[
        &[],
        &[1.544],
        &[0.946_678_528_081_582_6, 0.255_701_169_898_328_4],
        &[
            3.314_825_187_068_521,
            2.896_124_015_972_201,
            0.998_641_913_997_781_7,
        ],
        &[
            1.221_224_509_226_641,
            6.019_134_481_288_629,
            12.537_083_329_320_87,
            -0.687_886_036_105_895,
        ],
        &[
            1.221_224_509_226_641,
            6.019_134_481_288_629,
            12.537_083_329_320_87,
            -0.687_886_036_105_895,
            1.0,
        ],
    ],
    c: &[
        &[],
        &[-5.6688],
        &[-2.430_093_356_833_875, -0.206_359_915_709_191_5],
        &[
            -0.107_352_905_815_137_5,
            -9.594_562_251_023_355,
            -20.470_286_148_096_16,
        ],
        &[
            7.496_443_313_967_647,
            -10.246_804_314_643_52,
            -33.999_903_528_199_05,
            11.708_908_932_061_6,
        ],
        &[
            8.083_246_795_921_522,
            -7.981_132_988_064_893,
            -31.521_594_328_743_71,
            16.319_305_431_231_36,
            -6.058_818_238_834_054,
        ],
    ],
    dense: &[
        &[
            10.126_235_083_445_86,
            -7.487_995_877_610_167,
            -34.800_918_615_557_47,
            -7.992_771_707_568_823,
            1.025_137_723_295_662,
            0.0,
        ],
        &[
            -0.676_280_339_280_125_3,
            6.087_714_651_680_015,
            16.430_843_208_924_78,
            24.767_225_114_183_86,
            -6.594_389_125_716_872,
            0.0,
        ],
    ],
};

/// Rodas5P (Steinebach 2023), order 5(4), 8 stages; dense output of order 4.
pub const RODAS5P: Tableau = {
    const A6: [f64; 5] = [
        -7.502_846_399_306_121,
        2.561_846_144_803_919,
        -11.627_539_656_261_098,
        -0.182_687_676_599_422_56,
        0.030_198_172_008_377_946,
    ];
    Tableau {
        name: "rodas5p",
        order: 5,
        gamma: 0.211_937_563_194_290_14,
        a: &[
            &[],
            &[3.0],
            &[2.849_394_379_747_939, 0.458_422_422_044_639_23],
            &[
                -6.954_028_509_809_101,
                2.489_845_061_869_568,
                -10.358_996_098_473_584,
            ],
            &[
                2.802_998_627_562_896_4,
                0.507_246_473_622_820_6,
                -0.398_831_254_177_052_4,
                -0.047_211_872_304_046_41,
            ],
            &A6,
            &[A6[0], A6[1], A6[2], A6[3], A6[4], 1.0],
            &[A6[0], A6[1], A6[2], A6[3], A6[4], 1.0, 1.0],
        ],
        c: &[
            &[],
            &[-14.155_112_264_123_755],
            &[-17.972_960_358_859_52, -2.859_693_295_451_294],
            &[
                147.121_502_757_117_16,
                -1.412_214_027_182_13,
                71.689_402_513_023_58,
            ],
            &[
                165.435_170_248_716_76,
                -0.459_282_345_649_112_6,
                42.909_383_369_586_03,
                -5.961_986_721_573_306,
            ],
            &[
                24.854_864_614_690_072,
                -3.000_922_700_283_218_6,
                47.493_111_002_076_8,
                5.581_419_782_155_812_5,
                -0.661_069_182_524_947_1,
            ],
            &[
                30.912_732_140_285_99,
                -3.120_824_334_993_797_4,
                77.799_546_460_708_92,
                34.286_460_282_947_83,
                -19.097_331_116_725_623,
                -28.087_943_162_872_662,
            ],
            &[
                37.802_771_233_905_63,
                -3.257_196_902_907_227_6,
                112.269_188_494_963_27,
                66.934_723_124_404_7,
                -40.066_189_370_910_02,
                -54.667_802_628_779_68,
                -9.488_616_523_096_27,
            ],
        ],
        dense: &[
            &[
                25.948_786_856_663_858,
                -2.557_972_484_584_623_5,
                10.433_815_404_888_879,
                -2.367_925_102_268_520_4,
                0.524_948_541_321_073,
                1.124_108_831_045_040_4,
                0.427_287_619_443_187_4,
                -0.172_022_210_701_554_93,
            ],
            &[
                -9.915_688_506_951_71,
                -0.968_994_459_411_515_4,
                3.043_803_724_297_845_3,
                -24.495_224_566_215_796,
                20.176_138_334_709_044,
                15.980_663_614_246_51,
                -6.789_040_303_419_874,
                -6.710_236_069_923_372,
            ],
            &[
                11.419_903_575_922_262,
                2.887_964_514_613_699_4,
                72.921_379_959_960_29,
                80.125_118_346_226_43,
                -52.072_871_366_152_654,
                -59.789_936_252_667_29,
                -0.155_825_842_827_519_13,
                4.883_087_185_713_722,
            ],
        ],
    }
};

const SAFE: f64 = 0.9;
/// `h_new / h` stays within `[1 / FAC_MAX, 1 / FAC_MIN]`.
const FAC_MAX: f64 = 5.0;
const FAC_MIN: f64 = 1.0 / 6.0;

/// `x^(1/order)`, with the common order 4 as two square roots.
#[inline]
fn root(x: f64, order: u32) -> f64 {
    if order == 4 {
        x.sqrt().sqrt()
    } else {
        x.powf(1.0 / order as f64)
    }
}

/// Tolerances and limits of one integration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// First trial step.
    pub h_init: f64,
    /// Largest step.
    pub h_max: f64,
    /// Give up after this many step attempts in one call of [`Rodas::integrate`].
    pub max_steps: u64,
    /// The Rosenbrock method.
    pub method: &'static Tableau,
}

impl PartialEq for Tableau {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

impl Default for Options {
    fn default() -> Self {
        Options {
            rtol: 1e-6,
            atol: 1e-9,
            h_init: 1e-4,
            h_max: f64::INFINITY,
            max_steps: 10_000_000,
            method: &RODAS4,
        }
    }
}

/// Deterministic cost counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Jacobian evaluations.
    pub jacobian_evals: u64,
    /// LU factorisations.
    pub factorizations: u64,
    /// Linear solves.
    pub solves: u64,
}

impl std::ops::AddAssign for Stats {
    fn add_assign(&mut self, o: Stats) {
        self.steps += o.steps;
        self.rejected += o.rejected;
        self.rhs_evals += o.rhs_evals;
        self.jacobian_evals += o.jacobian_evals;
        self.factorizations += o.factorizations;
        self.solves += o.solves;
    }
}

/// Why an integration stopped early.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SolveError {
    /// The step size fell below what floating point can resolve.
    #[error("step size {h:e} too small at t = {t}")]
    StepTooSmall {
        /// Time reached.
        t: f64,
        /// The step size.
        h: f64,
    },
    /// The step budget was used up.
    #[error("more than {max_steps} steps needed, stopped at t = {t}")]
    TooManySteps {
        /// Time reached.
        t: f64,
        /// The budget.
        max_steps: u64,
    },
    /// The iteration matrix stayed singular while halving the step.
    #[error("iteration matrix repeatedly singular at t = {t}")]
    Singular {
        /// Time reached.
        t: f64,
    },
    /// The state stopped being finite.
    #[error("state not finite at t = {t} (the solution diverged)")]
    NotFinite {
        /// Time reached.
        t: f64,
    },
}

/// Whether the step observer wants the integration to go on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Keep integrating.
    Continue,
    /// Stop after this step.
    Stop,
}

/// One accepted step with its continuous output.
#[derive(Debug)]
pub struct DenseStep<'a> {
    /// Start of the step.
    pub t0: f64,
    /// End of the step.
    pub t1: f64,
    /// State at `t0`.
    pub y0: &'a [f64],
    /// State at `t1`.
    pub y1: &'a [f64],
    pub(super) rows: &'a [Vec<f64>],
}

impl DenseStep<'_> {
    /// Component `i` of the continuous output at `t` in `[t0, t1]`.
    #[inline]
    pub fn eval(&self, i: usize, t: f64) -> f64 {
        let s = (t - self.t0) / (self.t1 - self.t0);
        let mut inner = 0.0;
        for row in self.rows.iter().rev() {
            inner = row[i] + s * inner;
        }
        self.y0[i] * (1.0 - s) + s * (self.y1[i] + (1.0 - s) * inner)
    }

    /// The whole continuous output at `t` into `out`.
    pub fn eval_into(&self, t: f64, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.eval(i, t);
        }
    }
}

/// The Rosenbrock integrator with its scratch storage (allocated once in [`Rodas::new`]).
/// `clone_from` reuses the target's storage (restoring a saved state allocates nothing).
#[derive(Debug)]
pub struct Rodas<L> {
    opts: Options,
    stats: Stats,
    lin: L,
    h: f64,
    h_acc: f64,
    err_acc: f64,
    dy1: Vec<f64>,
    dy: Vec<f64>,
    k: Vec<Vec<f64>>,
    ynew: Vec<f64>,
    yold: Vec<f64>,
    rows: Vec<Vec<f64>>,
    /// `df/dt` at the step's start (time-dependent systems only).
    ft: Vec<f64>,
    /// Per stage: its time `t + stage_time[i] h` and the factor `h theta[i]` of `df/dt`
    /// in its right-hand side ([`NonAutonomous`]).
    stage_time: Vec<f64>,
    theta: Vec<f64>,
}

/// The non-autonomous form of a tableau, derived from the transformed coefficients
/// themselves: a Rosenbrock method applied to the system extended by `t' = 1` is the
/// method for `y' = f(t, y)`. The time component's Jacobian row is zero, so its stage
/// increments are `k_i = h theta_i` with `theta_i = gamma (1 + sum_j c_ij theta_j)`; the
/// stage's time is `t + h sum_j a_ij theta_j`, and the time column of the Jacobian
/// (`df/dt`) adds `df/dt h theta_i` to stage `i`'s right-hand side.
#[derive(Clone, Debug, PartialEq)]
pub struct NonAutonomous {
    /// Each stage's time as a fraction of the step.
    pub stage_time: Vec<f64>,
    /// Each stage's factor on `h df/dt`.
    pub theta: Vec<f64>,
}

impl NonAutonomous {
    /// The non-autonomous form of `tab`.
    pub fn of(tab: &Tableau) -> Self {
        let stages = tab.a.len();
        let mut theta = vec![0.0; stages];
        let mut stage_time = vec![0.0; stages];
        for i in 0..stages {
            let coupled: f64 = tab.c[i].iter().zip(&theta).map(|(c, th)| c * th).sum();
            stage_time[i] = tab.a[i].iter().zip(&theta).map(|(a, th)| a * th).sum();
            theta[i] = tab.gamma * (1.0 + coupled);
        }
        NonAutonomous { stage_time, theta }
    }
}

/// What a [`Rodas`] carries from one `integrate` call to the next: its counters and its
/// step-size controller (everything else is recomputed at the start of a call), so a
/// solver restored from it continues with the very same steps (fail-over checkpoints).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Controller {
    /// The counters.
    pub stats: Stats,
    /// The next step size.
    pub h: f64,
    /// The last accepted step and its error (Gustafsson's controller).
    pub h_acc: f64,
    /// See `h_acc`.
    pub err_acc: f64,
}

impl<L> Rodas<L> {
    /// The state carried between `integrate` calls ([`Controller`]).
    pub fn controller(&self) -> Controller {
        Controller {
            stats: self.stats,
            h: self.h,
            h_acc: self.h_acc,
            err_acc: self.err_acc,
        }
    }

    /// Continue from `c` (as [`controller`](Self::controller) gave it).
    pub fn set_controller(&mut self, c: Controller) {
        self.stats = c.stats;
        self.h = c.h;
        self.h_acc = c.h_acc;
        self.err_acc = c.err_acc;
    }
}

impl<L: Clone> Clone for Rodas<L> {
    fn clone(&self) -> Self {
        Rodas {
            opts: self.opts,
            stats: self.stats,
            lin: self.lin.clone(),
            h: self.h,
            h_acc: self.h_acc,
            err_acc: self.err_acc,
            dy1: self.dy1.clone(),
            dy: self.dy.clone(),
            k: self.k.clone(),
            ynew: self.ynew.clone(),
            yold: self.yold.clone(),
            rows: self.rows.clone(),
            ft: self.ft.clone(),
            stage_time: self.stage_time.clone(),
            theta: self.theta.clone(),
        }
    }

    fn clone_from(&mut self, src: &Self) {
        self.opts = src.opts;
        self.stats = src.stats;
        self.lin.clone_from(&src.lin);
        self.h = src.h;
        self.h_acc = src.h_acc;
        self.err_acc = src.err_acc;
        self.dy1.clone_from(&src.dy1);
        self.dy.clone_from(&src.dy);
        self.k.clone_from(&src.k);
        self.ynew.clone_from(&src.ynew);
        self.yold.clone_from(&src.yold);
        self.rows.clone_from(&src.rows);
        self.ft.clone_from(&src.ft);
        self.stage_time.clone_from(&src.stage_time);
        self.theta.clone_from(&src.theta);
    }
}

impl<L: LinearSolver> Rodas<L> {
    /// An integrator for systems of dimension `n` using the linear solver `lin`.
    pub fn new(n: usize, opts: Options, lin: L) -> Self {
        let tab = opts.method;
        let NonAutonomous { stage_time, theta } = NonAutonomous::of(tab);
        Rodas {
            opts,
            stats: Stats::default(),
            lin,
            h: opts.h_init,
            h_acc: opts.h_init,
            err_acc: 1.0,
            dy1: vec![0.0; n],
            dy: vec![0.0; n],
            k: vec![vec![0.0; n]; tab.a.len()],
            ynew: vec![0.0; n],
            yold: vec![0.0; n],
            rows: vec![vec![0.0; n]; tab.dense.len()],
            ft: vec![0.0; n],
            stage_time,
            theta,
        }
    }

    /// The cost counters so far.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// The linear solver.
    pub fn linear_solver(&self) -> &L {
        &self.lin
    }

    /// The options in use.
    pub fn options(&self) -> &Options {
        &self.opts
    }

    /// The step size the next step will try.
    pub fn next_step(&self) -> f64 {
        self.h
    }

    /// Integrate `sys` from `*t` to exactly `t_end`, updating `*t` and `y`, calling
    /// `on_step` after every accepted step. Returns early with [`Flow::Stop`] when the
    /// observer asks for it. The step size carries over between calls.
    pub fn integrate<S, F>(
        &mut self,
        sys: &S,
        t: &mut f64,
        y: &mut [f64],
        t_end: f64,
        mut on_step: F,
    ) -> Result<Flow, SolveError>
    where
        S: OdeSystem,
        F: FnMut(&DenseStep<'_>) -> Flow,
    {
        debug_assert_eq!(y.len(), sys.dim());
        let tab = self.opts.method;
        let mut fresh = true; // f(y) and J(y) must be (re)computed
        let mut rejected_last = false;
        let mut singular_tries = 0;
        let mut attempts = 0u64;
        while *t < t_end {
            attempts += 1;
            if attempts > self.opts.max_steps {
                return Err(SolveError::TooManySteps {
                    t: *t,
                    max_steps: self.opts.max_steps,
                });
            }
            let proposal = self.h.min(self.opts.h_max);
            let mut h = proposal;
            let mut last = false;
            if *t + 1.0001 * h >= t_end {
                h = t_end - *t;
                last = true;
            }
            if h <= 1e-14 * t.abs().max(1.0) {
                return Err(SolveError::StepTooSmall { t: *t, h });
            }
            if fresh {
                sys.rhs_at(*t, y, &mut self.dy1);
                if sys.time_dependent() {
                    sys.dfdt(*t, y, &mut self.ft);
                }
                sys.jacobian(y, self.lin.jacobian_mut());
                self.stats.rhs_evals += 1;
                self.stats.jacobian_evals += 1;
                fresh = false;
            }
            self.stats.factorizations += 1;
            if self.lin.factor(1.0 / (h * tab.gamma)).is_err() {
                singular_tries += 1;
                if singular_tries >= 5 {
                    return Err(SolveError::Singular { t: *t });
                }
                self.h = 0.5 * h;
                rejected_last = true;
                continue;
            }
            let err = self.stages(sys, *t, y, h);
            if !err.is_finite() {
                // A stage left the finite range: retry with a much smaller step.
                self.stats.rejected += 1;
                self.h = 0.1 * h;
                rejected_last = true;
                continue;
            }
            let mut fac = (root(err, tab.order) / SAFE).clamp(FAC_MIN, FAC_MAX);
            if err > 1.0 {
                self.stats.rejected += 1;
                self.h = h / fac;
                rejected_last = true;
                continue;
            }
            self.stats.steps += 1;
            if self.stats.steps > 1 {
                // Gustafsson's predictive controller.
                let gus = (self.h_acc / h) * root(err * err / self.err_acc, tab.order) / SAFE;
                fac = fac.max(gus.clamp(FAC_MIN, FAC_MAX));
            }
            self.h_acc = h;
            self.err_acc = err.max(1e-2);
            let mut h_new = h / fac;
            if rejected_last {
                h_new = h_new.min(h);
            }
            rejected_last = false;
            singular_tries = 0;
            self.dense_rows();
            self.yold.copy_from_slice(y);
            y.copy_from_slice(&self.ynew);
            let t0 = *t;
            *t = if last { t_end } else { t0 + h };
            // A step clipped to land on t_end says little about the natural step: keep
            // the controller's earlier proposal if it was larger.
            self.h = if last { h_new.max(proposal) } else { h_new };
            fresh = true;
            if y.iter().any(|v| !v.is_finite()) {
                return Err(SolveError::NotFinite { t: *t });
            }
            let step = DenseStep {
                t0,
                t1: *t,
                y0: &self.yold,
                y1: y,
                rows: &self.rows,
            };
            if on_step(&step) == Flow::Stop {
                return Ok(Flow::Stop);
            }
        }
        Ok(Flow::Continue)
    }

    /// One step of size `h` from `y` at time `t` (for messages), taken whatever its error estimate (no step-size
    /// control): replaying an adaptive integration's step sequence from a perturbed start
    /// makes the end state a smooth function of the start, which is what finite
    /// differences of the flow (monodromy matrices, shooting) need. Returns the step's
    /// scaled error estimate.
    pub fn step_fixed<S: OdeSystem>(
        &mut self,
        sys: &S,
        t: f64,
        y: &mut [f64],
        h: f64,
    ) -> Result<f64, SolveError> {
        let tab = self.opts.method;
        sys.rhs_at(t, y, &mut self.dy1);
        if sys.time_dependent() {
            sys.dfdt(t, y, &mut self.ft);
        }
        sys.jacobian(y, self.lin.jacobian_mut());
        self.stats.rhs_evals += 1;
        self.stats.jacobian_evals += 1;
        self.stats.factorizations += 1;
        if self.lin.factor(1.0 / (h * tab.gamma)).is_err() {
            return Err(SolveError::Singular { t });
        }
        let err = self.stages(sys, t, y, h);
        self.stats.steps += 1;
        y.copy_from_slice(&self.ynew);
        if y.iter().any(|v| !v.is_finite()) {
            return Err(SolveError::NotFinite { t: t + h });
        }
        Ok(err)
    }

    /// Compute the stages for step `h` from `y` at `t` (with `dy1 = f(t, y)`, `ft =
    /// df/dt` for a time-dependent system, and the factored iteration matrix); leave the
    /// new solution in `ynew` and return the scaled RMS error.
    fn stages<S: OdeSystem>(&mut self, sys: &S, t: f64, y: &[f64], h: f64) -> f64 {
        let tab = self.opts.method;
        let n = y.len();
        let hinv = 1.0 / h;
        let stages = tab.a.len();
        let timed = sys.time_dependent();
        for s in 0..stages {
            let (done, rest) = self.k.split_at_mut(s);
            let ks = &mut rest[0];
            if s == 0 {
                ks.copy_from_slice(&self.dy1);
            } else {
                let (a, c) = (tab.a[s], tab.c[s]);
                for i in 0..n {
                    let mut u = y[i];
                    for (aj, kj) in a.iter().zip(done.iter()) {
                        u += aj * kj[i];
                    }
                    self.ynew[i] = u;
                }
                sys.rhs_at(t + self.stage_time[s] * h, &self.ynew, &mut self.dy);
                for i in 0..n {
                    let mut acc = 0.0;
                    for (cj, kj) in c.iter().zip(done.iter()) {
                        acc += cj * kj[i];
                    }
                    ks[i] = self.dy[i] + hinv * acc;
                }
            }
            if timed {
                let f = h * self.theta[s];
                for (k, ft) in ks.iter_mut().zip(&self.ft) {
                    *k += f * ft;
                }
            }
            self.lin.solve(ks);
        }
        self.stats.rhs_evals += stages as u64 - 1;
        self.stats.solves += stages as u64;
        // ynew holds the last stage's input; the last increment is the error estimate.
        let err_k = &self.k[stages - 1];
        let mut sum = 0.0;
        for i in 0..n {
            self.ynew[i] += err_k[i];
            let sk = self.opts.atol + self.opts.rtol * y[i].abs().max(self.ynew[i].abs());
            let e = err_k[i] / sk;
            sum += e * e;
        }
        (sum / n as f64).sqrt()
    }

    fn dense_rows(&mut self) {
        let tab = self.opts.method;
        for (row, coef) in self.rows.iter_mut().zip(tab.dense) {
            row.fill(0.0);
            for (cj, kj) in coef.iter().zip(&self.k) {
                if *cj != 0.0 {
                    for (r, k) in row.iter_mut().zip(kj) {
                        *r += cj * k;
                    }
                }
            }
        }
    }
}
