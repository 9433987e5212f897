//! The local search that finishes a stalled run: Levenberg–Marquardt (the `levenberg-marquardt`
//! crate, MINPACK's algorithm) on the thesis' own residual, the 12 entries of `T_wanted − T(θ)`
//! (rotation, and translation in centimetres), whose norm is the fitness. The Jacobian is by
//! central differences of the same forward kinematics. The result is clamped to the joint ranges
//! and kept only if its fitness is better than the start's.

use kokone_model::{Leg, LegJoints};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{Matrix3, Vector3};
use nalgebra_lm::storage::Owned;
use nalgebra_lm::{Matrix, SVector, U6, U12};

use crate::{GENES, fitness};

struct Residual<'a> {
    leg: &'a Leg,
    wanted_r: &'a Matrix3<f64>,
    wanted_p_cm: &'a Vector3<f64>,
    q: SVector<f64, 6>,
}

impl Residual<'_> {
    fn at(&self, q: &LegJoints) -> SVector<f64, 12> {
        let (r, p) = self.leg.foot_in_hip_dh(q);
        SVector::<f64, 12>::from_fn(|i, _| match i {
            0..9 => self.wanted_r[(i % 3, i / 3)] - r[(i % 3, i / 3)],
            _ => self.wanted_p_cm[i - 9] - p[i - 9] * 100.0,
        })
    }

    fn joints(&self) -> LegJoints {
        std::array::from_fn(|g| self.q[g])
    }
}

impl LeastSquaresProblem<f64, U12, U6> for Residual<'_> {
    type ResidualStorage = Owned<f64, U12>;
    type JacobianStorage = Owned<f64, U12, U6>;
    type ParameterStorage = Owned<f64, U6>;

    fn set_params(&mut self, q: &SVector<f64, 6>) {
        self.q = *q;
    }

    fn params(&self) -> SVector<f64, 6> {
        self.q
    }

    fn residuals(&self) -> Option<SVector<f64, 12>> {
        Some(self.at(&self.joints())).filter(|r| r.iter().all(|v| v.is_finite()))
    }

    fn jacobian(&self) -> Option<Matrix<f64, U12, U6, Owned<f64, U12, U6>>> {
        const H_RAD: f64 = 1e-6;
        let q = self.joints();
        let mut jacobian = Matrix::<f64, U12, U6, Owned<f64, U12, U6>>::zeros();
        for g in 0..GENES {
            let (mut plus, mut minus) = (q, q);
            plus[g] += H_RAD;
            minus[g] -= H_RAD;
            let column = (self.at(&plus) - self.at(&minus)) / (2.0 * H_RAD);
            jacobian.set_column(g, &column);
        }
        Some(jacobian)
    }
}

/// Polishes `start`; returns the polished joints and their fitness if better than `start_fitness`.
pub(crate) fn polish(
    leg: &Leg,
    wanted_r: &Matrix3<f64>,
    wanted_p_cm: &Vector3<f64>,
    start: &LegJoints,
    start_fitness: f64,
) -> Option<(LegJoints, f64)> {
    let problem = Residual { leg, wanted_r, wanted_p_cm, q: SVector::<f64, 6>::from_fn(|g, _| start[g]) };
    let (solved, _report) = LevenbergMarquardt::new().with_patience(20).minimize(problem);
    let q: LegJoints = std::array::from_fn(|g| solved.q[g].clamp(leg.joints[g].min_rad, leg.joints[g].max_rad));
    let f = fitness(wanted_r, wanted_p_cm, leg, &q);
    (f < start_fitness).then_some((q, f))
}
