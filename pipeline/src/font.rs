//! A tiny bitmap font for labels on the PNG canvas: the digits 0–9 (and `-`) as 5 × 7
//! pixel glyphs, drawn at any integer scale. Enough to number the markers on a map
//! without a font file or a text-rendering library.

/// Width of a glyph in font pixels.
pub const GLYPH_W: usize = 5;
/// Height of a glyph in font pixels.
pub const GLYPH_H: usize = 7;
/// Font pixels between two glyphs.
pub const SPACING: usize = 1;

/// The glyph of a character: 7 rows, top first, each the 5 low bits of a byte (bit 4 is
/// the leftmost pixel). `None` for characters the font does not have.
pub fn glyph(c: char) -> Option<[u8; GLYPH_H]> {
    Some(match c {
        '0' => [
            0b01110, 0b10001, 0b10011, 0b10101, 0b11001, 0b10001, 0b01110,
        ],
        '1' => [
            0b00100, 0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110,
        ],
        '2' => [
            0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b01000, 0b11111,
        ],
        '3' => [
            0b11111, 0b00010, 0b00100, 0b00010, 0b00001, 0b10001, 0b01110,
        ],
        '4' => [
            0b00010, 0b00110, 0b01010, 0b10010, 0b11111, 0b00010, 0b00010,
        ],
        '5' => [
            0b11111, 0b10000, 0b11110, 0b00001, 0b00001, 0b10001, 0b01110,
        ],
        '6' => [
            0b00110, 0b01000, 0b10000, 0b11110, 0b10001, 0b10001, 0b01110,
        ],
        '7' => [
            0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b01000, 0b01000,
        ],
        '8' => [
            0b01110, 0b10001, 0b10001, 0b01110, 0b10001, 0b10001, 0b01110,
        ],
        '9' => [
            0b01110, 0b10001, 0b10001, 0b01111, 0b00001, 0b00010, 0b01100,
        ],
        '-' => [0, 0, 0, 0b11111, 0, 0, 0],
        _ => return None,
    })
}

/// Size in font pixels of a text: `(width, height)`. Unknown characters take a
/// glyph's width (they are drawn blank).
pub fn text_size(text: &str) -> (usize, usize) {
    let n = text.chars().count();
    if n == 0 {
        return (0, GLYPH_H);
    }
    (n * GLYPH_W + (n - 1) * SPACING, GLYPH_H)
}

/// Calls `set(x, y)` for every lit font pixel of `text`, with `(0, 0)` the top-left
/// corner of the text, in font pixels.
pub fn rasterize(text: &str, mut set: impl FnMut(usize, usize)) {
    for (i, c) in text.chars().enumerate() {
        let Some(rows) = glyph(c) else { continue };
        let x0 = i * (GLYPH_W + SPACING);
        for (y, row) in rows.iter().enumerate() {
            for x in 0..GLYPH_W {
                if row & (1 << (GLYPH_W - 1 - x)) != 0 {
                    set(x0 + x, y);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_digit_has_a_distinct_glyph() {
        let glyphs: Vec<[u8; GLYPH_H]> = ('0'..='9').map(|c| glyph(c).unwrap()).collect();
        for (i, a) in glyphs.iter().enumerate() {
            assert!(
                a.iter().all(|r| *r < 32),
                "digit {i} is wider than 5 pixels"
            );
            for b in &glyphs[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert!(glyph('x').is_none());
    }

    #[test]
    fn one_is_drawn_where_expected() {
        let mut lit = Vec::new();
        rasterize("1", |x, y| lit.push((x, y)));
        // The stem of the 1 is the middle column, rows 0..7; the base is 3 wide.
        assert!((0..7).all(|y| lit.contains(&(2, y))));
        assert!(lit.contains(&(1, 6)) && lit.contains(&(3, 6)));
        assert_eq!(text_size("12"), (11, 7));
    }
}
