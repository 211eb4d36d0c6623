//! Property test: no input text and no `--set` override makes parsing or
//! validation panic (bounded case count so it runs in CI).
use isph_driver::config::Case;
use proptest::prelude::*;

const TEXTS: [&str; 3] = [
    include_str!("../../../cases/taylor_green/case.ron"),
    include_str!("../../../cases/poiseuille/case.ron"),
    include_str!("../../../cases/channel_rdf/case.ron"),
];

const PATHS: [&str; 16] = [
    "reynolds",
    "resolution",
    "t_end",
    "kernel.h_over_dx",
    "kernel.kind",
    "time.fixed_dt",
    "time.cfl",
    "ppe.solver",
    "ppe.rtol",
    "walls.0.normal",
    "walls.5",
    "driving",
    "driving.gamma",
    "analysis.times",
    "domain.hi",
    "nonsense.path",
];
const VALUES: [&str; 16] = [
    "0",
    "-1",
    "1e308",
    "NaN",
    "inf",
    "\"x\"",
    "(1.0, 2.0)",
    "[0.1, 2.0]",
    "Cholesky",
    "Some(1e-3)",
    "None",
    "true",
    "Relaxed((flow_rate: 1.0, gamma: 0.1, initial_force: 1.0))",
    "()",
    "(",
    "1e-300",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn mutated_case_text_never_panics(which in 0usize..3, edits in prop::collection::vec((0usize..4000, 0u8..4, any::<u8>()), 1..6)) {
        let mut bytes = TEXTS[which].as_bytes().to_vec();
        for (pos, op, byte) in edits {
            if bytes.is_empty() { break; }
            let p = pos % bytes.len();
            match op {
                0 => bytes[p] = byte,
                1 => { bytes.remove(p); }
                2 => bytes.insert(p, byte),
                _ => bytes.truncate(p),
            }
        }
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(c) = Case::from_ron(&text, "fuzz.ron") {
            let _ = c.validate("fuzz.ron");
        }
    }

    #[test]
    fn random_overrides_never_panic(which in 0usize..3, sets in prop::collection::vec((0usize..16, 0usize..16), 1..4), raw in "[a-z._0-9]{0,12}=[-a-zA-Z0-9.()\\[\\], ]{0,16}") {
        let mut c = Case::from_ron(TEXTS[which], "case.ron").unwrap();
        for (p, v) in sets {
            if let Ok(n) = c.with_override(&format!("{}={}", PATHS[p], VALUES[v])) { c = n; }
        }
        if let Ok(n) = c.with_override(&raw) { c = n; }
        let _ = c.validate("case.ron");
    }
}
