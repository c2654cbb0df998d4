//! The calibration board: a chessboard of `cols x rows` inner corners with square side `square`
//! metres. The paper's passive board is sand-blasted aluminium squares on black acrylic: the
//! aluminium reflects the warm person calibrating, so it is the bright colour in RGB *and* in
//! LWIR, with no inversion between the modalities.
//!
//! Board coordinates: corner `(i, j)` (column `i` in `0..cols`, row `j` in `0..rows`) sits at
//! `(i * square, j * square, 0)` metres. Square `(a, b)` (`a` in `-1..cols`, `b` in `-1..rows`)
//! spans `[a, a + 1] x [b, b + 1]` squares; the corner square `(-1, -1)` is bright.

use std::fmt;
use std::str::FromStr;

use nalgebra::Vector3;

/// Most inner corners along one side a board may have.
pub const MAX_CORNERS_PER_SIDE: u32 = 64;

/// A chessboard calibration target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Board {
    /// Inner corners along the board's x axis (columns).
    pub cols: u32,
    /// Inner corners along the board's y axis (rows).
    pub rows: u32,
    /// Square side, metres.
    pub square: f64,
}

/// A board description that cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BoardError {
    /// `--board` is not `COLSxROWS`.
    #[error("board {0:?} is not COLSxROWS inner corners (e.g. 9x6)")]
    Syntax(String),
    /// Too few or too many corners.
    #[error("a board needs 3 to {MAX_CORNERS_PER_SIDE} inner corners per side, not {cols}x{rows}")]
    Size {
        /// Columns asked for.
        cols: u32,
        /// Rows asked for.
        rows: u32,
    },
    /// The square size is not a positive length.
    #[error("the square size must be a positive length in metres (e.g. 0.05), not {0}")]
    Square(f64),
}

/// The board's size as `COLSxROWS` inner corners.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoardSize {
    /// Inner corners along x.
    pub cols: u32,
    /// Inner corners along y.
    pub rows: u32,
}

impl FromStr for BoardSize {
    type Err = BoardError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let syntax = || BoardError::Syntax(s.to_owned());
        let (c, r) = s.trim().split_once(['x', 'X']).ok_or_else(syntax)?;
        let cols: u32 = c.trim().parse().map_err(|_| syntax())?;
        let rows: u32 = r.trim().parse().map_err(|_| syntax())?;
        Ok(Self { cols, rows })
    }
}

impl fmt::Display for BoardSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}", self.cols, self.rows)
    }
}

impl Board {
    /// A checked board.
    pub fn new(size: BoardSize, square: f64) -> Result<Self, BoardError> {
        let BoardSize { cols, rows } = size;
        if !(3..=MAX_CORNERS_PER_SIDE).contains(&cols) || !(3..=MAX_CORNERS_PER_SIDE).contains(&rows) {
            return Err(BoardError::Size { cols, rows });
        }
        if !(square.is_finite() && square > 0.0 && square < 10.0) {
            return Err(BoardError::Square(square));
        }
        Ok(Self { cols, rows, square })
    }

    /// Its size.
    pub fn size(&self) -> BoardSize {
        BoardSize { cols: self.cols, rows: self.rows }
    }

    /// Number of inner corners.
    pub fn corner_count(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    /// Index of corner `(i, j)` in [`Board::object_points`] (row-major, as OpenCV orders them).
    pub fn index(&self, i: u32, j: u32) -> usize {
        j as usize * self.cols as usize + i as usize
    }

    /// The inner corners in board coordinates (metres, z = 0), row by row.
    pub fn object_points(&self) -> Vec<Vector3<f64>> {
        (0..self.rows)
            .flat_map(|j| (0..self.cols).map(move |i| (i, j)))
            .map(|(i, j)| Vector3::new(i as f64 * self.square, j as f64 * self.square, 0.0))
            .collect()
    }

    /// Whether the board looks different after a half turn in its plane. With `cols + rows` odd the
    /// square at each end of a diagonal has the other colour, so the colour fixes the origin; with an
    /// even sum the board maps onto itself and only consistency between views can tell.
    pub fn half_turn_is_visible(&self) -> bool {
        (self.cols + self.rows) % 2 == 1
    }

    /// Whether the board is square (`cols == rows`): a quarter turn then also maps it onto itself.
    pub fn is_square(&self) -> bool {
        self.cols == self.rows
    }

    /// Whether the square containing board point `(x, y)` (metres) is bright; `None` outside the
    /// squares (the acrylic margin).
    pub fn is_bright(&self, x: f64, y: f64) -> Option<bool> {
        let a = (x / self.square).floor();
        let b = (y / self.square).floor();
        if a < -1.0 || b < -1.0 || a > self.cols as f64 - 1.0 || b > self.rows as f64 - 1.0 {
            return None;
        }
        Some((a as i64 + b as i64).rem_euclid(2) == 0)
    }
}

impl fmt::Display for Board {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{} inner corners, {} m squares", self.cols, self.rows, self.square)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_are_checked() {
        assert_eq!("9x6".parse::<BoardSize>(), Ok(BoardSize { cols: 9, rows: 6 }));
        assert_eq!(" 8X6 ".parse::<BoardSize>(), Ok(BoardSize { cols: 8, rows: 6 }));
        assert!(matches!("8*6".parse::<BoardSize>(), Err(BoardError::Syntax(_))));
        assert!(matches!("x6".parse::<BoardSize>(), Err(BoardError::Syntax(_))));
        assert_eq!(Board::new(BoardSize { cols: 2, rows: 6 }, 0.05), Err(BoardError::Size { cols: 2, rows: 6 }));
        assert_eq!(Board::new(BoardSize { cols: 9, rows: 6 }, 0.0), Err(BoardError::Square(0.0)));
        assert!(Board::new(BoardSize { cols: 9, rows: 6 }, f64::NAN).is_err());
    }

    #[test]
    fn object_points_are_row_major_and_the_colours_alternate() {
        let b = Board::new(BoardSize { cols: 4, rows: 3 }, 0.1).unwrap();
        let p = b.object_points();
        assert_eq!(p.len(), 12);
        assert_eq!(p[b.index(3, 2)], Vector3::new(0.30000000000000004, 0.2, 0.0));
        assert_eq!(b.is_bright(-0.05, -0.05), Some(true));
        assert_eq!(b.is_bright(0.05, -0.05), Some(false));
        assert_eq!(b.is_bright(0.05, 0.05), Some(true));
        assert_eq!(b.is_bright(0.35, 0.25), Some(false), "the far corner square of a 4x3 board (odd sum)");
        assert_eq!(b.is_bright(-0.15, 0.0), None);
        assert!(b.half_turn_is_visible());
        assert!(!Board::new(BoardSize { cols: 8, rows: 6 }, 0.1).unwrap().half_turn_is_visible());
    }
}
