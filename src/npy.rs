//! NPY files (numpy's `.npy` format, versions 1.0, 2.0 and 3.0), the array exchange format
//! with Python: `numpy.load` reads what [`write`] writes, and [`read`] reads what `numpy.save`
//! writes.
//!
//! * Writing: little-endian `f64` (`'<f8'`), C order, format version 1.0, the header padded
//!   with spaces so that the data starts at a multiple of 64 bytes (as numpy writes it).
//! * Reading: C-order arrays of `'<f8'`, `'<f4'`, `'<i8'`, `'<i4'`, `'|u1'` or `'|b1'`
//!   (`bool`), converted to `f64`; any shape, a 0-d array included. Big-endian, Fortran-order,
//!   structured and object arrays are refused with an error naming the file and the header
//!   field. Writes are atomic ([`crate::io::write_atomic`]).

use crate::error::{Error, Result};
use std::path::Path;

const MAGIC: &[u8] = b"\x93NUMPY";

/// An n-dimensional array of `f64` in C (row-major) order.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

impl NpyArray {
    /// An array of `shape` holding `data` (C order); an error when the lengths disagree.
    pub fn new(shape: Vec<usize>, data: Vec<f64>) -> Result<Self> {
        let n: usize = shape.iter().product();
        if n != data.len() {
            return Err(Error::Failed(format!(
                "NPY array of shape {shape:?} needs {n} values, got {}",
                data.len()
            )));
        }
        Ok(NpyArray { shape, data })
    }

    /// The shape as numpy prints it, e.g. `(68, 121, 5)`.
    pub fn shape_text(&self) -> String {
        shape_text(&self.shape)
    }
}

/// A shape as numpy prints it: `(3,)`, `(2, 3)`, `()`.
pub fn shape_text(shape: &[usize]) -> String {
    match shape {
        [] => "()".into(),
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The bytes of an NPY v1.0 file holding `data` (C order) with `shape`, as `'<f8'`.
pub fn to_bytes(shape: &[usize], data: &[f64]) -> Vec<u8> {
    let mut dict = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': {}, }}",
        shape_text(shape)
    );
    // magic (6) + version (2) + header length (2) + dict + '\n' is a multiple of 64.
    let unpadded = MAGIC.len() + 4 + dict.len() + 1;
    dict.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    dict.push('\n');
    let mut out = Vec::with_capacity(10 + dict.len() + 8 * data.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    for x in data {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out
}

/// Writes `array` to `path` atomically (refusing a path that is not a regular file).
pub fn write(path: &Path, array: &NpyArray) -> Result<()> {
    crate::io::check_output(path)?;
    crate::io::write_atomic(path, &to_bytes(&array.shape, &array.data))
}

/// Reads an NPY file (see the module doc); errors name the file.
pub fn read(path: &Path) -> Result<NpyArray> {
    let bytes = crate::io::read_input(path, crate::io::MAX_INPUT_BYTES)?;
    parse(&bytes, &path.display().to_string())
}

/// Parses NPY bytes; `origin` names the source in errors.
pub fn parse(bytes: &[u8], origin: &str) -> Result<NpyArray> {
    let bad = |what: String| Error::Input(format!("{origin}: {what}"));
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(bad(
            "not an NPY file (it does not start with the magic \\x93NUMPY)".into(),
        ));
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        _ => {
            return Err(bad(format!(
                "NPY format version {major}.{minor} is not supported (1.0, 2.0 or 3.0)"
            )));
        }
    };
    let end = start
        .checked_add(header_len)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| {
            bad(format!(
                "header of {header_len} bytes runs past the end of the file"
            ))
        })?;
    let header =
        std::str::from_utf8(&bytes[start..end]).map_err(|_| bad("header is not text".into()))?;
    let descr = header_value(header, "descr").ok_or_else(|| bad("header has no 'descr'".into()))?;
    let descr = descr
        .strip_prefix('\'')
        .and_then(|d| d.split('\'').next())
        .ok_or_else(|| {
            bad(format!(
                "header field 'descr' is {descr:?}: a structured dtype, expected a plain number type such as '<f8'"
            ))
        })?;
    let fortran = header_value(header, "fortran_order")
        .ok_or_else(|| bad("header has no 'fortran_order'".into()))?;
    if fortran.starts_with("True") {
        return Err(bad(
            "header field 'fortran_order' is True: save a C-order array (numpy.ascontiguousarray)"
                .into(),
        ));
    }
    if !fortran.starts_with("False") {
        return Err(bad(format!(
            "header field 'fortran_order' is {fortran:?}, expected True or False"
        )));
    }
    let shape_field =
        header_value(header, "shape").ok_or_else(|| bad("header has no 'shape'".into()))?;
    let inner = shape_field
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| {
            bad(format!(
                "header field 'shape' is {shape_field:?}, expected a tuple"
            ))
        })?;
    let shape = inner
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| {
            d.trim_end_matches('L').parse::<usize>().map_err(|_| {
                bad(format!(
                    "header field 'shape': dimension {d:?} is not a whole number"
                ))
            })
        })
        .collect::<Result<Vec<usize>>>()?;
    let n = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| bad(format!("shape {} overflows", shape_text(&shape))))?;
    let width = match descr {
        "<f8" | "<i8" => 8,
        "<f4" | "<i4" => 4,
        "|u1" | "|b1" => 1,
        other => {
            return Err(bad(format!(
                "header field 'descr' is '{other}'; supported: '<f8', '<f4', '<i8', '<i4', '|u1', '|b1' (little-endian)"
            )));
        }
    };
    let body = &bytes[end..];
    if body.len() != n * width {
        return Err(bad(format!(
            "shape {} of '{descr}' needs {} data bytes, the file has {}",
            shape_text(&shape),
            n * width,
            body.len()
        )));
    }
    let data: Vec<f64> = match descr {
        "<f8" => body
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect(),
        "<f4" => body
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")) as f64)
            .collect(),
        "<i8" => body
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes")) as f64)
            .collect(),
        "<i4" => body
            .chunks_exact(4)
            .map(|c| i32::from_le_bytes(c.try_into().expect("4 bytes")) as f64)
            .collect(),
        _ => body.iter().map(|&b| b as f64).collect(),
    };
    Ok(NpyArray { shape, data })
}

/// The text after `'key':` in a header dict, trimmed at the start.
fn header_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let quoted = [format!("'{key}'"), format!("\"{key}\"")];
    quoted.iter().find_map(|k| {
        let at = header.find(k.as_str())? + k.len();
        let rest = header[at..].trim_start().strip_prefix(':')?;
        Some(rest.trim_start())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_aligns_the_data() {
        for shape in [vec![], vec![3], vec![2, 3], vec![2, 1, 4]] {
            let n: usize = shape.iter().product();
            let data: Vec<f64> = (0..n).map(|i| i as f64 * 0.5 - 1.0).collect();
            let bytes = to_bytes(&shape, &data);
            let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
            assert_eq!((10 + header_len) % 64, 0);
            let back = parse(&bytes, "x.npy").unwrap();
            assert_eq!(back, NpyArray::new(shape, data).unwrap());
        }
    }

    #[test]
    fn reads_other_dtypes_and_versions() {
        // numpy.save(np.array([[1, 2], [3, 4]], dtype=np.int32)) with a v2.0 header.
        let dict = "{'descr': '<i4', 'fortran_order': False, 'shape': (2, 2), }\n";
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[2, 0]);
        bytes.extend_from_slice(&(dict.len() as u32).to_le_bytes());
        bytes.extend_from_slice(dict.as_bytes());
        for v in [1i32, 2, 3, 4] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let a = parse(&bytes, "x.npy").unwrap();
        assert_eq!((a.shape, a.data), (vec![2, 2], vec![1.0, 2.0, 3.0, 4.0]));
    }

    #[test]
    fn malformed_files_name_the_problem() {
        let e = parse(b"not numpy at all", "p.npy").unwrap_err().to_string();
        assert!(e.contains("p.npy") && e.contains("magic"), "{e}");
        let good = to_bytes(&[2, 2], &[1.0; 4]);
        let e = parse(&good[..good.len() - 8], "p.npy")
            .unwrap_err()
            .to_string();
        assert!(e.contains("needs 32 data bytes, the file has 24"), "{e}");
        let swap = |from: &str, to: &str| {
            let mut b = good.clone();
            let at = b
                .windows(from.len())
                .position(|w| w == from.as_bytes())
                .unwrap();
            b[at..at + from.len()].copy_from_slice(to.as_bytes());
            b
        };
        let e = parse(&swap("'<f8'", "'>f8'"), "p.npy")
            .unwrap_err()
            .to_string();
        assert!(e.contains("'descr' is '>f8'"), "{e}");
        let e = parse(&swap("False", "True "), "p.npy")
            .unwrap_err()
            .to_string();
        assert!(e.contains("fortran_order"), "{e}");
    }
}
