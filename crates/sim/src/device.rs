//! The closed-loop device's filter behind one object-safe trait, whatever its model size, and
//! the embedding of model-sized matrices into the truth's size.

use dgkf_core::Epoch;
use dgkf_filter::dg15;
use dgkf_filter::kind::ModelVisitor;
use dgkf_filter::model::{ForwardFilter, Model};
use nalgebra::{SMatrix, SVector};

use crate::SimError;

/// The truth's state size: dg9's nine plus the east channel's six (zero without it).
pub(crate) const NT: usize = dg15::N;

/// A model-sized matrix in the top-left corner of a truth-sized one.
pub(crate) fn embed_matrix<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, NT, NT> {
    let mut out = SMatrix::<f64, NT, NT>::zeros();
    out.fixed_view_mut::<N, N>(0, 0).copy_from(m);
    out
}

/// A model-sized vector in the first rows of a truth-sized one.
pub(crate) fn embed_vector<const N: usize>(v: &SVector<f64, N>) -> SVector<f64, NT> {
    let mut out = SVector::<f64, NT>::zeros();
    out.fixed_rows_mut::<N>(0).copy_from(v);
    out
}

/// The closed-loop device's filter, of any model size.
pub(crate) trait Device {
    /// One epoch: the posterior state and sigma (the device's own size).
    fn step(&mut self, e: &Epoch) -> Result<(Vec<f64>, Vec<f64>), SimError>;
    /// The control the next prediction holds (what `process` reads back).
    fn set_last_control(&mut self, u: [f64; 3]);
    /// The device model's A and B u, truth-sized.
    fn system(&self, e: &Epoch) -> (SMatrix<f64, NT, NT>, SVector<f64, NT>);
}

impl<Mo: Model<N, M> + Clone, const N: usize, const M: usize> Device for ForwardFilter<Mo, N, M> {
    fn step(&mut self, e: &Epoch) -> Result<(Vec<f64>, Vec<f64>), SimError> {
        let p = ForwardFilter::step(self, e)?.posterior;
        Ok((p.x.as_slice().to_vec(), p.sigma().as_slice().to_vec()))
    }
    fn set_last_control(&mut self, u: [f64; 3]) {
        ForwardFilter::set_last_control(self, u)
    }
    fn system(&self, e: &Epoch) -> (SMatrix<f64, NT, NT>, SVector<f64, NT>) {
        let m = self.model();
        (
            embed_matrix(&m.system_matrix(e)),
            embed_vector(&m.control(e)),
        )
    }
}

/// Builds the device's filter for the scenario's `device_model` (the one model dispatch).
pub(crate) struct MakeDevice;

impl ModelVisitor for MakeDevice {
    type Output = Box<dyn Device>;
    fn visit<Mo: Model<N, M> + Clone + 'static, const N: usize, const M: usize>(
        self,
        model: &Mo,
    ) -> Box<dyn Device> {
        Box::new(ForwardFilter::new(model, None))
    }
}
