//! The matrix exponential of a fixed-size matrix without `std`.
//!
//! nalgebra's `Matrix::exp` (scaling and squaring with Padé approximants, Al-Mohy and Higham
//! 2009, after SciPy's `expm`) is only compiled with nalgebra's `std` feature. This is the same
//! algorithm, transcribed from nalgebra 0.35 `src/linalg/exp.rs` (Apache-2.0, © the nalgebra
//! authors) for `f64` fixed-size matrices: every matrix operation is nalgebra's own and appears in
//! the same order with the same constants, so the result has the very bits of `Matrix::exp`. The
//! scalar functions that only choose the Padé degree and the scaling (`powf`, `log2`, `ceil`)
//! come from `libm` through [`crate::math`]; they decide between branches, they do not enter the
//! result.

use nalgebra::{Const, DimMin, SMatrix};

/// `n!` for `n <= 34`.
fn factorial(n: usize) -> u128 {
    (1..=n as u128).product()
}

/// 1-norm of the `p`-th power of the non-negative matrix `a`.
fn onenorm_matrix_power_nonm<const K: usize>(a: &SMatrix<f64, K, K>, p: usize) -> f64 {
    let mut v = SMatrix::<f64, K, 1>::repeat(1.0);
    let m = a.transpose();
    for _ in 0..p {
        v = m * v;
    }
    v.max()
}

fn ell<const K: usize>(a: &SMatrix<f64, K, K>, m: usize) -> u64 {
    let a_abs = a.map(|x| x.abs());
    let a_abs_onenorm = onenorm_matrix_power_nonm(&a_abs, 2 * m + 1);
    if a_abs_onenorm == 0.0 {
        return 0;
    }
    let m_factorial = factorial(m);
    let choose_2m_m = factorial(2 * m) / (m_factorial * m_factorial);
    let abs_c_recip = choose_2m_m * factorial(2 * m + 1);
    let alpha = a_abs_onenorm / a.one_norm();
    let alpha = alpha / abs_c_recip as f64;
    let u = crate::math::powf(2.0, -53.0);
    let log2_alpha_div_u = crate::math::log2(alpha / u);
    let value = crate::math::ceil(log2_alpha_div_u / (2.0 * m as f64));
    if value > 0.0 {
        value as u64
    } else {
        0
    }
}

fn solve_p_q<const K: usize>(u: SMatrix<f64, K, K>, v: SMatrix<f64, K, K>) -> SMatrix<f64, K, K>
where
    Const<K>: DimMin<Const<K>, Output = Const<K>>,
{
    let p = u + v;
    let q = v - u;
    // The Padé denominator is singular only for non-finite input: NaN then, not a panic.
    q.lu()
        .solve(&p)
        .unwrap_or_else(|| SMatrix::repeat(f64::NAN))
}

/// Powers of `A` computed once, on demand.
struct Powers<const K: usize> {
    ident: SMatrix<f64, K, K>,
    a: SMatrix<f64, K, K>,
    a2: SMatrix<f64, K, K>,
    a4: SMatrix<f64, K, K>,
    a6: SMatrix<f64, K, K>,
    a8: Option<SMatrix<f64, K, K>>,
    a10: Option<SMatrix<f64, K, K>>,
}

fn root_norm<const K: usize>(m: &SMatrix<f64, K, K>, p: f64) -> f64 {
    crate::math::powf(m.one_norm(), p)
}

impl<const K: usize> Powers<K> {
    fn a8(&mut self) -> SMatrix<f64, K, K> {
        *self.a8.get_or_insert_with(|| self.a6 * self.a2)
    }
    fn a10(&mut self) -> SMatrix<f64, K, K> {
        *self.a10.get_or_insert_with(|| self.a6 * self.a4)
    }

    fn pade3(&self) -> (SMatrix<f64, K, K>, SMatrix<f64, K, K>) {
        let b = [120.0, 60.0, 12.0, 1.0];
        let u = self.a * (self.a2 * b[3] + self.ident * b[1]);
        let v = self.a2 * b[2] + self.ident * b[0];
        (u, v)
    }

    fn pade5(&self) -> (SMatrix<f64, K, K>, SMatrix<f64, K, K>) {
        let b = [30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0];
        let u = self.a * (self.a4 * b[5] + self.a2 * b[3] + self.ident * b[1]);
        let v = self.a4 * b[4] + self.a2 * b[2] + self.ident * b[0];
        (u, v)
    }

    fn pade7(&self) -> (SMatrix<f64, K, K>, SMatrix<f64, K, K>) {
        let b = [
            17_297_280.0,
            8_648_640.0,
            1_995_840.0,
            277_200.0,
            25_200.0,
            1_512.0,
            56.0,
            1.0,
        ];
        let u = self.a * (self.a6 * b[7] + self.a4 * b[5] + self.a2 * b[3] + self.ident * b[1]);
        let v = self.a6 * b[6] + self.a4 * b[4] + self.a2 * b[2] + self.ident * b[0];
        (u, v)
    }

    fn pade9(&mut self) -> (SMatrix<f64, K, K>, SMatrix<f64, K, K>) {
        let b = [
            17_643_225_600.0,
            8_821_612_800.0,
            2_075_673_600.0,
            302_702_400.0,
            30_270_240.0,
            2_162_160.0,
            110_880.0,
            3_960.0,
            90.0,
            1.0,
        ];
        let a8 = self.a8();
        let u = self.a
            * (a8 * b[9] + self.a6 * b[7] + self.a4 * b[5] + self.a2 * b[3] + self.ident * b[1]);
        let v = a8 * b[8] + self.a6 * b[6] + self.a4 * b[4] + self.a2 * b[2] + self.ident * b[0];
        (u, v)
    }

    fn pade13_scaled(&self, s: u64) -> (SMatrix<f64, K, K>, SMatrix<f64, K, K>) {
        let b = [
            64_764_752_532_480_000.0,
            32_382_376_266_240_000.0,
            7_771_770_303_897_600.0,
            1_187_353_796_428_800.0,
            129_060_195_264_000.0,
            10_559_470_521_600.0,
            670_442_572_800.0,
            33_522_128_640.0,
            1_323_241_920.0,
            40_840_800.0,
            960_960.0,
            16_380.0,
            182.0,
            1.0,
        ];
        let s = s as f64;
        let pow2 = |e: f64| crate::math::powf(2.0, e);
        let mb = self.a * pow2(-s);
        let mb2 = self.a2 * pow2(-2.0 * s);
        let mb4 = self.a4 * pow2(-4.0 * s);
        let mb6 = self.a6 * pow2(-6.0 * s);
        let u2 = mb6 * (mb6 * b[13] + mb4 * b[11] + mb2 * b[9]);
        let u = mb * (u2 + mb6 * b[7] + mb4 * b[5] + mb2 * b[3] + self.ident * b[1]);
        let v2 = mb6 * (mb6 * b[12] + mb4 * b[10] + mb2 * b[8]);
        let v = v2 + mb6 * b[6] + mb4 * b[4] + mb2 * b[2] + self.ident * b[0];
        (u, v)
    }
}

/// `e^A` for a fixed-size square matrix (bit-identical to nalgebra's `Matrix::exp`).
pub fn expm<const K: usize>(a: &SMatrix<f64, K, K>) -> SMatrix<f64, K, K>
where
    Const<K>: DimMin<Const<K>, Output = Const<K>>,
{
    if K == 1 {
        return a.map(crate::math::exp);
    }
    let a2 = a * a;
    let a4 = a2 * a2;
    let a6 = a4 * a2;
    let mut h = Powers {
        ident: SMatrix::identity(),
        a: *a,
        a2,
        a4,
        a6,
        a8: None,
        a10: None,
    };
    // nalgebra asks for exact norms, so its "loose" and "tight" bounds are the same numbers.
    let d4 = root_norm(&h.a4, 0.25);
    let d6 = root_norm(&h.a6, 1.0 / 6.0);

    let eta_1 = d4.max(d6);
    if eta_1 < 1.495_585_217_958_292e-2 && ell(&h.a, 3) == 0 {
        let (u, v) = h.pade3();
        return solve_p_q(u, v);
    }
    let eta_2 = d4.max(d6);
    if eta_2 < 2.539_398_330_063_23e-1 && ell(&h.a, 5) == 0 {
        let (u, v) = h.pade5();
        return solve_p_q(u, v);
    }
    let d8 = root_norm(&h.a8(), 1.0 / 8.0);
    let eta_3 = d6.max(d8);
    if eta_3 < 9.504_178_996_162_932e-1 && ell(&h.a, 7) == 0 {
        let (u, v) = h.pade7();
        return solve_p_q(u, v);
    }
    if eta_3 < 2.097_847_961_257_068e0 && ell(&h.a, 9) == 0 {
        let (u, v) = h.pade9();
        return solve_p_q(u, v);
    }
    let d10 = root_norm(&h.a10(), 1.0 / 10.0);
    let eta_4 = d8.max(d10);
    let eta_5 = eta_3.min(eta_4);
    let theta_13 = 4.25;
    let mut s = if eta_5 == 0.0 {
        0
    } else {
        let l2 = crate::math::ceil(crate::math::log2(eta_5 / theta_13));
        if l2 < 0.0 {
            0
        } else {
            l2 as u64
        }
    };
    s += ell(&(h.a * crate::math::powf(2.0, -(s as f64))), 13);
    let (u, v) = h.pade13_scaled(s);
    let mut x = solve_p_q(u, v);
    for _ in 0..s {
        x = x * x;
    }
    x
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::expm;
    use nalgebra::{Matrix2, Matrix3, Matrix5};

    /// Same bits as nalgebra's `exp` (built here with std) across the Padé branches: tiny, small,
    /// medium and large norms, including the scaled degree-13 path.
    #[test]
    fn matches_nalgebra_exp_bit_for_bit() {
        let base = Matrix5::from_fn(|i, j| {
            let v = (i as f64 + 1.0) * 0.37 - (j as f64) * 0.21;
            if (i + j) % 3 == 0 {
                -v
            } else {
                v * 1.3
            }
        });
        for scale in [1e-6, 1e-3, 1e-2, 0.1, 0.5, 1.0, 3.0, 10.0, 250.0] {
            let m = base * scale;
            assert_eq!(expm(&m), m.exp(), "scale {scale}");
        }
        let r = Matrix2::new(0.0, 1.0, -1.0, 0.0) * 0.25;
        assert_eq!(expm(&r), r.exp());
        let c = Matrix3::new(0.0, 1.0, 0.0, 0.0, -1e5, 1.0, 0.0, 0.0, 0.0) * 5e-4;
        assert_eq!(expm(&c), c.exp());
    }
}
