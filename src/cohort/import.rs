//! `trial cohort import`: the authors' population (MAT v5 `YmSbjt`, `Weights`, `TDIRlist`, or
//! their CSV extract) into our cohort layout. The fixed Hovorka constants in the file must
//! equal the plant's, since our plant does not let them vary per patient.

use super::{OhsuPhysiology, Physiology, VirtualPatient, mat, therapy};
use crate::csv_input::CsvFile;
use crate::error::InputError;
use crate::plant::OhsuParams;
use std::path::Path;

/// Row names of `YmSbjt`, in file order (the population README).
pub(crate) const YMSBJT_ROWS: [&str; 15] = [
    "F01", "VG", "k12", "AG", "tmaxG", "EGP0", "tmaxI", "ke", "VI", "ka1", "ka2", "ka3", "Sf1",
    "Sf2", "Sf3",
];
/// Columns of the authors' CSV extract carrying the same 15 parameters.
const AUTHOR_CSV_PARAMS: [&str; 15] = [
    "Fc01_mmol_per_kg_min",
    "VdG_L_per_kg",
    "k12_per_min",
    "Ag",
    "tmaxG_min",
    "EGP0_mmol_per_kg_min",
    "tmaxI_min",
    "Ke_per_min",
    "VdI_L_per_kg",
    "ka1_per_min",
    "ka2_per_min",
    "ka3_per_min",
    "Sf1_per_min_per_mU_L",
    "Sf2_per_min_per_mU_L",
    "Sf3_per_mU_L",
];

/// Imports a `.mat` or CSV population file. Patient ids are `prefix` + 1-based index (3 digits).
pub fn import(path: &Path, prefix: &str) -> Result<Vec<VirtualPatient>, InputError> {
    let is_mat = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mat"));
    if is_mat {
        import_mat(path, prefix)
    } else {
        import_csv(path, prefix)
    }
}

/// The plant's fixed constants in `YmSbjt` order.
fn fixed_constants() -> [f64; 12] {
    let p = OhsuParams::from_physiology(&OhsuPhysiology {
        weight_kg: 1.0,
        sf1_per_min_per_mu_l: 1.0,
        sf2_per_min_per_mu_l: 1.0,
        sf3_per_mu_l: 1.0,
    });
    [
        p.f01,
        p.vg,
        p.k12,
        p.ag,
        p.tmax_g_min,
        p.egp0,
        p.tmax_i_min,
        p.ke,
        p.vi,
        p.ka1,
        p.ka2,
        p.ka3,
    ]
}

/// Builds one patient from the 15 parameters, a weight and an optional TDIR.
fn patient(
    id: String,
    params: &[f64; 15],
    weight_kg: f64,
    tdir: Option<f64>,
) -> Result<VirtualPatient, (String, String)> {
    for (k, (&v, expected)) in params.iter().zip(fixed_constants()).enumerate() {
        if (v - expected).abs() > 1e-9 * expected.abs() {
            return Err((
                YMSBJT_ROWS[k].to_string(),
                format!(
                    "patient {id}: {v} differs from the plant's fixed value {expected}; per-patient values of this parameter are not supported"
                ),
            ));
        }
    }
    let physiology = OhsuPhysiology {
        weight_kg,
        sf1_per_min_per_mu_l: params[12],
        sf2_per_min_per_mu_l: params[13],
        sf3_per_mu_l: params[14],
    };
    let positive = [
        ("weight", weight_kg),
        ("Sf1", params[12]),
        ("Sf2", params[13]),
        ("Sf3", params[14]),
    ];
    if let Some((name, v)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        return Err((
            name.to_string(),
            format!("patient {id}: must be > 0, got {v}"),
        ));
    }
    let therapy = therapy::complete(&physiology, [tdir, None, None, None])
        .map_err(|e| ("Sf1".to_string(), format!("patient {id}: {e}")))?;
    Ok(VirtualPatient {
        id,
        physiology: Physiology::Ohsu(physiology),
        therapy,
    })
}

fn import_mat(path: &Path, prefix: &str) -> Result<Vec<VirtualPatient>, InputError> {
    let bytes = crate::input_file::read(path, "(file)", crate::input_file::Accept::RegularFile)?;
    let vars = mat::read(&bytes).map_err(|e| InputError::new(path, e.variable, e.message))?;
    let get = |name: &str| {
        vars.get(name).ok_or_else(|| {
            let have: Vec<&str> = vars.keys().map(String::as_str).collect();
            InputError::new(
                path,
                name,
                format!("variable is missing (file has: {})", have.join(", ")),
            )
        })
    };
    let ym = get("YmSbjt")?;
    let weights = get("Weights")?;
    let tdir = vars.get("TDIRlist");
    if ym.rows != 15 {
        return Err(InputError::new(
            path,
            "YmSbjt",
            format!("expected 15 rows, found {}", ym.rows),
        ));
    }
    let n = ym.cols;
    if weights.len() != n {
        return Err(InputError::new(
            path,
            "Weights",
            format!("{} weights for {n} patients", weights.len()),
        ));
    }
    if let Some(t) = tdir
        && t.len() != n
    {
        return Err(InputError::new(
            path,
            "TDIRlist",
            format!("{} values for {n} patients", t.len()),
        ));
    }
    (0..n)
        .map(|c| {
            let params: [f64; 15] = std::array::from_fn(|r| ym.get(r, c));
            patient(
                format!("{prefix}{:03}", c + 1),
                &params,
                weights.data[c],
                tdir.map(|t| t.data[c]),
            )
            .map_err(|(field, msg)| {
                // The weight is its own variable of the file; the rest are YmSbjt's rows.
                let variable = match field.as_str() {
                    "weight" => "Weights".to_string(),
                    f => format!("YmSbjt/{f}"),
                };
                InputError::new(path, variable, msg)
            })
        })
        .collect()
}

fn import_csv(path: &Path, prefix: &str) -> Result<Vec<VirtualPatient>, InputError> {
    let csv = CsvFile::read(path)?;
    if csv.column(super::ID_COLUMN).is_some() {
        // Already our layout.
        return super::load(path);
    }
    let cols = csv.require_all(&AUTHOR_CSV_PARAMS)?;
    let weight_col = csv.require("weight_kg")?;
    let tdir_col = csv.column("TDIR_U_per_day");
    csv.rows
        .iter()
        .enumerate()
        .map(|(i, row)| {
            let mut params = [0.0; 15];
            for (k, &c) in cols.iter().enumerate() {
                params[k] = csv.f64_at(row, c)?;
            }
            let weight = csv.f64_at(row, weight_col)?;
            let tdir = match tdir_col {
                Some(c) => csv.optional_f64_at(row, c)?,
                None => None,
            };
            patient(format!("{prefix}{:03}", i + 1), &params, weight, tdir).map_err(
                |(field, msg)| {
                    let col = YMSBJT_ROWS
                        .iter()
                        .position(|r| *r == field)
                        .map_or("weight_kg", |k| AUTHOR_CSV_PARAMS[k]);
                    InputError::new(path, col, msg).at_line(row.line)
                },
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cohort::mat::write as mat_file;

    fn params_for(sf: [f64; 3]) -> Vec<f64> {
        let mut v = fixed_constants().to_vec();
        v.extend(sf);
        v
    }

    #[test]
    fn imports_a_mat_fixture_and_derives_therapy() {
        let mut ym = params_for([0.002, 0.0003, 0.02]);
        ym.extend(params_for([0.0025, 0.0004, 0.025]));
        let bytes = mat_file(
            &[("YmSbjt", 15, 2, &ym), ("Weights", 1, 2, &[70.0, 80.0])],
            true,
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("pop.mat");
        std::fs::write(&path, bytes).unwrap();
        let pts = import(&path, "x").unwrap();
        assert_eq!(pts.len(), 2);
        assert_eq!(pts[1].id, "x002");
        assert_eq!(pts[1].physiology.weight_kg(), 80.0);
        let tdir = therapy::tdir_u_per_day(pts[0].physiology.ohsu().unwrap()).unwrap();
        assert_eq!(pts[0].therapy.tdir_u_per_day, tdir);
    }

    /// Regression: a bad weight was reported as `YmSbjt/weight`, a variable the file does
    /// not have; it is the `Weights` variable.
    #[test]
    fn a_bad_weight_names_the_weights_variable() {
        let ym = params_for([0.002, 0.0003, 0.02]);
        let bytes = mat_file(&[("YmSbjt", 15, 1, &ym), ("Weights", 1, 1, &[-70.0])], true);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("pop.mat");
        std::fs::write(&path, bytes).unwrap();
        let e = import(&path, "x").unwrap_err();
        assert_eq!(e.field, "Weights", "{e}");
        assert!(e.message.contains("must be > 0"), "{e}");
    }

    #[test]
    fn a_patient_with_other_fixed_constants_is_refused() {
        let mut ym = params_for([0.002, 0.0003, 0.02]);
        ym[4] = 55.0; // tmaxG
        let bytes = mat_file(&[("YmSbjt", 15, 1, &ym), ("Weights", 1, 1, &[70.0])], false);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("pop.mat");
        std::fs::write(&path, bytes).unwrap();
        let e = import(&path, "x").unwrap_err();
        assert_eq!(e.field, "YmSbjt/tmaxG");
    }

    /// Acceptance: the authors' 99 patients, TDIR recomputed from their parameters, match the
    /// file's TDIRlist within 0.01 U/day. Reads ../shared; skips visibly if it is absent.
    #[test]
    fn authors_population_tdir_matches_within_0_01() {
        let Some(path) = crate::shared_inputs::shared_input(
            "ohsu_t1d_vpp/SingleHormone_VPP_create_2019.mat",
            "authors_population_tdir_matches_within_0_01",
        ) else {
            return;
        };
        let pts = import(&path, "vpp").unwrap();
        assert_eq!(pts.len(), 99);
        let worst = pts
            .iter()
            .map(|p| {
                (therapy::tdir_u_per_day(p.physiology.ohsu().unwrap()).unwrap()
                    - p.therapy.tdir_u_per_day)
                    .abs()
            })
            .fold(0.0, f64::max);
        assert!(worst < 0.01, "worst TDIR difference {worst} U/day");
    }

    #[test]
    fn authors_csv_extract_imports_like_their_mat_file() {
        let Some(dir) = crate::shared_inputs::shared_input(
            "ohsu_t1d_vpp",
            "authors_csv_extract_imports_like_their_mat_file",
        ) else {
            return;
        };
        let mat = import(&dir.join("SingleHormone_VPP_create_2019.mat"), "vpp").unwrap();
        let csv = import(&dir.join("SingleHormone_VPP_create_2019.csv"), "vpp").unwrap();
        assert_eq!(mat.len(), csv.len());
        for (a, b) in mat.iter().zip(&csv) {
            assert_eq!(a.id, b.id);
            assert!(
                (a.physiology.ohsu().unwrap().sf1_per_min_per_mu_l
                    - b.physiology.ohsu().unwrap().sf1_per_min_per_mu_l)
                    .abs()
                    < 1e-15
            );
            assert!((a.physiology.weight_kg() - b.physiology.weight_kg()).abs() < 1e-9);
            assert!((a.therapy.tdir_u_per_day - b.therapy.tdir_u_per_day).abs() < 1e-9);
        }
    }
}
