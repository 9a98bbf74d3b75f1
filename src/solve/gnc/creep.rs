//! The audits of a creeping start (decisions 40 and 43): a warm phase or a TLS phase that is still going
//! long after most end has usually accepted a false closure that the odometry fits; the estimate is
//! audited there ([`audit::lone_suspect`]) and the closure that stands out alone is dropped.

use super::{Gnc, Phase};
use crate::graph::Values;
use crate::solve::audit::{self, Suspect};
use crate::solve::driver::Linearization;
use crate::solve::robust;

/// A warm phase still going after this many steps, whose last step lowered its cost by less than
/// [`CREEP_DECREASE`], is creeping: `--robust auto` then audits its estimate
/// ([`audit::lone_suspect`]) and goes on without the closure that stands out alone, if one does.
/// Measured on the 216 warm phases of the 108 corrupted files of seeds 1–18: most end in 4–10 steps
/// and all of those that end in the right basin within 21; on city10000 with 10 % false closures,
/// seed 7, where both starts accept a false closure that the odometry fits, they crept for 28 and 33
/// steps of 0.2–0.8 % each.
pub const CREEP_ITERATIONS: usize = 12;

/// The relative decrease below which a long warm phase's step is creeping: ten times the warm phase's
/// own stopping tolerance. Warm phases that are still converging fast at their twelfth step (city10000
/// with half its closures false, seeds 2 and 5: 4 % and 6 %) are not audited, since the audit's
/// marginals cost about a third of a clean solve there.
pub const CREEP_DECREASE: f64 = 1e-2;

/// A TLS phase (the μ schedule and the frozen weights after it) still going after this many
/// linearizations is creeping: `--robust auto` audits its estimate ([`audit::lone_suspect`]) and,
/// when one closure stands out alone, drops it and goes back to the warm phase from where it stands.
/// Measured on the first rounds of the 108 corrupted files of seeds 1–18 (216 starts): 203 ended their
/// TLS phase within 3 linearizations, 212 within 6 and the losing start of M3500 50 % seed 13 after 8;
/// the four starts that accepted a false closure the odometry fits (city10000 50 %, seeds 7 and 16) took
/// 19–83, the bend growing as each reclassification rejected more true closures, and the audit at the end
/// found it at 3 000–7 700 times the closures' spread.
pub const TLS_CREEP_ITERATIONS: usize = 8;

/// How many closures one start's creeping audits may drop.
const MAX_DROPPED: usize = 3;

impl Gnc<'_> {
    /// The closures a creeping warm phase's audit dropped.
    pub fn take_dropped(&mut self) -> Vec<Suspect> {
        std::mem::take(&mut self.dropped)
    }

    /// After a warm phase's [`CREEP_ITERATIONS`]-th step, if that step crept ([`CREEP_DECREASE`]), audit
    /// the estimate and drop the closure that stands out alone. Whether one was dropped. The audit's marginals come from a
    /// system of its own over the factors the solve keeps, counted as one factorization of the run's
    /// work.
    pub(super) fn audit_creeping(&mut self, lin: &mut Linearization, values: &Values) -> bool {
        let Some(round) = self.audit_round else {
            return false;
        };
        if self.warm_iterations == CREEP_ITERATIONS {
            self.creep_from = lin.cost(values);
        }
        if self.warm_iterations != CREEP_ITERATIONS + 1
            || lin.cost(values) < (1.0 - CREEP_DECREASE) * self.creep_from
        {
            return false;
        }
        self.drop_lone_suspect(lin, values, round)
    }

    /// A TLS phase still going after [`TLS_CREEP_ITERATIONS`] has built a bend the frozen weights hold
    /// (true closures that contradict it rejected): audit it, and when one closure stands out alone, drop
    /// it and go back to the warm phase from here, whose kernel lets the rejected closures pull the bend
    /// out. Whether one was dropped.
    pub(super) fn audit_creeping_tls(&mut self, lin: &mut Linearization, values: &Values) -> bool {
        let Some(round) = self.audit_round else {
            return false;
        };
        self.tls_iterations += 1;
        if self.tls_iterations != TLS_CREEP_ITERATIONS + 1 || self.dropped.len() >= MAX_DROPPED {
            return false;
        }
        // The weights the audit judges are the ones the last step was made with.
        if !self.drop_lone_suspect(lin, values, round) {
            return false;
        }
        self.earlier_iterations += self.warm_iterations + self.tls_iterations - 1;
        self.phase = Phase::Warm;
        self.loss = self.options.loss;
        (self.mu, self.then_tls, self.reclassified) = (f64::NAN, false, 0);
        (self.warm_iterations, self.tls_iterations) = (1, 0);
        self.last_ratios.clear();
        lin.weights.warm = Some(self.warm_kernel);
        true
    }

    /// Audit `values` over the factors the solve keeps and drop the closure that stands out alone
    /// ([`audit::lone_suspect`]), if one does; every other factor weighs 1 again. Whether one was
    /// dropped.
    fn drop_lone_suspect(
        &mut self,
        lin: &mut Linearization,
        values: &Values,
        round: usize,
    ) -> bool {
        let robust = &lin.options.robust;
        let Some(mut weights) = robust::final_weights(lin.problem, robust, &lin.weights, values)
        else {
            return false;
        };
        // The marginals of the pattern the solve factorizes: the factors it pruned weigh next to
        // nothing, and with half the closures false their fill would cost many factorizations.
        for (k, w) in weights.iter_mut().enumerate() {
            if !lin.sys.is_active(k) {
                *w = 0.0;
            }
        }
        self.work += lin.solver.factor_len().max(1) as f64;
        // From the solve's own system (this runs before the iteration's linearization, which refills it).
        let iteration = self.earlier_iterations + self.warm_iterations + self.tls_iterations - 1;
        let found = audit::lone_suspect(
            lin.problem,
            values,
            &weights,
            robust,
            (round, iteration),
            Some(&mut lin.sys),
        );
        let Ok(Some(suspect)) = found else {
            return false;
        };
        self.dropped.push(suspect);
        let mut w = vec![1.0; lin.problem.factors.len()];
        self.drop_into(&mut w);
        lin.weights.gnc = w;
        true
    }

    /// The dropped closures weigh 0.
    pub(super) fn drop_into(&self, w: &mut [f64]) {
        for s in &self.dropped {
            w[s.factor] = 0.0;
        }
    }
}
