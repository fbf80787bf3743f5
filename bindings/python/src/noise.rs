//! `Gaussian`: noise as an upper-triangular square-root information matrix S (Σ⁻¹ = SᵀS).

use crate::convert::{from_dmatrix, matrix, vector};
use crate::errors::IntoPyResult;
use pyo3::prelude::*;

/// A noise dimension from Python: `ValueError` (not `OverflowError`) when negative or huge (the
/// library then refuses dimensions above its maximum).
fn dimension(dim: &Bound<'_, PyAny>) -> PyResult<usize> {
    let d = crate::convert::count(dim, "dim")?;
    usize::try_from(d).map_err(|_| crate::errors::invalid(format!("dim {d} does not fit this platform's sizes")))
}

/// Gaussian noise, stored as the upper-triangular square-root information S (Σ⁻¹ = SᵀS); the
/// whitened error of a factor is S e.
#[pyclass(module = "isam._isam", frozen, from_py_object)]
#[derive(Clone)]
pub struct Gaussian {
    pub inner: isam::noise::Gaussian,
}

#[pymethods]
impl Gaussian {
    /// Independent components with standard deviations `sigmas`.
    #[staticmethod]
    fn from_sigmas(sigmas: &Bound<'_, PyAny>) -> PyResult<Self> {
        let s = vector(sigmas, None, "sigmas")?;
        Ok(Gaussian {
            inner: isam::noise::Gaussian::from_sigmas(&s).py()?,
        })
    }
    /// From a symmetric positive definite covariance matrix Σ.
    #[staticmethod]
    fn from_covariance(covariance: &Bound<'_, PyAny>) -> PyResult<Self> {
        let m = matrix(covariance, "covariance")?;
        Ok(Gaussian {
            inner: isam::noise::Gaussian::from_covariance(&m).py()?,
        })
    }
    /// From a symmetric positive definite information matrix Σ⁻¹.
    #[staticmethod]
    fn from_information(information: &Bound<'_, PyAny>) -> PyResult<Self> {
        let m = matrix(information, "information")?;
        Ok(Gaussian {
            inner: isam::noise::Gaussian::from_information(&m).py()?,
        })
    }
    /// From a square-root information matrix S with SᵀS = Σ⁻¹. An upper-triangular S is used as
    /// given (rows with a negative diagonal flipped); any other square S is reduced to one by QR.
    #[staticmethod]
    fn from_sqrt_information(sqrt_information: &Bound<'_, PyAny>) -> PyResult<Self> {
        let m = matrix(sqrt_information, "sqrt_information")?;
        let upper =
            m.nrows() == m.ncols() && (0..m.nrows()).all(|i| (0..i).all(|j| m[(i, j)] == 0.0));
        let inner = if upper {
            isam::noise::Gaussian::from_sqrt_information(&m)
        } else if m.nrows() == m.ncols() {
            isam::noise::Gaussian::from_sqrt_information_any(&m)
        } else {
            isam::noise::Gaussian::from_sqrt_information(&m)
        };
        Ok(Gaussian { inner: inner.py()? })
    }
    /// `dim` independent components with the same standard deviation.
    #[staticmethod]
    fn isotropic(dim: &Bound<'_, PyAny>, sigma: f64) -> PyResult<Self> {
        let dim = dimension(dim)?;
        Ok(Gaussian {
            inner: isam::noise::Gaussian::isotropic(dim, sigma).py()?,
        })
    }
    /// Unit noise (S = I) of dimension `dim`.
    #[staticmethod]
    fn unit(dim: &Bound<'_, PyAny>) -> PyResult<Self> {
        let dim = dimension(dim)?;
        Ok(Gaussian {
            inner: isam::noise::Gaussian::try_unit(dim).py()?,
        })
    }
    /// The dimension (number of error components).
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    /// S (upper triangular, positive diagonal).
    fn sqrt_information<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_dmatrix(py, &self.inner.sqrt_information())
    }
    /// SᵀS.
    fn information<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_dmatrix(py, &self.inner.information())
    }
    /// (SᵀS)⁻¹.
    fn covariance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_dmatrix(py, &self.inner.covariance())
    }
    /// S e for an error vector e.
    fn whiten<'py>(
        &self,
        py: Python<'py>,
        error: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut e = vector(error, Some(self.inner.dim()), "Gaussian.whiten")?;
        self.inner.whiten_in_place(&mut e);
        Ok(crate::convert::array1(py, e))
    }
    fn __repr__(&self) -> String {
        let n = self.inner.dim();
        let s = self.inner.sqrt_information_row_major();
        let diagonal = (0..n).all(|i| (0..n).all(|j| i == j || s[i * n + j] == 0.0));
        if diagonal && n <= 12 {
            let sigmas: Vec<String> = (0..n).map(|i| crate::geometry::short(1.0 / s[i * n + i])).collect();
            format!("Gaussian(dim={n}, sigmas=[{}])", sigmas.join(", "))
        } else if diagonal {
            format!("Gaussian(dim={n}, diagonal)")
        } else {
            format!("Gaussian(dim={n}, correlated)")
        }
    }
}
