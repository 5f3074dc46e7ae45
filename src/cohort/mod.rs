//! Virtual patients: physiology (what the plant needs) and therapy settings (what a clinic
//! knows), kept apart so that controllers can be given the second and never the first.
//!
//! Cohort CSV columns (`cohorts/README.md`): `patient_id`, physiology `weight_kg`,
//! `sf1_per_min_per_mu_l`, `sf2_per_min_per_mu_l`, `sf3_per_mu_l`; therapy `tdir_u_per_day`,
//! `basal_u_per_h`, `icr_g_per_u`, `cf_mg_dl_per_u` (each optional: a missing column or empty
//! cell is derived by the OHSU rules in [`therapy`]).

pub mod generate;
pub mod import;
pub mod mat;
pub mod summary;
pub mod therapy;
pub mod uva_padova;

use crate::csv_input::{CsvFile, CsvRow};
use crate::error::InputError;
use crate::plant::uva_padova::UvaPadovaParams;
use std::path::Path;

/// What the plant knows of a patient. Never shown to a controller.
#[derive(Clone, Debug, PartialEq)]
pub enum Physiology {
    /// The OHSU (Hovorka) patient: four numbers, the rest shared by everyone.
    Ohsu(OhsuPhysiology),
    /// A UVA/Padova 2008 patient: the whole parameter set ([`uva_padova`]).
    UvaPadova(Box<UvaPadovaParams>),
}

impl Physiology {
    /// The model's name in prose.
    pub fn model_name(&self) -> &'static str {
        match self {
            Physiology::Ohsu(_) => "OHSU",
            Physiology::UvaPadova(_) => "UVA/Padova",
        }
    }

    /// The scenario settings this patient's plant model cannot take.
    pub fn scenario_refusals(&self) -> &'static [crate::plant::Refusal] {
        match self {
            Physiology::Ohsu(_) => &[],
            Physiology::UvaPadova(_) => crate::plant::uva_padova::SCENARIO_REFUSALS,
        }
    }

    pub fn weight_kg(&self) -> f64 {
        match self {
            Physiology::Ohsu(p) => p.weight_kg,
            Physiology::UvaPadova(p) => p.bw_kg,
        }
    }

    /// The OHSU parameters, if this is an OHSU patient.
    pub fn ohsu(&self) -> Option<&OhsuPhysiology> {
        match self {
            Physiology::Ohsu(p) => Some(p),
            Physiology::UvaPadova(_) => None,
        }
    }

    /// The model's name, as scenarios and reports give it.
    pub fn model(&self) -> &'static str {
        match self {
            Physiology::Ohsu(_) => "ohsu",
            Physiology::UvaPadova(_) => "uva_padova",
        }
    }
}

/// An OHSU patient's own parameters: the plant's type, which a cohort holds.
pub use crate::plant::ohsu::OhsuPhysiology;

/// What a clinic knows of a patient: the settings a pump would be programmed with.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Therapy {
    /// Total daily insulin requirement, U/day.
    pub tdir_u_per_day: f64,
    /// Basal rate, U/h.
    pub basal_u_per_h: f64,
    /// Insulin-to-carbohydrate ratio, g/U.
    pub icr_g_per_u: f64,
    /// Correction factor, mg/dL per U.
    pub cf_mg_dl_per_u: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct VirtualPatient {
    pub id: String,
    pub physiology: Physiology,
    pub therapy: Therapy,
}

pub(crate) const ID_COLUMN: &str = "patient_id";
pub(crate) const PHYSIOLOGY_COLUMNS: [&str; 4] = [
    "weight_kg",
    "sf1_per_min_per_mu_l",
    "sf2_per_min_per_mu_l",
    "sf3_per_mu_l",
];
pub(crate) const THERAPY_COLUMNS: [&str; 4] = [
    "tdir_u_per_day",
    "basal_u_per_h",
    "icr_g_per_u",
    "cf_mg_dl_per_u",
];

/// Loads a cohort CSV, deriving any therapy setting it does not give.
/// Body weights a cohort row may have, kg: beyond them the per-kg model's doses mean nothing.
pub(crate) const MIN_WEIGHT_KG: f64 = 10.0;
pub(crate) const MAX_WEIGHT_KG: f64 = 400.0;

pub fn load(path: &Path) -> Result<Vec<VirtualPatient>, InputError> {
    let csv = CsvFile::read(path)?;
    if csv.column(uva_padova::MARKER_COLUMN).is_some() {
        return uva_padova::load(path, &csv);
    }
    let mut known = vec![ID_COLUMN];
    known.extend(PHYSIOLOGY_COLUMNS);
    known.extend(THERAPY_COLUMNS);
    csv.deny_unknown_columns(&known)?;
    let id_col = csv.require(ID_COLUMN)?;
    let phys_cols = csv.require_all(&PHYSIOLOGY_COLUMNS)?;
    let therapy_cols: Vec<Option<usize>> = THERAPY_COLUMNS.iter().map(|c| csv.column(c)).collect();
    let mut patients: Vec<VirtualPatient> = Vec::with_capacity(csv.rows.len());
    for row in &csv.rows {
        let id = row_id(&csv, row, id_col, &patients)?;
        let weight_kg = row_weight_kg(&csv, row, phys_cols[0])?;
        let physiology = OhsuPhysiology {
            weight_kg,
            sf1_per_min_per_mu_l: csv.positive_at(row, phys_cols[1])?,
            sf2_per_min_per_mu_l: csv.positive_at(row, phys_cols[2])?,
            sf3_per_mu_l: csv.positive_at(row, phys_cols[3])?,
        };
        let given = row_therapy(&csv, row, &therapy_cols)?;
        let therapy = therapy::complete(&physiology, given).map_err(|e| {
            InputError::new(path, "sf1_per_min_per_mu_l", e.to_string()).at_line(row.line)
        })?;
        patients.push(VirtualPatient {
            id,
            physiology: Physiology::Ohsu(physiology),
            therapy,
        });
    }
    check_not_empty(path, &patients)?;
    Ok(patients)
}

/// A row's patient id: non-empty, no spaces or commas, not seen before.
fn row_id(
    csv: &CsvFile,
    row: &CsvRow,
    col: usize,
    before: &[VirtualPatient],
) -> Result<String, InputError> {
    let id = row.fields[col].clone();
    if id.is_empty() || id.contains(',') || id.chars().any(char::is_whitespace) {
        return Err(csv.error(
            row,
            col,
            format!(
                "`{}` is not a valid patient id (non-empty, no spaces or commas)",
                crate::error::quoted(&id)
            ),
        ));
    }
    if before.iter().any(|p| p.id == id) {
        return Err(csv.error(row, col, format!("patient id `{id}` appears twice")));
    }
    Ok(id)
}

/// A row's body weight, within [`MIN_WEIGHT_KG`, `MAX_WEIGHT_KG`].
fn row_weight_kg(csv: &CsvFile, row: &CsvRow, col: usize) -> Result<f64, InputError> {
    let weight_kg = csv.positive_at(row, col)?;
    if !(MIN_WEIGHT_KG..=MAX_WEIGHT_KG).contains(&weight_kg) {
        return Err(csv.error(
            row,
            col,
            format!(
                "{weight_kg} kg is outside the [{MIN_WEIGHT_KG}, {MAX_WEIGHT_KG}] kg of a \
                 person (the model is per kg: an implausible weight gives implausible doses)"
            ),
        ));
    }
    Ok(weight_kg)
}

/// The therapy settings a row gives (columns in [`THERAPY_COLUMNS`] order; each > 0).
fn row_therapy(
    csv: &CsvFile,
    row: &CsvRow,
    cols: &[Option<usize>],
) -> Result<[Option<f64>; 4], InputError> {
    let mut given = [None; 4];
    for (k, col) in cols.iter().enumerate() {
        if let Some(c) = *col {
            given[k] = csv.optional_f64_at(row, c)?;
            if let Some(v) = given[k]
                && v <= 0.0
            {
                return Err(csv.error(row, c, format!("must be > 0, got {v}")));
            }
        }
    }
    Ok(given)
}

/// A cohort must have patients.
fn check_not_empty(path: &Path, patients: &[VirtualPatient]) -> Result<(), InputError> {
    if patients.is_empty() {
        return Err(InputError::new(
            path,
            "(records)",
            "the cohort has no patients",
        ));
    }
    Ok(())
}

/// Writes a cohort CSV with every column (therapy included), rows in the given order. The
/// OHSU layout; a UVA/Padova cohort is written in its own ([`uva_padova::write_csv`]).
pub fn write_csv(patients: &[VirtualPatient], out: &Path) -> std::io::Result<()> {
    if patients
        .iter()
        .all(|p| matches!(p.physiology, Physiology::UvaPadova(_)))
        && !patients.is_empty()
    {
        return uva_padova::write_csv(patients, out);
    }
    let mut text = String::new();
    let mut header = vec![ID_COLUMN];
    header.extend(PHYSIOLOGY_COLUMNS);
    header.extend(THERAPY_COLUMNS);
    text.push_str(&header.join(","));
    text.push('\n');
    for p in patients {
        let Physiology::Ohsu(ph) = &p.physiology else {
            return Err(std::io::Error::other(format!(
                "patient {} is not an OHSU patient: one cohort has one model",
                p.id
            )));
        };
        let th = &p.therapy;
        let values = [
            ph.weight_kg,
            ph.sf1_per_min_per_mu_l,
            ph.sf2_per_min_per_mu_l,
            ph.sf3_per_mu_l,
            th.tdir_u_per_day,
            th.basal_u_per_h,
            th.icr_g_per_u,
            th.cf_mg_dl_per_u,
        ];
        text.push_str(&p.id);
        for v in values {
            text.push(',');
            text.push_str(&v.to_string());
        }
        text.push('\n');
    }
    crate::atomic::write(out, text.as_bytes())
}
