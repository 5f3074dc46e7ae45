//! Generated from the masks in structure/mod.rs by its test `products_rs_is_generated_from_the_masks`
//! (`UPDATE_GENERATED=1 cargo test --release --lib products_rs` rewrites it): do not edit.
//! Each entry of c = a b lists its terms `[i, j; k...]`, k ascending; `[i, j, j + 1; k...]` two adjacent entries
//! side by side, over the union of their terms.

#[rustfmt::skip]
product! {
    /// c = a b for a and b on the pram-aware pattern (`AWARE`): 134 terms.
    aware, 11:
    [0, 0, 1; 0, 1],
    [0, 2, 3; 0, 1, 2, 3, 4],
    [0, 4, 5; 0, 1, 4, 5, 6],
    [0, 6, 7; 0, 1, 5, 6, 7, 8, 9],
    [0, 8, 9; 0, 1, 5, 6, 8, 9],
    [0, 10; 0, 1, 10],
    [1, 0, 1; 0, 1],
    [1, 2, 3; 0, 1, 2, 3, 4],
    [1, 4, 5; 0, 1, 4, 5, 6],
    [1, 6, 7; 0, 1, 5, 6, 7, 8, 9],
    [1, 8, 9; 0, 1, 5, 6, 8, 9],
    [1, 10; 0, 1, 10],
    [2, 2; 2],
    [3, 2, 3; 2, 3],
    [4, 2, 3; 2, 3, 4],
    [4, 4; 4],
    [5, 5; 5],
    [5, 7, 8; 5, 7, 8, 9],
    [5, 9; 5, 9],
    [6, 5, 6; 5, 6],
    [6, 7, 8; 5, 6, 7, 8, 9],
    [6, 9; 5, 6, 9],
    [7, 7; 7],
    [8, 7, 8; 7, 8],
    [9, 7, 8; 7, 8, 9],
    [9, 9; 9],
    [10, 10; 10],
}

#[rustfmt::skip]
product! {
    /// c = a b for a and b on the pram-unaware pattern (`UNAWARE_COMPACT`): 67 terms.
    unaware, 8:
    [0, 0, 1; 0, 1],
    [0, 2, 3; 0, 1, 2, 3, 4],
    [0, 4, 5; 0, 1, 4, 5, 6],
    [0, 6, 7; 0, 1, 6, 7],
    [1, 0, 1; 0, 1],
    [1, 2, 3; 0, 1, 2, 3, 4],
    [1, 4, 5; 0, 1, 4, 5, 6],
    [1, 6, 7; 0, 1, 6, 7],
    [2, 2; 2],
    [3, 2, 3; 2, 3],
    [4, 2, 3; 2, 3, 4],
    [4, 4; 4],
    [5, 5; 5],
    [6, 5, 6; 5, 6],
    [7, 7; 7],
}
