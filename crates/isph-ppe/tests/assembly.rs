//! Assembly tests: duplicates, self couplings, exact symmetry, row sums,
//! invalid input, thread-count independence.

mod common;

use common::{rgg, Rng};
use isph_ppe::{assemble, assemble_reusing, Couplings, PpeError, PpeMatrix};

fn entry(a: &PpeMatrix, i: usize, j: usize) -> Option<f64> {
    let (s, e) = (a.row_ptr()[i], a.row_ptr()[i + 1]);
    a.col_idx()[s..e]
        .binary_search(&j)
        .ok()
        .map(|p| a.values()[s + p])
}

#[test]
fn duplicates_summed_self_dropped_one_sided_halved() {
    // Row 0: (1, 2.0) twice, self coupling (0, 5.0), (2, 1.0).
    // Row 1: (0, 4.0). Row 2: nothing (one-sided coupling 0–2).
    let offsets = [0, 4, 5, 5];
    let cols = [1u32, 0, 1, 2, 0];
    let coeffs = [2.0, 5.0, 2.0, 1.0, 4.0];
    let a = assemble(&Couplings {
        n: 3,
        offsets: &offsets,
        cols: &cols,
        coeffs: &coeffs,
        dirichlet_diag: None,
    })
    .unwrap();
    // m_01 = 2 + 2 = 4, m_10 = 4 → c̄ = 4; m_02 = 1, m_20 = 0 → c̄ = 0.5.
    assert_eq!(entry(&a, 0, 1), Some(-4.0));
    assert_eq!(entry(&a, 1, 0), Some(-4.0));
    assert_eq!(entry(&a, 0, 2), Some(-0.5));
    assert_eq!(entry(&a, 2, 0), Some(-0.5));
    assert_eq!(entry(&a, 1, 2), None);
    assert_eq!(a.diag(), &[4.5, 4.0, 0.5]);
    assert_eq!(a.nnz(), 7);
    assert!(!a.has_dirichlet());
}

#[test]
fn dirichlet_diag_added() {
    let offsets = [0, 1, 2];
    let cols = [1u32, 0];
    let coeffs = [1.0, 1.0];
    let d = [0.0, 3.0];
    let a = assemble(&Couplings {
        n: 2,
        offsets: &offsets,
        cols: &cols,
        coeffs: &coeffs,
        dirichlet_diag: Some(&d),
    })
    .unwrap();
    assert_eq!(a.diag(), &[1.0, 4.0]);
    assert!(a.has_dirichlet());
}

/// Random asymmetric couplings with duplicates and self couplings.
fn random_couplings(n: usize, per_row: usize, seed: u64) -> (Vec<usize>, Vec<u32>, Vec<f64>) {
    let mut rng = Rng(seed);
    let mut offsets = vec![0];
    let mut cols = Vec::new();
    let mut coeffs = Vec::new();
    for a in 0..n {
        for _ in 0..per_row {
            // Local neighbourhood so that duplicates and self hits are common.
            let off = (rng.next_u64() % 11) as i64 - 5;
            let b = (a as i64 + off).rem_euclid(n as i64) as u32;
            cols.push(b);
            coeffs.push(rng.f64() * 10.0);
        }
        offsets.push(cols.len());
    }
    (offsets, cols, coeffs)
}

#[test]
fn exact_symmetry_and_zero_row_sums() {
    let (offsets, cols, coeffs) = random_couplings(5000, 12, 7);
    let c = Couplings {
        n: 5000,
        offsets: &offsets,
        cols: &cols,
        coeffs: &coeffs,
        dirichlet_diag: None,
    };
    let a = assemble(&c).unwrap();
    for i in 0..a.n() {
        let (s, e) = (a.row_ptr()[i], a.row_ptr()[i + 1]);
        assert!(a.col_idx()[s..e].windows(2).all(|w| w[0] < w[1]));
        let mut off = 0.0;
        for k in s..e {
            let j = a.col_idx()[k];
            let v = a.values()[k];
            // Bitwise symmetry.
            assert_eq!(entry(&a, j, i).map(f64::to_bits), Some(v.to_bits()));
            if j != i {
                assert!(v <= 0.0);
                off += v;
            }
        }
        let d = a.diag()[i];
        // Row sum = diag − Σ c̄ evaluated in a different summation order than
        // assembly: only rounding of a ~12-term sum remains (16 ulp of diag).
        assert!((d + off).abs() <= 16.0 * f64::EPSILON * d, "row {i}");
    }
}

/// Reusing the storage of another (larger or smaller) matrix gives the same
/// matrix as a fresh assembly.
#[test]
fn reused_storage_gives_identical_matrix() {
    let bits = |a: &PpeMatrix| a.values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    for (old_side, side) in [(60, 40), (30, 50)] {
        let p = rgg(side, 2.6, 0.4, true, 5);
        let old = assemble(&rgg(old_side, 2.6, 0.4, true, 6).couplings()).unwrap();
        let fresh = assemble(&p.couplings()).unwrap();
        let reused = assemble_reusing(&p.couplings(), Some(old)).unwrap();
        assert_eq!(fresh.row_ptr(), reused.row_ptr());
        assert_eq!(fresh.col_idx(), reused.col_idx());
        assert_eq!(bits(&fresh), bits(&reused));
        assert_eq!(fresh.diag(), reused.diag());
        assert_eq!(fresh.diag_pos(), reused.diag_pos());
    }
}

#[test]
fn assembly_is_thread_count_independent() {
    let p = rgg(120, 2.6, 0.4, true, 3);
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
            .install(|| assemble(&p.couplings()).unwrap())
    };
    let (a1, a2) = (run(1), run(2));
    assert_eq!(a1.row_ptr(), a2.row_ptr());
    assert_eq!(a1.col_idx(), a2.col_idx());
    let bits = |a: &PpeMatrix| a.values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a1), bits(&a2));
}

#[test]
fn invalid_input_is_rejected() {
    let ok_off = [0usize, 1, 2];
    let ok_cols = [1u32, 0];
    let ok_coef = [1.0, 1.0];
    let base = Couplings {
        n: 2,
        offsets: &ok_off,
        cols: &ok_cols,
        coeffs: &ok_coef,
        dirichlet_diag: None,
    };
    assert!(assemble(&base).is_ok());

    let short = [0usize, 1];
    let e = assemble(&Couplings {
        offsets: &short,
        ..base
    })
    .unwrap_err();
    assert!(
        matches!(
            e,
            PpeError::LengthMismatch {
                what: "offsets",
                ..
            }
        ),
        "{e}"
    );

    let dec = [0usize, 2, 1];
    let e = assemble(&Couplings {
        offsets: &dec,
        ..base
    })
    .unwrap_err();
    assert!(matches!(e, PpeError::InvalidOffsets(_)), "{e}");

    let bad_end = [0usize, 1, 1];
    let e = assemble(&Couplings {
        offsets: &bad_end,
        ..base
    })
    .unwrap_err();
    assert!(matches!(e, PpeError::InvalidOffsets(_)), "{e}");

    let oob = [1u32, 2];
    let e = assemble(&Couplings { cols: &oob, ..base }).unwrap_err();
    assert_eq!(
        e,
        PpeError::ColumnOutOfRange {
            row: 1,
            col: 2,
            n: 2
        }
    );

    let nan = [1.0, f64::NAN];
    let e = assemble(&Couplings {
        coeffs: &nan,
        ..base
    })
    .unwrap_err();
    assert_eq!(
        e,
        PpeError::NonFinite {
            what: "coupling",
            index: 1
        }
    );

    let neg = [-1.0, 1.0];
    let e = assemble(&Couplings {
        coeffs: &neg,
        ..base
    })
    .unwrap_err();
    assert!(matches!(
        e,
        PpeError::NegativeCoefficient {
            what: "coupling",
            index: 0,
            ..
        }
    ));

    let short_coef = [1.0];
    let e = assemble(&Couplings {
        coeffs: &short_coef,
        ..base
    })
    .unwrap_err();
    assert!(
        matches!(e, PpeError::LengthMismatch { what: "coeffs", .. }),
        "{e}"
    );

    let d_bad = [0.0, f64::INFINITY];
    let e = assemble(&Couplings {
        dirichlet_diag: Some(&d_bad),
        ..base
    })
    .unwrap_err();
    assert_eq!(
        e,
        PpeError::NonFinite {
            what: "dirichlet_diag",
            index: 1
        }
    );

    let d_neg = [0.0, -2.0];
    let e = assemble(&Couplings {
        dirichlet_diag: Some(&d_neg),
        ..base
    })
    .unwrap_err();
    assert!(matches!(
        e,
        PpeError::NegativeCoefficient {
            what: "dirichlet_diag",
            ..
        }
    ));

    let d_short = [0.0];
    let e = assemble(&Couplings {
        dirichlet_diag: Some(&d_short),
        ..base
    })
    .unwrap_err();
    assert!(matches!(
        e,
        PpeError::LengthMismatch {
            what: "dirichlet_diag",
            ..
        }
    ));
}

#[test]
fn empty_problem() {
    let off = [0usize];
    let a = assemble(&Couplings {
        n: 0,
        offsets: &off,
        cols: &[],
        coeffs: &[],
        dirichlet_diag: None,
    })
    .unwrap();
    assert_eq!(a.n(), 0);
    assert_eq!(a.nnz(), 0);
}
