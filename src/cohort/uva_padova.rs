//! UVA/Padova cohorts: a CSV with one row per patient, the model's parameters under the
//! names simglucose uses (docs/model.md, "The UVA/Padova patient"; `cohorts/README.md`), and
//! the therapy a clinic knows. `trial cohort import` converts simglucose's own
//! `vpatient_params.csv` and `Quest.csv` to it.

use super::{ID_COLUMN, Physiology, THERAPY_COLUMNS, Therapy, VirtualPatient};
use crate::csv_input::CsvFile;
use crate::error::InputError;
use crate::plant::uva_padova::UvaPadovaParams;
use std::collections::BTreeMap;
use std::path::Path;

/// A cohort CSV with this column is a UVA/Padova cohort.
pub(crate) const MARKER_COLUMN: &str = "kabs";

/// The model's parameters in file order (simglucose's names), then the 13 steady-state values.
pub(crate) const PARAMETER_COLUMNS: [&str; 34] = [
    "BW", "EGPb", "Gb", "Ib", "kabs", "kmax", "kmin", "b", "d", "Vg", "Vi", "Vmx", "Km0", "k1",
    "k2", "p2u", "m1", "m2", "m4", "m30", "ki", "kp1", "kp2", "kp3", "f", "ke1", "ke2", "Fsnc",
    "Vm0", "kd", "ksc", "ka1", "ka2", "u2ss",
];

fn state_columns() -> Vec<String> {
    (1..=13).map(|i| format!("x0_{i}")).collect()
}

/// Reads a UVA/Padova cohort (`csv` is the file already read).
pub fn load(path: &Path, csv: &CsvFile) -> Result<Vec<VirtualPatient>, InputError> {
    let states = state_columns();
    let mut known: Vec<&str> = vec![ID_COLUMN];
    known.extend(PARAMETER_COLUMNS);
    known.extend(states.iter().map(String::as_str));
    known.extend(THERAPY_COLUMNS);
    csv.deny_unknown_columns(&known)?;
    let id_col = csv.require(ID_COLUMN)?;
    let params = csv.require_all(&PARAMETER_COLUMNS)?;
    let x0 = csv.require_all(&states)?;
    let therapy_cols: Vec<Option<usize>> = THERAPY_COLUMNS.iter().map(|c| csv.column(c)).collect();
    let mut patients: Vec<VirtualPatient> = Vec::with_capacity(csv.rows.len());
    for row in &csv.rows {
        let id = super::row_id(csv, row, id_col, &patients)?;
        super::row_weight_kg(csv, row, params[0])?;
        // Every parameter and steady-state value is a finite number >= 0.
        let read = |cols: &[usize], out: &mut [f64]| -> Result<(), InputError> {
            for (slot, &c) in out.iter_mut().zip(cols) {
                let v = csv.f64_at(row, c)?;
                if !v.is_finite() || v < 0.0 {
                    return Err(csv.error(row, c, format!("must be finite and >= 0, got {v}")));
                }
                *slot = v;
            }
            Ok(())
        };
        let (mut v, mut x) = ([0.0; 34], [0.0; 13]);
        read(&params, &mut v)?;
        read(&x0, &mut x)?;
        let p = params_from(&v, x);
        let given = super::row_therapy(csv, row, &therapy_cols)?;
        // The basal is what holds the published steady state; the clinical settings have no
        // rule to derive them from here, so they must be given (simglucose's Quest.csv).
        let need = |k: usize| {
            given[k].ok_or_else(|| {
                InputError::new(
                    path,
                    THERAPY_COLUMNS[k],
                    "a UVA/Padova cohort must give it (Quest.csv's TDI, CR or CF)",
                )
                .at_line(row.line)
            })
        };
        let therapy = Therapy {
            tdir_u_per_day: need(0)?,
            basal_u_per_h: given[1].unwrap_or_else(|| p.basal_u_per_h()),
            icr_g_per_u: need(2)?,
            cf_mg_dl_per_u: need(3)?,
        };
        patients.push(VirtualPatient {
            id,
            physiology: Physiology::UvaPadova(Box::new(p)),
            therapy,
        });
    }
    super::check_not_empty(path, &patients)?;
    Ok(patients)
}

/// Parameters from the values of [`PARAMETER_COLUMNS`] and the steady state.
fn params_from(v: &[f64; 34], x0: [f64; 13]) -> UvaPadovaParams {
    UvaPadovaParams {
        bw_kg: v[0],
        egpb: v[1],
        gb: v[2],
        ib: v[3],
        kabs: v[4],
        kmax: v[5],
        kmin: v[6],
        b: v[7],
        d: v[8],
        vg: v[9],
        vi: v[10],
        vmx: v[11],
        km0: v[12],
        k1: v[13],
        k2: v[14],
        p2u: v[15],
        m1: v[16],
        m2: v[17],
        m4: v[18],
        m30: v[19],
        ki: v[20],
        kp1: v[21],
        kp2: v[22],
        kp3: v[23],
        f: v[24],
        ke1: v[25],
        ke2: v[26],
        fsnc: v[27],
        vm0: v[28],
        kd: v[29],
        ksc: v[30],
        ka1: v[31],
        ka2: v[32],
        u2ss: v[33],
        x0,
    }
}

/// The values of [`PARAMETER_COLUMNS`] of `p`.
fn values_of(p: &UvaPadovaParams) -> [f64; 34] {
    [
        p.bw_kg, p.egpb, p.gb, p.ib, p.kabs, p.kmax, p.kmin, p.b, p.d, p.vg, p.vi, p.vmx, p.km0,
        p.k1, p.k2, p.p2u, p.m1, p.m2, p.m4, p.m30, p.ki, p.kp1, p.kp2, p.kp3, p.f, p.ke1, p.ke2,
        p.fsnc, p.vm0, p.kd, p.ksc, p.ka1, p.ka2, p.u2ss,
    ]
}

/// Writes a UVA/Padova cohort CSV, therapy included.
pub fn write_csv(patients: &[VirtualPatient], out: &Path) -> std::io::Result<()> {
    let states = state_columns();
    let mut header: Vec<&str> = vec![ID_COLUMN];
    header.extend(PARAMETER_COLUMNS);
    header.extend(states.iter().map(String::as_str));
    header.extend(THERAPY_COLUMNS);
    let mut text = header.join(",");
    text.push('\n');
    for patient in patients {
        let Physiology::UvaPadova(p) = &patient.physiology else {
            return Err(std::io::Error::other(format!(
                "patient {} is not a UVA/Padova patient: one cohort has one model",
                patient.id
            )));
        };
        let t = &patient.therapy;
        text.push_str(&patient.id);
        let therapy = [
            t.tdir_u_per_day,
            t.basal_u_per_h,
            t.icr_g_per_u,
            t.cf_mg_dl_per_u,
        ];
        for v in values_of(p).iter().chain(&p.x0).chain(&therapy) {
            text.push(',');
            text.push_str(&v.to_string());
        }
        text.push('\n');
    }
    crate::atomic::write(out, text.as_bytes())
}

/// Converts simglucose's `vpatient_params.csv` (one row per patient, `Name` and the model's
/// parameters, `x0_ 1`..`x0_13`) and `Quest.csv` (`Name`, `CR`, `CF`, `Age`, `TDI`) to
/// patients, in the file's order.
pub(crate) fn import_simglucose(
    params: &Path,
    quest: &Path,
) -> Result<Vec<VirtualPatient>, InputError> {
    let q = CsvFile::read(quest)?;
    let (qn, cr, cf, tdi) = (
        q.require("Name")?,
        q.require("CR")?,
        q.require("CF")?,
        q.require("TDI")?,
    );
    let mut clinic: BTreeMap<String, [f64; 3]> = BTreeMap::new();
    for row in &q.rows {
        let values = [
            q.positive_at(row, tdi)?,
            q.positive_at(row, cr)?,
            q.positive_at(row, cf)?,
        ];
        if clinic.insert(row.fields[qn].clone(), values).is_some() {
            return Err(q.error(
                row,
                qn,
                format!("patient `{}` appears twice", row.fields[qn]),
            ));
        }
    }
    let csv = CsvFile::read(params)?;
    let name = csv.require("Name")?;
    // simglucose pads the first nine state names: `x0_ 1`.
    let x0_cols = (1..=13)
        .map(|i| {
            let padded = format!("x0_{i:>2}");
            csv.column(&padded)
                .map_or_else(|| csv.require(&format!("x0_{i}")), Ok)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let cols = csv.require_all(&PARAMETER_COLUMNS)?;
    let mut out = Vec::new();
    for row in &csv.rows {
        let id = row.fields[name].clone();
        let Some(&[tdir, icr, cf]) = clinic.get(&id) else {
            return Err(InputError::new(
                quest,
                "Name",
                format!("patient `{id}` of {} has no row", params.display()),
            ));
        };
        let mut v = [0.0; 34];
        for (k, &c) in cols.iter().enumerate() {
            v[k] = csv.f64_at(row, c)?;
        }
        let mut x = [0.0; 13];
        for (k, &c) in x0_cols.iter().enumerate() {
            x[k] = csv.f64_at(row, c)?;
        }
        let p = params_from(&v, x);
        let therapy = Therapy {
            tdir_u_per_day: tdir,
            basal_u_per_h: p.basal_u_per_h(),
            icr_g_per_u: icr,
            cf_mg_dl_per_u: cf,
        };
        out.push(VirtualPatient {
            id,
            physiology: Physiology::UvaPadova(Box::new(p)),
            therapy,
        });
    }
    if out.is_empty() {
        return Err(InputError::new(params, "(records)", "no patients"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A two-patient simglucose parameter file cut from the committed cohort's values.
    fn simglucose_files(dir: &Path, quest_rows: &str) -> (std::path::PathBuf, std::path::PathBuf) {
        let cohort = Path::new(env!("CARGO_MANIFEST_DIR")).join("cohorts/uva_padova_30.csv");
        let patients = super::super::load(&cohort).unwrap();
        let mut header = vec!["Name".to_string()];
        header.extend((1..=13).map(|i| format!("x0_{i:>2}")));
        header.extend(PARAMETER_COLUMNS.iter().map(|c| c.to_string()));
        let mut text = header.join(",") + "\n";
        for p in &patients[..2] {
            let Physiology::UvaPadova(u) = &p.physiology else {
                unreachable!()
            };
            let values: Vec<String> =
                u.x0.iter()
                    .chain(values_of(u).iter())
                    .map(f64::to_string)
                    .collect();
            text += &format!("{},{}\n", p.id, values.join(","));
        }
        let params = dir.join("vpatient_params.csv");
        let quest = dir.join("Quest.csv");
        std::fs::write(&params, text).unwrap();
        std::fs::write(&quest, format!("Name,CR,CF,Age,TDI\n{quest_rows}")).unwrap();
        (params, quest)
    }

    #[test]
    fn simglucose_files_import_to_the_same_patients() {
        let dir = tempfile::tempdir().unwrap();
        let committed = super::super::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("cohorts/uva_padova_30.csv"),
        )
        .unwrap();
        let (t0, t1) = (&committed[0].therapy, &committed[1].therapy);
        let rows = format!(
            "{},{},{},18,{}\n{},{},{},19,{}\n",
            committed[0].id,
            t0.icr_g_per_u,
            t0.cf_mg_dl_per_u,
            t0.tdir_u_per_day,
            committed[1].id,
            t1.icr_g_per_u,
            t1.cf_mg_dl_per_u,
            t1.tdir_u_per_day
        );
        let (params, quest) = simglucose_files(dir.path(), &rows);
        let imported = import_simglucose(&params, &quest).unwrap();
        assert_eq!(imported, committed[..2].to_vec());
    }

    #[test]
    fn a_patient_without_clinical_settings_is_an_error_naming_quest() {
        let dir = tempfile::tempdir().unwrap();
        let (params, quest) = simglucose_files(dir.path(), "adolescent#001,12,15,18,36.7\n");
        let e = import_simglucose(&params, &quest).unwrap_err();
        assert_eq!(e.file.as_deref(), Some(quest.as_path()));
        assert_eq!(e.field, "Name");
        assert!(e.message.contains("adolescent#002"), "{e}");
    }
}
