//! Time integration: the explicit RK4 and its stability limit, and the model packaged for
//! SUNDIALS' CVODE and IDA.

pub mod implicit;
pub mod rk4;
pub mod stability;
pub mod stochastic;
