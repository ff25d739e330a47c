use super::*;
use crate::newton::circulant::Precision;

#[test]
fn columns_pair_every_wavevector_with_its_partner_and_share_out_evenly() {
    for (n, parts) in [(10, 3), (7, 2), (8, 3), (5, 1), (4, 3)] {
        let (columns, position) = paired(n, parts);
        let mut all: Vec<usize> = columns.concat();
        all.sort_unstable();
        assert_eq!(all, (0..n).collect::<Vec<_>>(), "n {n}, {parts} parts");
        for cols in &columns {
            for (k, &c) in cols.iter().enumerate() {
                assert!(cols.contains(&((n - c) % n)), "n {n}: {c} without -{c}");
                assert_eq!(position[c], k);
            }
            assert!(cols.len() <= n.div_ceil(parts) + 1, "n {n}: {cols:?}");
        }
    }
}

#[test]
fn one_rank_volume_is_nothing_and_single_precision_halves_it() {
    let one = Blocks::slabs(16, 2, 1);
    assert_eq!(transpose_volume(&one, Precision::Double), vec![0]);
    let two = Blocks::slabs(16, 3, 2);
    let d = transpose_volume(&two, Precision::Double);
    let s = transpose_volume(&two, Precision::Single);
    // Rank 0 (8 planes, 9 columns) sends the 8 x 16 entries of each of rank 1's 7
    // columns of its planes, then the 16 x 8 entries of each of its own 9 columns
    // that lie in rank 1's planes: 2048 complex values, 2 words each.
    assert_eq!(d[0], 2 * 8 * 8 * 16 * 2);
    assert_eq!(s[0] * 2, d[0]);
}

#[test]
fn pencils_send_within_their_groups_only() {
    // 8^3 on 2 x 2 pencils: rank 0 holds rows 0..4 of layers 0..4; the 8 columns of
    // each axis are shared as {0, 1, 7} and {2, 3, 4, 5, 6}. Its first transpose is
    // with rank 1 (the same layers): out, its 4 rows x 4 layers of rank 1's 5 `a`
    // columns (80 values); back, rank 1's 4 x 4 of its own 3 (48). Its second is with
    // rank 2 (the same `a` columns): out, 4 layers x its 3 `a` columns x rank 2's 5 `b`
    // columns (60); back, 4 x 3 x its own 3 (36). Rank 3 is in neither group.
    let b = Blocks {
        n: 8,
        dim: 3,
        rows: 2,
        layers: 2,
    };
    let lay = Layout::new(&b, 0);
    assert_eq!(
        (lay.acols[0].clone(), lay.bcols[0].clone()),
        (vec![0, 1, 7], vec![0, 1, 7])
    );
    assert_eq!(lay.first_block(0, 1), 80);
    assert_eq!(lay.second_block(0, 1), 60);
    assert_eq!(
        transpose_volume(&b, Precision::Double)[0],
        2 * (80 + 48 + 60 + 36)
    );
}
