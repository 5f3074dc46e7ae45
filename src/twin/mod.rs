//! A person's twin (docs/twin.md): a person's own record read and checked ([`record`]; on
//! the 5-minute grid, [`import`]), and a UVA/Padova patient fitted to it ([`fit`]): the
//! identified parameters and the patient they make ([`parameters`]), the prior from a shipped
//! population ([`population`]), the record's inputs replayed on a twin ([`replay`]), the
//! ensemble sampler ([`sampler`]), the files a fit writes ([`fit_output`]), the credible
//! bands of a run on a twin's draws ([`bands`]), and a simulated patient's trace as a record
//! ([`from_run`]).

pub mod bands;
pub mod fit;
pub mod fit_output;
pub mod from_run;
pub mod import;
pub mod parameters;
pub mod population;
pub mod record;
pub mod replay;
pub mod sampler;
#[cfg(test)]
pub mod synthetic;
