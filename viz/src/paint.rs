//! How maps, robots and links look: grid maps as one grey level per cell, robots in the
//! colours of the PNG and GIF outputs, links by what they may carry.

use shared::grid::{Belief, Cell, Truth};
use shared::msg::LinkFlags;

/// Grey level of an unknown cell.
pub const UNKNOWN: u8 = 128;
/// Grey level of a free cell.
pub const FREE: u8 = 255;
/// Grey level of an occupied cell.
pub const OCCUPIED: u8 = 0;

/// One grey level per cell of a belief map, row-major.
pub fn belief_l8(cells: &[Belief], out: &mut Vec<u8>) {
    out.clear();
    out.extend(cells.iter().map(|b| match b {
        Belief::Unknown => UNKNOWN,
        Belief::Free => FREE,
        Belief::Occupied => OCCUPIED,
    }));
}

/// One grey level per cell of the ground truth, row-major.
pub fn truth_l8(cells: &[Truth]) -> Vec<u8> {
    cells
        .iter()
        .map(|t| match t {
            Truth::Free => FREE,
            Truth::Occupied => OCCUPIED,
        })
        .collect()
}

/// Robot `i`'s colour, as in `final.png`.
pub fn robot_rgb(i: usize) -> [u8; 3] {
    shared::render::robot_colour(i).0
}

/// The colour of a link: green when maps may be sent, orange for positions only, grey when
/// robots are out of range (or the link is down).
pub fn link_rgb(flags: LinkFlags) -> [u8; 3] {
    if flags.contains(LinkFlags::MAP) {
        [40, 170, 60]
    } else if flags.contains(LinkFlags::POSITION) {
        [240, 150, 20]
    } else {
        [150, 150, 150]
    }
}

/// The centre of a cell in image coordinates (a cell is one pixel, `(0, 0)` its corner).
pub fn centre(c: Cell) -> [f32; 2] {
    [c.x as f32 + 0.5, c.y as f32 + 0.5]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_belief_state_has_its_own_grey_level() {
        let mut out = vec![7];
        belief_l8(&[Belief::Unknown, Belief::Free, Belief::Occupied], &mut out);
        assert_eq!(out, vec![UNKNOWN, FREE, OCCUPIED]);
        assert_eq!(
            truth_l8(&[Truth::Occupied, Truth::Free]),
            vec![OCCUPIED, FREE]
        );
    }

    #[test]
    fn links_are_coloured_by_what_they_carry() {
        let map = link_rgb(LinkFlags::MAP | LinkFlags::POSITION);
        let pos = link_rgb(LinkFlags::POSITION);
        let none = link_rgb(LinkFlags::NONE);
        assert_ne!(map, pos);
        assert_ne!(pos, none);
        assert_ne!(map, none);
        assert_eq!(centre(Cell::new(2, 5)), [2.5, 5.5]);
    }
}
