//! Pictures for people: the map, its path graph, a route and a walked track as a PNG.
//!
//! A tiny RGB canvas with lines and discs; the map is drawn with ROS's colours (free
//! white, occupied black, unknown grey) and north up (grid row 0 at the bottom of the
//! picture).

use nalgebra::Point2;
use waymark_maps::graph::PathGraph;
use waymark_maps::grid::{Cell, OCCUPIED_MIN, OccupancyGrid, is_free_value};
use waymark_maps::markers::MarkerDb;

use crate::font;

/// An RGB colour.
pub type Rgb = [u8; 3];

/// Colours used in every picture.
pub mod colour {
    use super::Rgb;
    /// Path graph edges.
    pub const GRAPH: Rgb = [70, 130, 230];
    /// Graph nodes.
    pub const NODE: Rgb = [20, 60, 170];
    /// The planned route.
    pub const ROUTE: Rgb = [30, 170, 60];
    /// The walked track.
    pub const TRACK: Rgb = [230, 120, 20];
    /// Markers.
    pub const MARKER: Rgb = [200, 30, 160];
    /// Destinations.
    pub const DESTINATION: Rgb = [220, 30, 30];
}

/// An RGB picture of a grid, `scale` pixels per cell.
pub struct Canvas<'g> {
    grid: &'g OccupancyGrid,
    scale: usize,
    width: usize,
    height: usize,
    pixels: Vec<u8>,
}

impl<'g> Canvas<'g> {
    /// A canvas showing the grid. The scale is chosen so the picture is at least
    /// `min_side_px` on its longer side (at most 8 pixels per cell) and at most one pixel
    /// per cell for very large maps.
    pub fn of_grid(grid: &'g OccupancyGrid, min_side_px: usize) -> Self {
        let longer = grid.width.max(grid.height).max(1);
        let scale = min_side_px.div_ceil(longer).clamp(1, 8);
        let (width, height) = (grid.width * scale, grid.height * scale);
        let mut pixels = vec![0u8; width * height * 3];
        for gy in 0..grid.height {
            for gx in 0..grid.width {
                let v = grid.data[gy * grid.width + gx];
                let c: Rgb = if is_free_value(v) {
                    [255, 255, 255]
                } else if v >= OCCUPIED_MIN {
                    [0, 0, 0]
                } else if v < 0 {
                    [205, 205, 205]
                } else {
                    [150, 150, 150]
                };
                let py0 = (grid.height - 1 - gy) * scale;
                for py in py0..py0 + scale {
                    let row = py * width;
                    for px in gx * scale..(gx + 1) * scale {
                        pixels[(row + px) * 3..(row + px) * 3 + 3].copy_from_slice(&c);
                    }
                }
            }
        }
        Self {
            grid,
            scale,
            width,
            height,
            pixels,
        }
    }

    /// Picture coordinates (pixels, y down) of a world point.
    fn to_px(&self, p: Point2<f64>) -> (f64, f64) {
        let g = self.grid.to_grid_coords(p);
        let s = self.scale as f64;
        (g.x * s, (self.grid.height as f64 - g.y) * s)
    }

    fn put(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.pixels[i..i + 3].copy_from_slice(&c);
        }
    }

    /// A filled disc of radius `r_px` pixels at a world point.
    pub fn disc(&mut self, p: Point2<f64>, r_px: f64, c: Rgb) {
        let (cx, cy) = self.to_px(p);
        let r = r_px.max(0.5);
        let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
        let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// A line between two world points, `width_px` wide.
    pub fn line(&mut self, a: Point2<f64>, b: Point2<f64>, width_px: f64, c: Rgb) {
        let (ax, ay) = self.to_px(a);
        let (bx, by) = self.to_px(b);
        let len = (bx - ax).hypot(by - ay);
        let steps = (len * 2.0).ceil().max(1.0) as usize;
        let r = (width_px / 2.0).max(0.5);
        for i in 0..=steps {
            let t = i as f64 / steps as f64;
            let (x, y) = (ax + (bx - ax) * t, ay + (by - ay) * t);
            if r <= 0.75 {
                self.put(x.floor() as i64, y.floor() as i64, c);
            } else {
                let ri = r.ceil() as i64;
                for dy in -ri..=ri {
                    for dx in -ri..=ri {
                        if ((dx * dx + dy * dy) as f64) <= r * r {
                            self.put(x.floor() as i64 + dx, y.floor() as i64 + dy, c);
                        }
                    }
                }
            }
        }
    }

    /// A polyline.
    pub fn polyline(&mut self, points: &[Point2<f64>], width_px: f64, c: Rgb) {
        for w in points.windows(2) {
            self.line(w[0], w[1], width_px, c);
        }
    }

    /// Draws the path graph: edges and nodes.
    pub fn graph(&mut self, graph: &PathGraph) {
        let w = (self.scale as f64 * 0.6).max(1.0);
        for e in &graph.edges {
            self.polyline(&e.polyline, w, colour::GRAPH);
        }
        let r = (self.scale as f64 * 1.2).max(1.5);
        for n in &graph.nodes {
            self.disc(n.position, r, colour::NODE);
        }
    }

    /// Draws the marker cuboids as discs.
    pub fn markers(&mut self, markers: &MarkerDb) {
        let r = (self.scale as f64 * 2.0).max(2.5);
        for c in &markers.cuboids {
            self.disc(c.floor_position(), r, colour::MARKER);
        }
    }

    /// Line width in pixels that looks right for routes at this scale.
    pub fn route_width(&self) -> f64 {
        (self.scale as f64 * 1.0).max(1.5)
    }

    /// Disc radius in pixels for points of interest at this scale.
    pub fn point_radius(&self) -> f64 {
        (self.scale as f64 * 1.8).max(2.5)
    }

    /// Fills one grid cell with a colour (its `scale × scale` block of pixels).
    pub fn fill_cell(&mut self, (gx, gy): Cell, c: Rgb) {
        if gx >= self.grid.width || gy >= self.grid.height {
            return;
        }
        let s = self.scale;
        let py0 = (self.grid.height - 1 - gy) * s;
        for py in py0..py0 + s {
            for px in gx * s..(gx + 1) * s {
                self.put(px as i64, py as i64, c);
            }
        }
    }

    /// Writes `text` (digits and `-`, [`crate::font`]) centred on a world point, each
    /// font pixel `px` picture pixels wide, on a filled box of `background` with a
    /// one-pixel `foreground` frame.
    pub fn label(
        &mut self,
        p: Point2<f64>,
        text: &str,
        px: usize,
        foreground: Rgb,
        background: Rgb,
    ) {
        let px = px.max(1);
        let (cx, cy) = self.to_px(p);
        let (tw, th) = font::text_size(text);
        let (w, h) = ((tw * px) as i64, (th * px) as i64);
        let pad = px as i64;
        let x0 = cx.round() as i64 - w / 2;
        let y0 = cy.round() as i64 - h / 2;
        for y in y0 - pad - 1..=y0 + h + pad {
            for x in x0 - pad - 1..=x0 + w + pad {
                let edge = y == y0 - pad - 1
                    || y == y0 + h + pad
                    || x == x0 - pad - 1
                    || x == x0 + w + pad;
                self.put(x, y, if edge { foreground } else { background });
            }
        }
        let mut lit = Vec::new();
        font::rasterize(text, |x, y| lit.push((x, y)));
        for (fx, fy) in lit {
            for dy in 0..px {
                for dx in 0..px {
                    self.put(
                        x0 + (fx * px + dx) as i64,
                        y0 + (fy * px + dy) as i64,
                        foreground,
                    );
                }
            }
        }
    }

    /// Pixels per grid cell.
    pub fn scale(&self) -> usize {
        self.scale
    }

    /// The picture as PNG bytes.
    pub fn encode_png(&self) -> Result<Vec<u8>, PictureError> {
        encode_rgb_png(&self.pixels, self.width, self.height)
    }

    /// Size of the picture in pixels.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The finished picture, as data (no longer tied to the grid).
    pub fn into_picture(self) -> Picture {
        Picture {
            width: self.width,
            height: self.height,
            rgb: self.pixels,
        }
    }
}

/// A finished picture: 8-bit RGB pixels, rows top first. Front-ends encode it
/// ([`Picture::encode_png`]) and write it, or upload it as a texture.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Picture {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width × height × 3` bytes, red green blue, rows top first.
    pub rgb: Vec<u8>,
}

impl Picture {
    /// The picture as PNG bytes.
    pub fn encode_png(&self) -> Result<Vec<u8>, PictureError> {
        encode_rgb_png(&self.rgb, self.width, self.height)
    }
}

/// Why a picture could not be encoded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PictureError {
    /// The pixel buffer does not match the size (a bug of the caller; retrying does not
    /// help).
    #[error("{bytes} bytes are not a {width} × {height} RGB picture")]
    Size {
        /// Bytes given.
        bytes: usize,
        /// Width asked for.
        width: usize,
        /// Height asked for.
        height: usize,
    },
    /// The PNG encoder failed (the picture is too large for PNG; retrying does not help).
    #[error("cannot encode the picture as PNG")]
    Png(#[source] png::EncodingError),
}

/// Encodes 8-bit RGB pixels (rows top first) as PNG bytes.
pub fn encode_rgb_png(pixels: &[u8], width: usize, height: usize) -> Result<Vec<u8>, PictureError> {
    if pixels.len() != width * height * 3 {
        return Err(PictureError::Size {
            bytes: pixels.len(),
            width,
            height,
        });
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, width as u32, height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(PictureError::Png)?;
        writer.write_image_data(pixels).map_err(PictureError::Png)?;
        writer.finish().map_err(PictureError::Png)?;
    }
    Ok(bytes)
}

/// The `i`-th of a sequence of well-separated colours (hues a golden angle apart,
/// alternating in lightness), so that neighbouring markers differ.
pub fn palette(i: usize) -> Rgb {
    let hue = (i as f64 * 137.507_764).rem_euclid(360.0);
    let (s, v) = if i.is_multiple_of(2) {
        (0.85, 0.85)
    } else {
        (0.65, 0.65)
    };
    hsv(hue, s, v)
}

/// A colour mixed with white: `amount` 0 keeps it, 1 gives white.
pub fn lighten(c: Rgb, amount: f64) -> Rgb {
    let a = amount.clamp(0.0, 1.0);
    c.map(|v| (f64::from(v) + (255.0 - f64::from(v)) * a).round() as u8)
}

/// HSV (hue in degrees, saturation and value in 0..=1) to RGB.
fn hsv(h: f64, s: f64, v: f64) -> Rgb {
    let c = v * s;
    let hp = h / 60.0;
    let x = c * (1.0 - (hp.rem_euclid(2.0) - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r, g, b].map(|u| ((u + m) * 255.0).round().clamp(0.0, 255.0) as u8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use waymark_maps::grid::{FREE, OCCUPIED};

    #[test]
    fn north_up_and_png_written() {
        let mut g = OccupancyGrid::new(10, 5, 0.1, [0.0, 0.0], FREE);
        g.set((0, 4), OCCUPIED); // top-left cell of the map
        let c = Canvas::of_grid(&g, 20);
        assert_eq!(c.size(), (20, 10));
        // The top-left pixel of the picture is the occupied cell.
        assert_eq!(&c.pixels[0..3], &[0, 0, 0]);
        let png = c.into_picture().encode_png().unwrap();
        assert!(png.len() > 50 && png.starts_with(b"\x89PNG"));
    }

    #[test]
    fn labels_and_cells_are_drawn() {
        let g = OccupancyGrid::new(40, 40, 0.1, [0.0, 0.0], FREE);
        let mut c = Canvas::of_grid(&g, 80);
        assert_eq!(c.scale(), 2);
        c.fill_cell((0, 0), [1, 2, 3]);
        // Cell (0, 0) is the bottom-left 2 × 2 block.
        let i = ((80 - 1) * 80) * 3;
        assert_eq!(&c.pixels[i..i + 3], &[1, 2, 3]);
        c.label(Point2::new(2.0, 2.0), "7", 1, [0, 0, 0], [255, 255, 0]);
        let dark = c.pixels.chunks(3).filter(|p| p == &[0, 0, 0]).count();
        let yellow = c.pixels.chunks(3).filter(|p| p == &[255, 255, 0]).count();
        assert!(dark > 8 && yellow > 10, "{dark} {yellow}");
        assert_ne!(palette(0), palette(1));
        assert_eq!(lighten([0, 0, 0], 1.0), [255, 255, 255]);
    }
}
