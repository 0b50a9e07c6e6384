//! NumPy files: the prompt embedding (`.npy`) and Depth Anything 3 results
//! (`.npz`), read with `ndarray-npy`. Arrays stored as float64 are narrowed
//! to float32, which is what the graphs take.

use std::fs::File;
use std::io::{Read, Seek};
use std::path::Path;

use ndarray::ArrayD;
use ndarray_npy::{NpzReader, ReadNpyExt};

use super::{GenerateError, Result};

fn invalid(path: &Path, msg: impl std::fmt::Display) -> GenerateError {
    GenerateError::Invalid(format!("{}: {msg}", path.display()))
}

fn flat(a: ArrayD<f32>) -> (Vec<usize>, Vec<f32>) {
    let shape = a.shape().to_vec();
    // `iter` walks in logical (C) order whatever the file's layout.
    (shape, a.iter().copied().collect())
}

/// Reads a float32 or float64 `.npy` file: its shape and its values in C
/// order.
pub fn read_f32(path: &Path) -> Result<(Vec<usize>, Vec<f32>)> {
    let open = || File::open(path).map_err(|e| invalid(path, format!("cannot read: {e}")));
    match ArrayD::<f32>::read_npy(open()?) {
        Ok(a) => Ok(flat(a)),
        Err(e32) => match ArrayD::<f64>::read_npy(open()?) {
            Ok(a) => Ok(flat(a.mapv(|v| v as f32))),
            Err(_) => Err(invalid(
                path,
                format!("not a float32 or float64 .npy file: {e32}"),
            )),
        },
    }
}

/// An open `.npz` archive.
pub struct Npz<R: Read + Seek> {
    reader: NpzReader<R>,
    names: Vec<String>,
    path: std::path::PathBuf,
}

impl Npz<File> {
    /// Opens `path` (written by `np.savez` or `np.savez_compressed`).
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| invalid(path, format!("cannot read: {e}")))?;
        let mut reader =
            NpzReader::new(file).map_err(|e| invalid(path, format!("not an .npz file: {e}")))?;
        let names = reader
            .names()
            .map_err(|e| invalid(path, format!("not an .npz file: {e}")))?;
        Ok(Npz {
            reader,
            names,
            path: path.to_path_buf(),
        })
    }
}

impl<R: Read + Seek> Npz<R> {
    /// The array names (without `.npy`).
    pub fn names(&self) -> Vec<&str> {
        self.names
            .iter()
            .map(|n| n.strip_suffix(".npy").unwrap_or(n))
            .collect()
    }

    /// True when the archive has an array `name`.
    pub fn has(&self, name: &str) -> bool {
        self.names().contains(&name)
    }

    /// Reads array `name` (float32 or float64) as its shape and C-order values.
    pub fn read_f32(&mut self, name: &str) -> Result<(Vec<usize>, Vec<f32>)> {
        let Some(entry) = self
            .names
            .iter()
            .find(|n| n.strip_suffix(".npy").unwrap_or(n) == name)
            .cloned()
        else {
            return Err(invalid(
                &self.path,
                format!("no array \"{name}\"; it has: {}", self.names().join(", ")),
            ));
        };
        match self
            .reader
            .by_name::<ndarray::OwnedRepr<f32>, ndarray::IxDyn>(&entry)
        {
            Ok(a) => Ok(flat(a)),
            Err(e32) => match self
                .reader
                .by_name::<ndarray::OwnedRepr<f64>, ndarray::IxDyn>(&entry)
            {
                Ok(a) => Ok(flat(a.mapv(|v| v as f32))),
                Err(_) => Err(invalid(
                    &self.path,
                    format!("array \"{name}\" is not float32 or float64: {e32}"),
                )),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::{Array2, Array3};
    use ndarray_npy::{NpzWriter, WriteNpyExt};

    #[test]
    fn reads_npy_of_both_widths() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        let a = Array2::from_shape_fn((2, 3), |(i, j)| (i * 3 + j) as f64 * 0.5);
        a.write_npy(File::create(&p).unwrap()).unwrap();
        let (shape, v) = read_f32(&p).unwrap();
        assert_eq!(shape, vec![2, 3]);
        assert_eq!(v, vec![0.0, 0.5, 1.0, 1.5, 2.0, 2.5]);
        // Fortran order still comes back in C order.
        let f = a.mapv(|x| x as f32).reversed_axes();
        f.write_npy(File::create(&p).unwrap()).unwrap();
        let (shape, v) = read_f32(&p).unwrap();
        assert_eq!(shape, vec![3, 2]);
        assert_eq!(v, vec![0.0, 1.5, 0.5, 2.0, 1.0, 2.5]);
        std::fs::write(&p, b"not numpy").unwrap();
        let e = read_f32(&p).unwrap_err().to_string();
        assert!(e.contains("a.npy") && e.contains(".npy file"), "{e}");
    }

    #[test]
    fn reads_compressed_npz() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.npz");
        let mut w = NpzWriter::new_compressed(File::create(&p).unwrap());
        w.add_array("intrinsics", &Array3::<f32>::ones((2, 3, 3)))
            .unwrap();
        w.finish().unwrap();
        let mut z = Npz::open(&p).unwrap();
        assert!(z.has("intrinsics") && !z.has("depth"));
        let (shape, v) = z.read_f32("intrinsics").unwrap();
        assert_eq!((shape, v.len()), (vec![2, 3, 3], 18));
        let e = z.read_f32("depth").unwrap_err().to_string();
        assert!(
            e.contains("no array \"depth\"") && e.contains("intrinsics"),
            "{e}"
        );
    }
}
