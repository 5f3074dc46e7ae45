//! A reader for the numeric matrices of MATLAB level-5 MAT-files (the format of the authors'
//! population file), written from the published MAT-file format description: a 128-byte
//! header, then tagged data elements, each possibly zlib-compressed (miCOMPRESSED).
//!
//! Only real, non-sparse numeric arrays are returned; other variables (cells, structs, text)
//! are skipped. Any structural problem is an error naming the variable being read. [`write`]
//! makes the double-matrix files the tests use as fixtures.

use flate2::Compression;
use flate2::read::ZlibDecoder;
use flate2::write::ZlibEncoder;
use std::collections::BTreeMap;
use std::io::{Read, Write};

/// A real numeric matrix, stored column-major as MATLAB does.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrix {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl Matrix {
    /// Element at (row, col), 0-based.
    pub fn get(&self, row: usize, col: usize) -> f64 {
        self.data[col * self.rows + row]
    }
    pub fn len(&self) -> usize {
        self.data.len()
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{variable}: {message}")]
pub struct MatError {
    /// The variable being read, or "(header)".
    pub variable: String,
    pub message: String,
}

fn err(variable: &str, message: impl Into<String>) -> MatError {
    MatError {
        variable: variable.to_string(),
        message: message.into(),
    }
}

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
/// mxDOUBLE_CLASS .. mxUINT64_CLASS are the numeric classes.
const NUMERIC_CLASSES: std::ops::RangeInclusive<u8> = 6..=15;
const COMPLEX_FLAG: u32 = 0x0800;
/// Decompressed size limit per variable: the population files are a few kB.
const MAX_INFLATED_BYTES: u64 = 256 << 20;

/// Little-endian cursor over a byte slice.
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
    swap: bool,
}

impl<'a> Cursor<'a> {
    fn u32(&mut self, variable: &str) -> Result<u32, MatError> {
        let b = self
            .bytes
            .get(self.pos..self.pos + 4)
            .ok_or_else(|| err(variable, "file ends inside a tag"))?;
        self.pos += 4;
        let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        Ok(if self.swap { v.swap_bytes() } else { v })
    }

    /// Reads one data element: (type, payload). Handles the small-element format and the
    /// 8-byte padding of ordinary elements.
    fn element(&mut self, variable: &str) -> Result<(u32, &'a [u8]), MatError> {
        let first = self.u32(variable)?;
        if first >> 16 != 0 {
            // Small data element: size and type packed in 4 bytes, data in the next 4.
            let size = (first >> 16) as usize;
            let ty = first & 0xFFFF;
            if size > 4 {
                return Err(err(variable, "small data element larger than 4 bytes"));
            }
            let data = self
                .bytes
                .get(self.pos..self.pos + size)
                .ok_or_else(|| err(variable, "file ends inside an element"))?;
            self.pos += 4;
            return Ok((ty, data));
        }
        let size = self.u32(variable)? as usize;
        let data = self
            .bytes
            .get(self.pos..self.pos.saturating_add(size))
            .ok_or_else(|| {
                err(
                    variable,
                    format!("element of {size} bytes runs past the end of the file"),
                )
            })?;
        self.pos += size;
        if first != MI_COMPRESSED {
            self.pos += (8 - size % 8) % 8;
        }
        Ok((first, data))
    }

    fn at_end(&self) -> bool {
        self.pos >= self.bytes.len()
    }
}

/// Reads every real numeric matrix of a MAT v5 file.
pub fn read(bytes: &[u8]) -> Result<BTreeMap<String, Matrix>, MatError> {
    if bytes.len() < 128 {
        return Err(err("(header)", "shorter than the 128-byte MAT-file header"));
    }
    if !bytes.starts_with(b"MATLAB 5.0 MAT-file") {
        return Err(err(
            "(header)",
            "not a MATLAB 5.0 MAT-file (v7.3/HDF5 files are not supported)",
        ));
    }
    let swap = match &bytes[126..128] {
        b"IM" => false,
        b"MI" => true,
        _ => return Err(err("(header)", "bad endian indicator")),
    };
    let mut cursor = Cursor {
        bytes: &bytes[128..],
        pos: 0,
        swap,
    };
    let mut out = BTreeMap::new();
    while !cursor.at_end() {
        let (ty, data) = cursor.element("(top level)")?;
        match ty {
            MI_COMPRESSED => {
                let mut inflated = Vec::new();
                ZlibDecoder::new(data)
                    .take(MAX_INFLATED_BYTES)
                    .read_to_end(&mut inflated)
                    .map_err(|e| err("(compressed element)", format!("cannot inflate: {e}")))?;
                let mut inner = Cursor {
                    bytes: &inflated,
                    pos: 0,
                    swap,
                };
                let (ty, data) = inner.element("(compressed element)")?;
                if ty == MI_MATRIX
                    && let Some((name, m)) = matrix(data, swap)?
                {
                    out.insert(name, m);
                }
            }
            MI_MATRIX => {
                if let Some((name, m)) = matrix(data, swap)? {
                    out.insert(name, m);
                }
            }
            _ => {} // other top-level elements carry nothing we read
        }
    }
    Ok(out)
}

/// Parses the payload of an miMATRIX element; `None` for non-numeric or complex arrays.
fn matrix(payload: &[u8], swap: bool) -> Result<Option<(String, Matrix)>, MatError> {
    let mut c = Cursor {
        bytes: payload,
        pos: 0,
        swap,
    };
    let (_, flags) = c.element("(array flags)")?;
    if flags.len() < 8 {
        return Err(err("(array flags)", "array flags element is too short"));
    }
    let flag_word = word(flags, swap);
    let class = (flag_word & 0xFF) as u8;
    let (_, dims) = c.element("(dimensions)")?;
    let (_, name) = c.element("(name)")?;
    let name = String::from_utf8_lossy(name).to_string();
    if !NUMERIC_CLASSES.contains(&class) || flag_word & COMPLEX_FLAG != 0 {
        return Ok(None);
    }
    let dims: Vec<usize> = dims
        .chunks_exact(4)
        .map(|b| word(b, swap) as i32)
        .map(|d| d.max(0) as usize)
        .collect();
    if dims.len() != 2 {
        return Err(err(
            &name,
            format!("{}-dimensional arrays are not supported", dims.len()),
        ));
    }
    let (ty, real) = c.element(&name)?;
    let data = numbers(ty, real, swap)
        .ok_or_else(|| err(&name, format!("unsupported storage type {ty}")))?;
    if data.len() != dims[0] * dims[1] {
        return Err(err(
            &name,
            format!("{} values for a {}x{} array", data.len(), dims[0], dims[1]),
        ));
    }
    Ok(Some((
        name,
        Matrix {
            rows: dims[0],
            cols: dims[1],
            data,
        },
    )))
}

fn word(b: &[u8], swap: bool) -> u32 {
    let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    if swap { v.swap_bytes() } else { v }
}

/// Converts stored numbers of any MAT storage type to f64 (MATLAB stores doubles in smaller
/// types when the values allow it).
fn numbers(ty: u32, b: &[u8], swap: bool) -> Option<Vec<f64>> {
    fn chunks<const N: usize>(b: &[u8], swap: bool) -> impl Iterator<Item = [u8; N]> + '_ {
        b.chunks_exact(N).map(move |c| {
            let mut a = [0u8; N];
            a.copy_from_slice(c);
            if swap {
                a.reverse();
            }
            a
        })
    }
    Some(match ty {
        MI_INT8 => b.iter().map(|&x| f64::from(x as i8)).collect(),
        MI_UINT8 => b.iter().map(|&x| f64::from(x)).collect(),
        MI_INT16 => chunks::<2>(b, swap)
            .map(|a| f64::from(i16::from_le_bytes(a)))
            .collect(),
        MI_UINT16 => chunks::<2>(b, swap)
            .map(|a| f64::from(u16::from_le_bytes(a)))
            .collect(),
        MI_INT32 => chunks::<4>(b, swap)
            .map(|a| f64::from(i32::from_le_bytes(a)))
            .collect(),
        MI_UINT32 => chunks::<4>(b, swap)
            .map(|a| f64::from(u32::from_le_bytes(a)))
            .collect(),
        MI_SINGLE => chunks::<4>(b, swap)
            .map(|a| f64::from(f32::from_le_bytes(a)))
            .collect(),
        MI_DOUBLE => chunks::<8>(b, swap).map(f64::from_le_bytes).collect(),
        MI_INT64 => chunks::<8>(b, swap)
            .map(|a| i64::from_le_bytes(a) as f64)
            .collect(),
        MI_UINT64 => chunks::<8>(b, swap)
            .map(|a| u64::from_le_bytes(a) as f64)
            .collect(),
        _ => return None,
    })
}

fn push_element(out: &mut Vec<u8>, ty: u32, data: &[u8]) {
    out.extend_from_slice(&ty.to_le_bytes());
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
    out.resize(out.len() + (8 - data.len() % 8) % 8, 0);
}

/// A MAT v5 file holding double matrices, optionally compressed: the fixtures the tests make
/// themselves, so the reader is tested without the authors' file.
pub fn write(vars: &[(&str, usize, usize, &[f64])], compress: bool) -> Vec<u8> {
    let mut out = vec![b' '; 128];
    out[..19].copy_from_slice(b"MATLAB 5.0 MAT-file");
    out[124..126].copy_from_slice(&0x0100u16.to_le_bytes());
    out[126..128].copy_from_slice(b"IM");
    for &(name, rows, cols, values) in vars {
        let mut m = Vec::new();
        push_element(&mut m, MI_UINT32, &[6, 0, 0, 0, 0, 0, 0, 0]);
        let dims: Vec<u8> = [rows as i32, cols as i32]
            .iter()
            .flat_map(|d| d.to_le_bytes())
            .collect();
        push_element(&mut m, MI_INT32, &dims);
        push_element(&mut m, MI_INT8, name.as_bytes());
        let data: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        push_element(&mut m, MI_DOUBLE, &data);
        let mut element = Vec::new();
        push_element(&mut element, MI_MATRIX, &m);
        if compress {
            let mut z = ZlibEncoder::new(Vec::new(), Compression::default());
            z.write_all(&element).unwrap();
            let packed = z.finish().unwrap();
            out.extend_from_slice(&MI_COMPRESSED.to_le_bytes());
            out.extend_from_slice(&(packed.len() as u32).to_le_bytes());
            out.extend_from_slice(&packed);
        } else {
            out.extend_from_slice(&element);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_plain_and_compressed_matrices() {
        for compress in [false, true] {
            let bytes = write(
                &[
                    ("A", 2, 3, &[1., 2., 3., 4., 5., 6.]),
                    ("w", 1, 2, &[70.5, 80.25]),
                ],
                compress,
            );
            let vars = read(&bytes).unwrap();
            let a = &vars["A"];
            assert_eq!((a.rows, a.cols), (2, 3));
            assert_eq!(a.get(1, 2), 6.0);
            assert_eq!(a.get(0, 1), 3.0);
            assert_eq!(vars["w"].data, vec![70.5, 80.25]);
        }
    }

    #[test]
    fn truncated_and_foreign_files_are_errors() {
        let bytes = write(&[("A", 2, 2, &[1., 2., 3., 4.])], false);
        assert!(read(&bytes[..bytes.len() - 9]).is_err());
        assert!(read(b"not a mat file").is_err());
        let mut hdf = bytes.clone();
        hdf[..8].copy_from_slice(b"MATLAB 7");
        assert!(read(&hdf).is_err());
    }
}
