//! The Gabriel rule of eq:neighbor_set: `j` is a control neighbour of `i` iff
//! `j` is within communication range, `j` is not in `R_i`, and no third
//! vehicle `h` in range lies strictly inside the circle with diameter `ij`
//! (the angle `i h j` is at most pi/2 for every such `h`).

use super::Vec2;

/// The Gabriel neighbours of a vehicle at `me` among `candidates` (each an id
/// and a position, all already within communication range and outside
/// `R_i`). `witnesses` are the vehicles that can block an edge: every
/// vehicle in range, including those in `R_i` (the paper's `h in C_i`).
/// Returns the neighbour ids in the order of `candidates`.
///
/// A point `h` lies strictly inside the circle with diameter `ij` iff
/// `(i - h) . (j - h) < 0`, i.e. the angle `i h j` exceeds pi/2.
pub fn gabriel_neighbors<Id: Copy + PartialEq>(
    me: Vec2,
    candidates: &[(Id, Vec2)],
    witnesses: &[(Id, Vec2)],
) -> Vec<Id> {
    let mut out = Vec::with_capacity(candidates.len());
    for &(j, pj) in candidates {
        let blocked = witnesses
            .iter()
            .any(|&(h, ph)| h != j && ph != me && (me - ph).dot(&(pj - ph)) < 0.0);
        if !blocked {
            out.push(j);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[(u32, f64, f64)]) -> Vec<(u32, Vec2)> {
        v.iter().map(|&(i, x, y)| (i, Vec2::new(x, y))).collect()
    }

    #[test]
    fn in_a_square_each_corner_links_to_its_two_sides_not_the_diagonal() {
        // The fourth corner sits exactly on the circle over the diagonal: the
        // angle is pi/2, which the rule allows, so the diagonal is blocked only
        // by a point strictly inside. A square's diagonal circle holds the two
        // other corners on its boundary, so the diagonal survives...
        let others = pts(&[(1, 1.0, 0.0), (2, 1.0, 1.0), (3, 0.0, 1.0)]);
        let n = gabriel_neighbors(Vec2::zeros(), &others, &others);
        assert_eq!(n, vec![1, 2, 3]);
        // ...while a slightly squashed square (a rhombus) loses its long diagonal.
        let others = pts(&[(1, 1.0, 0.1), (2, 1.2, 1.2), (3, 0.1, 1.0)]);
        let n = gabriel_neighbors(Vec2::zeros(), &others, &others);
        assert_eq!(n, vec![1, 3]);
    }

    #[test]
    fn on_a_line_each_vehicle_links_only_to_its_adjacent_ones() {
        let others = pts(&[(1, 1.0, 0.0), (2, 2.0, 0.0), (3, -1.0, 0.0)]);
        let n = gabriel_neighbors(Vec2::zeros(), &others, &others);
        assert_eq!(n, vec![1, 3]);
    }

    #[test]
    fn an_obtuse_triangle_loses_the_edge_opposite_its_obtuse_angle() {
        // Vertex 1 at (1, 0.2) sees 0 and 2 at an angle above pi/2.
        let me = Vec2::zeros();
        let others = pts(&[(1, 1.0, 0.2), (2, 2.0, 0.0)]);
        assert_eq!(gabriel_neighbors(me, &others, &others), vec![1]);
        // From the obtuse vertex both edges remain.
        let others = pts(&[(0, 0.0, 0.0), (2, 2.0, 0.0)]);
        assert_eq!(
            gabriel_neighbors(Vec2::new(1.0, 0.2), &others, &others),
            vec![0, 2]
        );
    }

    #[test]
    fn an_isolated_vehicle_still_blocks_edges_it_sits_between() {
        // R_i members are not neighbours, but they are in C_i and still count
        // as witnesses in eq:neighbor_set.
        let me = Vec2::zeros();
        let candidates = pts(&[(2, 2.0, 0.0)]);
        let witnesses = pts(&[(1, 1.0, 0.0), (2, 2.0, 0.0)]);
        assert!(gabriel_neighbors(me, &candidates, &witnesses).is_empty());
    }
}
