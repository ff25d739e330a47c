//! What runs and studies draw and read back: the charts of a study ([`figures`]) and the
//! curves of a run's trace ([`curves`]).

pub mod curves;
pub mod figures;
