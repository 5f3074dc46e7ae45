//! SAS transport files, version 5 (the XPORT format of SAS technical note TS-140, in which
//! SDTM data such as T1DEXI are distributed): a reader for one dataset per file, and a writer
//! that the tests use to make their own fixtures.
//!
//! The file is a sequence of 80-byte records: a library header and two records of library
//! metadata; a member header, a descriptor header and two records naming the dataset; a
//! NAMESTR header giving the number of variables, then one 140-byte NAMESTR per variable
//! (padded to 80 bytes); an OBS header; then the observations back to back, padded with
//! blanks to 80 bytes. Integers are big-endian; numbers are IBM System/360 floating point
//! (base 16, 7-bit excess-64 exponent, 56-bit fraction), 2 to 8 bytes; a missing number is
//! `.`, `_` or a letter followed by zero bytes. Text is blank-padded.

use crate::error::InputError;
use std::path::Path;

const RECORD: usize = 80;
const NAMESTR: usize = 140;
const LIBRARY: &[u8] = b"HEADER RECORD*******LIBRARY HEADER RECORD!!!!!!!";
const LIBRARY_V8: &[u8] = b"HEADER RECORD*******LIBV8   HEADER RECORD!!!!!!!";
const MEMBER: &[u8] = b"HEADER RECORD*******MEMBER  HEADER RECORD!!!!!!!";
const DESCRIPTOR: &[u8] = b"HEADER RECORD*******DSCRPTR HEADER RECORD!!!!!!!";
const NAMESTR_HEADER: &[u8] = b"HEADER RECORD*******NAMESTR HEADER RECORD!!!!!!!";
const OBS: &[u8] = b"HEADER RECORD*******OBS     HEADER RECORD!!!!!!!";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarType {
    Numeric,
    Character,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub name: String,
    pub label: String,
    pub kind: VarType,
    /// Bytes per value.
    pub length: usize,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Number(Option<f64>),
    Text(String),
}

/// One dataset (SAS member).
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    pub name: String,
    pub variables: Vec<Variable>,
    pub rows: Vec<Vec<Value>>,
}

impl Dataset {
    /// Index of a variable by name (case-insensitive, as SAS names are).
    pub fn variable(&self, name: &str) -> Option<usize> {
        self.variables
            .iter()
            .position(|v| v.name.eq_ignore_ascii_case(name))
    }
}

fn text(bytes: &[u8]) -> String {
    // Transport files carry 8-bit text; Latin-1 maps every byte to a character.
    let s: String = bytes.iter().map(|&b| b as char).collect();
    s.trim_end_matches([' ', '\0']).to_string()
}

fn be_i16(b: &[u8]) -> i16 {
    i16::from_be_bytes([b[0], b[1]])
}

/// An IBM floating-point number of 2-8 bytes; `None` for a SAS missing value.
pub(crate) fn ibm_to_f64(bytes: &[u8]) -> Option<f64> {
    let mut b = [0u8; 8];
    b[..bytes.len()].copy_from_slice(bytes);
    let rest_zero = b[1..].iter().all(|&x| x == 0);
    if rest_zero && (b[0] == b'.' || b[0] == b'_' || b[0].is_ascii_uppercase()) {
        return None;
    }
    let bits = u64::from_be_bytes(b);
    let fraction = bits & 0x00ff_ffff_ffff_ffff;
    if fraction == 0 {
        return Some(0.0);
    }
    let exponent = ((bits >> 56) & 0x7f) as i32;
    let magnitude = fraction as f64 * 2f64.powi(4 * (exponent - 64) - 56);
    Some(if bits >> 63 == 1 {
        -magnitude
    } else {
        magnitude
    })
}

/// The 8-byte IBM form of a finite number (`None` = SAS missing `.`). Exact for every f64
/// between 16^-65 and 16^63.
pub(crate) fn f64_to_ibm(v: Option<f64>) -> [u8; 8] {
    let Some(v) = v else {
        return [b'.', 0, 0, 0, 0, 0, 0, 0];
    };
    assert!(v.is_finite(), "transport files hold finite numbers only");
    if v == 0.0 {
        return [0; 8];
    }
    let a = v.abs();
    // a = m * 2^k with 0.5 <= m < 1; choose E = ceil(k / 4) so that a = f * 16^E, 1/16 <= f < 1.
    let k = ((a.to_bits() >> 52) & 0x7ff) as i32 - 1022;
    let e = k.div_euclid(4) + i32::from(k.rem_euclid(4) != 0);
    let f = a * 2f64.powi(-4 * e);
    let fraction = (f * 2f64.powi(56)) as u64;
    let exponent = (e + 64) as u64;
    assert!(exponent < 128, "{v} is outside the IBM range");
    let sign = u64::from(v < 0.0) << 63;
    (sign | exponent << 56 | fraction).to_be_bytes()
}

/// Reads the dataset of a version 5 transport file.
pub fn read(path: &Path) -> Result<Dataset, InputError> {
    let bytes = crate::input_file::read(path, "(file)", crate::input_file::Accept::RegularFile)?;
    parse(path, &bytes)
}

/// Parses transport bytes; every defect is an [`InputError`] naming the record.
pub fn parse(path: &Path, bytes: &[u8]) -> Result<Dataset, InputError> {
    let err = |field: &str, msg: String| InputError::new(path, field, msg);
    let record = |n: usize, what: &str| -> Result<&[u8], InputError> {
        bytes.get(n * RECORD..(n + 1) * RECORD).ok_or_else(|| {
            err(
                what,
                format!(
                    "the file ends at byte {} before record {}",
                    bytes.len(),
                    n + 1
                ),
            )
        })
    };
    let expect = |n: usize, what: &str, tag: &[u8]| -> Result<&[u8], InputError> {
        let r = record(n, what)?;
        if !r.starts_with(tag) {
            return Err(err(
                what,
                format!(
                    "record {} (bytes {}..{}) should start with `{}`",
                    n + 1,
                    n * RECORD,
                    (n + 1) * RECORD,
                    String::from_utf8_lossy(tag)
                ),
            ));
        }
        Ok(r)
    };
    if bytes.starts_with(LIBRARY_V8) {
        return Err(err(
            "(library header)",
            "this is a version 8 transport file; export it as version 5 (the XPORT engine)".into(),
        ));
    }
    expect(0, "(library header)", LIBRARY)?;
    let first = record(1, "(library metadata)")?;
    if !first.starts_with(b"SAS     SAS     SASLIB") {
        return Err(err(
            "(library metadata)",
            "record 2 should start with `SAS     SAS     SASLIB`".into(),
        ));
    }
    let member = expect(3, "(member header)", MEMBER)?;
    let namestr_len: usize = text(&member[74..78]).trim().parse().map_err(|_| {
        err(
            "(member header)",
            "the NAMESTR length (bytes 75-78 of record 4) is not a number".into(),
        )
    })?;
    if namestr_len != NAMESTR && namestr_len != 136 {
        return Err(err(
            "(member header)",
            format!("NAMESTR records of {namestr_len} bytes; expected 140 (or 136)"),
        ));
    }
    expect(4, "(descriptor header)", DESCRIPTOR)?;
    let name = text(&record(5, "(member metadata)")?[8..16]);
    record(6, "(member metadata)")?;
    let nh = expect(7, "(namestr header)", NAMESTR_HEADER)?;
    let n_vars: usize = text(&nh[54..58]).trim().parse().map_err(|_| {
        err(
            "(namestr header)",
            "the variable count (bytes 55-58 of record 8) is not a number".into(),
        )
    })?;
    let namestr_start = 8 * RECORD;
    let namestr_bytes = n_vars * namestr_len;
    let namestr_end = namestr_start + namestr_bytes.div_ceil(RECORD) * RECORD;
    if bytes.len() < namestr_end {
        return Err(err(
            "(namestr)",
            format!(
                "{n_vars} variable descriptions need bytes up to {namestr_end}; the file has {}",
                bytes.len()
            ),
        ));
    }
    let (variables, positions) = variables(path, &bytes[namestr_start..], n_vars, namestr_len)?;
    let obs_len = variables
        .iter()
        .zip(&positions)
        .map(|(v, p)| p + v.length)
        .max()
        .unwrap_or(0);
    expect(namestr_end / RECORD, "(obs header)", OBS)?;
    let data_start = namestr_end + RECORD;
    let mut data = &bytes[data_start..];
    // Only one dataset per file: another member header ends the data.
    if let Some(k) = (0..data.len() / RECORD).find(|k| data[k * RECORD..].starts_with(MEMBER)) {
        return Err(err(
            "(member header)",
            format!(
                "a second dataset starts at byte {}; give one dataset per file",
                data_start + k * RECORD
            ),
        ));
    }
    if obs_len == 0 {
        data = &[];
    }
    let mut n_obs = data.len().checked_div(obs_len).unwrap_or(0);
    // Blank padding to the record boundary can look like blank observations.
    while n_obs > 0
        && data.len() - (n_obs - 1) * obs_len <= RECORD
        && data[(n_obs - 1) * obs_len..n_obs * obs_len]
            .iter()
            .all(|&b| b == b' ')
    {
        n_obs -= 1;
    }
    let mut rows = Vec::with_capacity(n_obs);
    for r in 0..n_obs {
        let obs = &data[r * obs_len..(r + 1) * obs_len];
        rows.push(
            variables
                .iter()
                .zip(&positions)
                .map(|(v, &p)| {
                    let cell = &obs[p..p + v.length];
                    match v.kind {
                        VarType::Numeric => Value::Number(ibm_to_f64(cell)),
                        VarType::Character => Value::Text(text(cell)),
                    }
                })
                .collect(),
        );
    }
    Ok(Dataset {
        name,
        variables,
        rows,
    })
}

/// The `n_vars` variable descriptions (NAMESTR records of `namestr_len` bytes each) at the
/// start of `namestrs`, and each variable's byte position in an observation.
fn variables(
    path: &Path,
    namestrs: &[u8],
    n_vars: usize,
    namestr_len: usize,
) -> Result<(Vec<Variable>, Vec<usize>), InputError> {
    let err = |field: &str, msg: String| InputError::new(path, field, msg);
    let mut variables = Vec::with_capacity(n_vars);
    let mut positions = Vec::with_capacity(n_vars);
    for i in 0..n_vars {
        let ns = &namestrs[i * namestr_len..(i + 1) * namestr_len];
        let var_name = text(&ns[8..16]);
        let field = if var_name.is_empty() {
            format!("(variable {})", i + 1)
        } else {
            var_name.clone()
        };
        let kind = match be_i16(&ns[0..2]) {
            1 => VarType::Numeric,
            2 => VarType::Character,
            t => {
                return Err(err(
                    &field,
                    format!("variable type {t}; expected 1 (numeric) or 2 (character)"),
                ));
            }
        };
        let length = be_i16(&ns[4..6]);
        let position = i32::from_be_bytes([ns[84], ns[85], ns[86], ns[87]]);
        let bad_len = match kind {
            VarType::Numeric => !(2..=8).contains(&length),
            VarType::Character => length < 1,
        };
        if bad_len || position < 0 {
            return Err(err(
                &field,
                format!("impossible length {length} or position {position}"),
            ));
        }
        positions.push(position as usize);
        variables.push(Variable {
            name: var_name,
            label: text(&ns[16..56]),
            kind,
            length: length as usize,
        });
    }
    Ok((variables, positions))
}

fn padded(s: &str, n: usize) -> Vec<u8> {
    let mut b: Vec<u8> = s.bytes().take(n).collect();
    b.resize(n, b' ');
    b
}

fn pad_to_record(out: &mut Vec<u8>) {
    while out.len() % RECORD != 0 {
        out.push(b' ');
    }
}

/// Writes a dataset as a version 5 transport file (numbers in 8 bytes).
pub fn write(ds: &Dataset) -> Vec<u8> {
    let stamp = "01JAN26:00:00:00";
    let mut out = Vec::new();
    out.extend_from_slice(LIBRARY);
    out.extend_from_slice(&padded("000000000000000000000000000000", 32));
    out.extend(padded(
        &format!("SAS     SAS     SASLIB  9.4     X64_10PR{:24}{stamp}", ""),
        RECORD,
    ));
    out.extend(padded(stamp, RECORD));
    out.extend_from_slice(MEMBER);
    out.extend_from_slice(&padded("000000000000000001600000000140", 32));
    out.extend_from_slice(DESCRIPTOR);
    out.extend_from_slice(&padded("000000000000000000000000000000", 32));
    out.extend(padded(
        &format!(
            "SAS     {:8}SASDATA 9.4     X64_10PR{:24}{stamp}",
            ds.name, ""
        ),
        RECORD,
    ));
    out.extend(padded(stamp, RECORD));
    out.extend_from_slice(NAMESTR_HEADER);
    out.extend_from_slice(&padded(
        &format!("000000{:04}00000000000000000000", ds.variables.len()),
        32,
    ));
    let mut position = 0i32;
    for (i, v) in ds.variables.iter().enumerate() {
        let mut ns = Vec::with_capacity(NAMESTR);
        let kind: i16 = match v.kind {
            VarType::Numeric => 1,
            VarType::Character => 2,
        };
        ns.extend(kind.to_be_bytes());
        ns.extend(0i16.to_be_bytes());
        ns.extend((v.length as i16).to_be_bytes());
        ns.extend((i as i16 + 1).to_be_bytes());
        ns.extend(padded(&v.name, 8));
        ns.extend(padded(&v.label, 40));
        ns.extend(padded("", 8));
        ns.extend([0u8; 6]);
        ns.extend([0u8; 2]);
        ns.extend(padded("", 8));
        ns.extend([0u8; 4]);
        ns.extend(position.to_be_bytes());
        ns.extend([0u8; 52]);
        out.extend(ns);
        position += v.length as i32;
    }
    pad_to_record(&mut out);
    out.extend_from_slice(OBS);
    out.extend_from_slice(&padded("000000000000000000000000000000", 32));
    for row in &ds.rows {
        for (v, value) in ds.variables.iter().zip(row) {
            match value {
                Value::Number(x) => out.extend_from_slice(&f64_to_ibm(*x)[..v.length]),
                Value::Text(s) => out.extend(padded(s, v.length)),
            }
        }
    }
    pad_to_record(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ibm_numbers_round_trip_exactly() {
        for v in [
            1.0,
            -1.0,
            0.5,
            45.0,
            1.0 / 3.0,
            123456.789,
            -2.5e-20,
            7.2e40,
            f64::MIN_POSITIVE * 1e250,
        ] {
            assert_eq!(ibm_to_f64(&f64_to_ibm(Some(v))), Some(v), "{v}");
        }
        // Known encodings (TS-140): 1 = 41 10 00.., -118.625 = C2 76 A0 00...
        assert_eq!(f64_to_ibm(Some(1.0))[..2], [0x41, 0x10]);
        assert_eq!(f64_to_ibm(Some(-118.625))[..3], [0xC2, 0x76, 0xA0]);
        assert_eq!(ibm_to_f64(&f64_to_ibm(None)), None);
        assert_eq!(ibm_to_f64(&[b'A', 0, 0, 0, 0, 0, 0, 0]), None);
        assert_eq!(ibm_to_f64(&[0x41, 0x10, 0, 0]), Some(1.0));
    }

    fn sample() -> Dataset {
        Dataset {
            name: "FA".into(),
            variables: vec![
                Variable {
                    name: "USUBJID".into(),
                    label: "Subject".into(),
                    kind: VarType::Character,
                    length: 11,
                },
                Variable {
                    name: "FASTRESN".into(),
                    label: "Result".into(),
                    kind: VarType::Numeric,
                    length: 8,
                },
            ],
            rows: (0..7)
                .map(|i| {
                    vec![
                        Value::Text(format!("S-{i}")),
                        Value::Number((i != 3).then_some(f64::from(i) * 12.5)),
                    ]
                })
                .collect(),
        }
    }

    #[test]
    fn a_written_dataset_reads_back() {
        let ds = sample();
        let bytes = write(&ds);
        assert_eq!(bytes.len() % RECORD, 0);
        assert_eq!(parse(Path::new("t.xpt"), &bytes).unwrap(), ds);
    }

    #[test]
    fn every_truncation_and_byte_flip_is_an_error_or_data_never_a_panic() {
        let bytes = write(&sample());
        for cut in 0..bytes.len() {
            let _ = parse(Path::new("t.xpt"), &bytes[..cut]);
        }
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0xff;
            let _ = parse(Path::new("t.xpt"), &b);
        }
        assert!(parse(Path::new("t.xpt"), &bytes[..8 * RECORD]).is_err());
    }
}
