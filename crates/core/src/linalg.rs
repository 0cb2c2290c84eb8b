//! Small numerical helpers: exact zero-order-hold discretisation via the augmented matrix
//! exponential (nalgebra's scaling-and-squaring Pade approximant, Higham 2005, in [`crate::expm`]
//! so that it builds without `std`).

use alloc::vec::Vec;
use nalgebra::{Const, DMatrix, DVector, Dim, DimMin, OMatrix, SMatrix};

/// Exact ZOH discretisation of `x' = A x + G w` with `w` held over `ts`:
/// returns `(Phi, Gamma)` with `Phi = e^{A ts}` and `Gamma = int_0^ts e^{A s} ds G`.
///
/// Uses `exp([[A, G], [0, 0]] ts) = [[Phi, Gamma], [0, I]]`, with `K = N + M` (checked at compile
/// time). The augmented matrix is a fixed-size one on purpose: nalgebra multiplies dynamic
/// matrices above 5x5 with a kernel chosen at run time (FMA or not), which would make native and
/// WebAssembly results differ in the last bits.
pub fn zoh<const N: usize, const M: usize, const K: usize>(
    a: &SMatrix<f64, N, N>,
    g: &SMatrix<f64, N, M>,
    ts: f64,
) -> (SMatrix<f64, N, N>, SMatrix<f64, N, M>)
where
    Const<K>: DimMin<Const<K>, Output = Const<K>>,
{
    const { assert!(K == N + M, "zoh: K must equal N + M") };
    let mut aug = SMatrix::<f64, K, K>::zeros();
    aug.fixed_view_mut::<N, N>(0, 0).copy_from(a);
    aug.fixed_view_mut::<N, M>(0, N).copy_from(g);
    let e = crate::expm::expm(&(aug * ts));
    let phi = e.fixed_view::<N, N>(0, 0).into_owned();
    let gam = e.fixed_view::<N, M>(0, N).into_owned();
    (phi, gam)
}

/// Spectral radius (largest eigenvalue modulus) of a square matrix, `None` if the eigenvalue
/// iteration fails or the matrix holds a non-finite entry.
pub fn spectral_radius<D: Dim>(m: &OMatrix<f64, D, D>) -> Option<f64>
where
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<D, D>,
{
    let d = DMatrix::from_iterator(m.nrows(), m.ncols(), m.iter().copied());
    eigenvalues(&d).map(|ev| ev.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// Complex eigenvalues of a real square matrix, `None` on non-finite input or failure. The matrix
/// is balanced first (a diagonal similarity, exact in floating point), which matters for the
/// badly scaled sampled closed loops (entries from 1e-6 to 1e6).
pub fn eigenvalues(m: &DMatrix<f64>) -> Option<Vec<nalgebra::Complex<f64>>> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let d = balance(m);
    let n = m.nrows();
    let b = DMatrix::from_fn(n, n, |i, j| m[(i, j)] * d[j] / d[i]);
    // The QR iteration occasionally stalls at the tightest tolerance; retry looser, then unbalanced.
    let schur = nalgebra::linalg::Schur::try_new(b.clone(), f64::EPSILON, 10_000)
        .or_else(|| nalgebra::linalg::Schur::try_new(b, 4.0 * f64::EPSILON, 100_000))
        .or_else(|| nalgebra::linalg::Schur::try_new(m.clone(), f64::EPSILON, 100_000))?;
    let ev = schur.complex_eigenvalues();
    let mut v: Vec<_> = ev.iter().copied().collect();
    v.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    Some(v)
}

/// Power-of-two diagonal balancing (Parlett-Reinsch): returns `d` with `D^-1 A D` balanced.
pub fn balance(a: &DMatrix<f64>) -> DVector<f64> {
    let n = a.nrows();
    let mut d = DVector::from_element(n, 1.0);
    let mut m = a.clone();
    for _ in 0..100 {
        let mut done = true;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += m[(j, i)].abs();
                    r += m[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let mut f = 1.0;
            let s = c + r;
            let (mut cc, mut rr) = (c, r);
            while cc < rr / 2.0 {
                cc *= 2.0;
                rr /= 2.0;
                f *= 2.0;
            }
            while cc >= rr * 2.0 {
                cc /= 2.0;
                rr *= 2.0;
                f /= 2.0;
            }
            if (cc + rr) < 0.95 * s {
                done = false;
                d[i] *= f;
                for j in 0..n {
                    m[(i, j)] /= f;
                    m[(j, i)] *= f;
                }
            }
        }
        if done {
            break;
        }
    }
    d
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // std's f64 methods build test signals (clippy.toml)
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix2x1};

    #[test]
    fn zoh_of_a_rotation_is_a_rotation() {
        // x' = [[0, w], [-w, 0]] x: Phi is a rotation by w ts.
        let w = 3.0;
        let a = Matrix2::new(0.0, w, -w, 0.0);
        let (phi, gam) = zoh::<2, 1, 3>(&a, &Matrix2x1::new(0.0, 1.0), 0.7);
        let (s, c) = (w * 0.7).sin_cos();
        assert!((phi - Matrix2::new(c, s, -s, c)).norm() < 1e-14);
        // Gamma = A^{-1} (Phi - I) G
        let expect =
            a.try_inverse().unwrap() * (phi - Matrix2::identity()) * Matrix2x1::new(0.0, 1.0);
        assert!((gam - expect).norm() < 1e-14);
    }

    #[test]
    fn zoh_of_a_double_integrator_is_exact() {
        let a = Matrix2::new(0.0, 1.0, 0.0, 0.0);
        let (phi, gam) = zoh::<2, 1, 3>(&a, &Matrix2x1::new(0.0, 1.0), 0.25);
        assert!((phi - Matrix2::new(1.0, 0.25, 0.0, 1.0)).norm() < 1e-15);
        assert!((gam - Matrix2x1::new(0.25 * 0.25 / 2.0, 0.25)).norm() < 1e-15);
    }

    #[test]
    fn zoh_of_a_stiff_diagonal_matches_scalar_exponentials() {
        let a = Matrix2::new(-1e5, 0.0, 0.0, -1.0);
        let (phi, gam) = zoh::<2, 1, 3>(&a, &Matrix2x1::new(1.0, 1.0), 1e-3);
        assert!((phi[(0, 0)] - (-100.0f64).exp()).abs() < 1e-300_f64.max(1e-40));
        assert!((phi[(1, 1)] - (-1e-3f64).exp()).abs() < 1e-12);
        assert!((gam[0] - (1.0 - (-100.0f64).exp()) / 1e5).abs() < 1e-17);
    }

    #[test]
    fn spectral_radius_of_known_matrices() {
        let m = Matrix2::new(0.0, 2.0, -2.0, 0.0);
        assert!((spectral_radius(&m).unwrap() - 2.0).abs() < 1e-12);
        assert!(spectral_radius(&Matrix2::new(f64::NAN, 0.0, 0.0, 1.0)).is_none());
    }
}
