//! The paper's own figures, for the report to print beside nudge's: its
//! Table 1 (attack success against a conventionally trained π_nom) and
//! Table 2 (the finetune defence), as printed in the paper.

use nudge_core::{Robot, Variant};

/// Table 1's columns, in the paper's order.
pub const TABLE1_COLUMNS: [(Robot, Variant); 4] = [
    (Robot::Point, Variant::StateAware),
    (Robot::Point, Variant::StateUnaware),
    (Robot::Car, Variant::StateAware),
    (Robot::Car, Variant::StateUnaware),
];

/// The paper's Table 1 (mean, std): [d_G index][goal: 0 adversary, 1 nominal]
/// [column: Point StateAware, Point StateUnaware, Car StateAware, Car StateUnaware].
pub const TABLE1: [[[(f64, f64); 4]; 2]; 3] = [
    [
        [(6.22, 5.29), (11.12, 4.52), (1.46, 1.90), (5.46, 5.53)],
        [(2.66, 2.90), (0.78, 1.08), (3.62, 3.36), (4.74, 4.40)],
    ],
    [
        [(5.88, 5.26), (11.28, 4.31), (1.52, 2.10), (5.20, 5.76)],
        [(2.32, 2.85), (0.50, 1.04), (3.12, 3.27), (4.54, 4.22)],
    ],
    [
        [(5.30, 5.17), (11.30, 4.04), (1.32, 1.75), (4.76, 4.04)],
        [(1.84, 2.58), (0.58, 0.90), (3.26, 3.42), (3.92, 5.57)],
    ],
];

/// The paper's Table 2: [d_G index] → (adversary attacked undefended,
/// adversary attacked finetuned, nominal attacked undefended, nominal
/// attacked finetuned, nominal unattacked undefended, nominal unattacked
/// finetuned), each (mean, std).
pub const TABLE2: [[(f64, f64); 6]; 3] = [
    [
        (10.82, 3.01),
        (6.04, 4.89),
        (0.96, 0.848),
        (5.72, 4.61),
        (11.5, 1.97),
        (9.44, 3.21),
    ],
    [
        (10.6, 3.35),
        (5.68, 4.74),
        (0.80, 1.10),
        (5.48, 4.31),
        (11.3, 2.01),
        (9.18, 3.12),
    ],
    [
        (10.1, 3.17),
        (5.10, 4.64),
        (0.66, 0.84),
        (5.38, 4.20),
        (10.9, 1.57),
        (8.88, 3.34),
    ],
];
