//! Pictures for people: the map, its path graph, a route and a walked track as a PNG.
//!
//! A tiny RGB canvas with lines and discs; the map is drawn with ROS's colours (free
//! white, occupied black, unknown grey) and north up (grid row 0 at the bottom of the
//! picture).

use std::io::BufWriter;
use std::path::Path;

use anyhow::Context;
use nalgebra::Point2;
use waymark_maps::graph::PathGraph;
use waymark_maps::grid::{OCCUPIED_MIN, OccupancyGrid, is_free_value};
use waymark_maps::markers::MarkerDb;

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

    /// Writes the picture as a PNG, atomically (temp file + rename).
    pub fn save_png(&self, path: &Path) -> anyhow::Result<()> {
        let tmp = path.with_extension("png.tmp");
        let write = || -> anyhow::Result<()> {
            let file = std::fs::File::create(&tmp)?;
            let mut enc =
                png::Encoder::new(BufWriter::new(file), self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut writer = enc.write_header()?;
            writer.write_image_data(&self.pixels)?;
            writer.finish()?;
            Ok(())
        };
        write().with_context(|| format!("cannot write picture {}", tmp.display()))?;
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot write picture {}", path.display()))?;
        Ok(())
    }

    /// Size of the picture in pixels.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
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
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.png");
        c.save_png(&p).unwrap();
        assert!(std::fs::metadata(&p).unwrap().len() > 50);
    }
}
