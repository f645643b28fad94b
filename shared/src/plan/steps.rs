//! The steps out of a grid cell under the planner's model (8-connected, no corner cutting),
//! shared by every search of `plan.rs`.

use crate::grid::N8;

/// The steps out of a cell of a `w` x `h` grid.
#[derive(Debug, Clone, Copy)]
pub(super) struct Steps {
    w: usize,
    h: usize,
    /// `idx / w == (idx * magic) >> 64`, exact for 32-bit indices.
    magic: u128,
}

impl Steps {
    pub(super) fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            magic: (1u128 << 64) / w.max(1) as u128 + 1,
        }
    }

    /// Calls `visit(n, nx, ny, diagonal, passable(n))` for each neighbour `n` of `idx` inside
    /// the grid, orthogonal ones first (N8 order), a diagonal one only where both orthogonal
    /// cells between them are passable.
    #[inline(always)]
    pub(super) fn each(
        self,
        idx: usize,
        passable: &impl Fn(usize) -> bool,
        mut visit: impl FnMut(usize, i32, i32, bool, bool),
    ) {
        let Self { w, h, magic } = self;
        let y = ((magic * idx as u128) >> 64) as usize;
        let x = idx - y * w;
        let (xi, yi) = (x as i32, y as i32);
        if x > 0 && y > 0 && x + 1 < w && y + 1 < h {
            // Inside the border: no bounds checks.
            let (east, south, west, north) = (idx + 1, idx + w, idx - 1, idx - w);
            let (pe, ps, pw, pn) = (
                passable(east),
                passable(south),
                passable(west),
                passable(north),
            );
            visit(east, xi + 1, yi, false, pe);
            visit(south, xi, yi + 1, false, ps);
            visit(west, xi - 1, yi, false, pw);
            visit(north, xi, yi - 1, false, pn);
            if pe && ps {
                visit(south + 1, xi + 1, yi + 1, true, passable(south + 1));
            }
            if pw && ps {
                visit(south - 1, xi - 1, yi + 1, true, passable(south - 1));
            }
            if pw && pn {
                visit(north - 1, xi - 1, yi - 1, true, passable(north - 1));
            }
            if pe && pn {
                visit(north + 1, xi + 1, yi - 1, true, passable(north + 1));
            }
            return;
        }
        let mut ortho_ok = [false; 4];
        for (k, &(dx, dy)) in N8.iter().enumerate() {
            let (nx, ny) = (xi + dx, yi + dy);
            if nx < 0 || ny < 0 || nx >= w as i32 || ny >= h as i32 {
                continue;
            }
            let diagonal = k >= 4;
            if diagonal {
                let horizontal = if dx > 0 { 0 } else { 2 };
                let vertical = if dy > 0 { 1 } else { 3 };
                if !(ortho_ok[horizontal] && ortho_ok[vertical]) {
                    continue;
                }
            }
            let n = ny as usize * w + nx as usize;
            let open = passable(n);
            if !diagonal {
                ortho_ok[k] = open;
            }
            visit(n, nx, ny, diagonal, open);
        }
    }
}
