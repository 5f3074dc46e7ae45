//! A person's twin (docs/twin.md). Built so far: reading a person's own record
//! ([`record`]: the plain layout, mg/dL or mmol/L, offsets, gaps and duplicates reported)
//! and its normalised form on the 5-minute grid ([`import`], `trial twin import`). Fitting a
//! virtual patient to the record, sampling its posterior and replaying the record under
//! other arms are not built yet.

pub mod import;
pub mod record;
