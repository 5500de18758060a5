//! ROS `map_server` import and export: `map.yaml` + `map.pgm`.
//!
//! [`load_map`] reads a map the way ROS 1 `map_server` does, and [`save_map`] writes one
//! the way `map_saver` does, chosen so that loading a saved map gives back the identical
//! [`OccupancyGrid`].
//!
//! # The YAML file
//!
//! Keys (unknown keys are ignored): `image` (relative to the YAML file's folder, or
//! absolute), `resolution` (metres per pixel, finite and `> 0`), `origin: [x, y, yaw]`
//! (pose of the lower-left pixel), `negate` (`0`/`1` or `false`/`true`),
//! `occupied_thresh` and `free_thresh` (in `[0, 1]`, `free_thresh < occupied_thresh`),
//! and optionally `mode`: `trinary` (the default), `scale` or `raw`.
//!
//! # The image
//!
//! Grayscale PGM only: binary `P5` and ASCII `P2`, 8-bit (`maxval` 1..=255; 16-bit
//! images are rejected), comments (`#` to the end of the line) anywhere in the header.
//! Samples of an image with `maxval < 255` are scaled to 0..=255 as `v * 255 / maxval`
//! (integer division, as SDL_image does for `map_server`). The first PGM row is the
//! **top** of the map: PGM row `r` becomes grid row `height − 1 − r`.
//!
//! # From pixels to cells (exactly ROS 1 `map_server`)
//!
//! With `c = v`, or `c = 255 − v` when `negate` is set, and `p = (255 − c) / 255`:
//!
//! | mode | `p > occupied_thresh` | `p < free_thresh` | otherwise |
//! |---|---|---|---|
//! | `trinary` | 100 | 0 | −1 |
//! | `scale` | 100 | 0 | `⌊1 + 98 · (p − free) / (occupied − free)⌋`, in `1..=99` |
//! | `raw` | — | — | `c` itself when `c ≤ 100`, else −1 |
//!
//! In `raw` mode ROS 1 stores the byte `c` as is, so `255` reads as −1 and anything
//! else above 100 is not a valid occupancy; like ROS 2's `nav2_map_server` we map all
//! of those to −1. PGM has no alpha channel, so `scale` mode never yields −1.
//!
//! # Export
//!
//! [`save_map_with`] offers three [`SaveMode`]s; [`save_map`] is `SaveMode::Trinary`.
//!
//! - `Trinary`, like `map_saver`: occupancy `≥ 65` → pixel 0, `0..=25` → 254, everything
//!   else (unknown included) → 205, with thresholds 0.65 / 0.196. Exact for grids whose
//!   values are in `{−1, 0, 100}`; other values come back as 0, 100 or −1.
//! - `Scale`: exact for every grid whose values are all in `0..=100` (an unknown cell is
//!   an error, see [`MapIoError::Unrepresentable`]). Thresholds are the pixel levels
//!   `free_thresh = 39/255` (pixel 216) and `occupied_thresh = 235/255` (pixel 20), written
//!   with every digit; value 0 → pixel 255, 100 → pixel 0, `k` in `1..=98` → pixel
//!   `217 − 2k` (ratio `(2k − 1)/196`, so `1 + 98 · ratio = k + ½`, safely truncated to
//!   `k`), and 99 → pixel 20 (ratio exactly 1).
//! - `Raw`: pixel = value for `0..=100`, 255 for unknown. Exact for every valid grid.
//!
//! Resolution and origin are written with the shortest decimal that reads back as the
//! same `f64`. Files are written atomically: each goes to a temporary file in the same
//! folder, is flushed to disk and then renamed over its target, the PGM before the YAML,
//! so a reader never sees a half-written file or a YAML pointing at a missing image.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use serde::Deserialize;

use crate::grid::{OCCUPIED_MIN, OccupancyGrid, UNKNOWN};

/// The largest accepted image side, in pixels.
pub const MAX_SIDE: usize = 50_000;
/// The largest accepted number of cells (`width × height`).
pub const MAX_CELLS: usize = 400_000_000;

/// Why a map could not be loaded or saved. Every message names the file, last.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MapIoError {
    /// A file could not be read, written, synced or renamed (missing, no permission, disk
    /// full, …). The operating-system error is the source. A retry helps only once the
    /// cause is fixed (the file exists, the disk has room).
    #[error("cannot {action}: {}", path.display())]
    Io {
        /// What was being done, e.g. `read the map image`.
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// The map YAML is not UTF-8, not YAML, lacks a key or has an invalid value. A retry
    /// does not help: the file must be fixed.
    #[error("{problem} in {}", path.display())]
    Yaml {
        /// What is wrong.
        problem: YamlProblem,
        /// The YAML file.
        path: PathBuf,
    },
    /// The image is not a PGM this loader reads, or is damaged. A retry does not help.
    #[error("{problem} in {}", path.display())]
    Pgm {
        /// What is wrong.
        problem: PgmError,
        /// The image file.
        path: PathBuf,
    },
    /// The grid cannot be saved as asked: its data length is not `width × height`, a
    /// value is outside `-1..=100`, resolution or origin is not finite, the stem is not a
    /// plain file name, or it holds unknown cells and `SaveMode::Scale` was asked for.
    /// Nothing was written. A retry does not help; change the grid or the mode.
    #[error("cannot save the map: {problem}: {}", path.display())]
    Unrepresentable {
        /// What is wrong.
        problem: String,
        /// The file that would have been written.
        path: PathBuf,
    },
}

/// What is wrong with a map YAML file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum YamlProblem {
    /// The file is not valid UTF-8.
    #[error("map YAML is not UTF-8 text (invalid byte at offset {valid_up_to})")]
    NotUtf8 {
        /// Length of the valid UTF-8 prefix.
        valid_up_to: usize,
    },
    /// The text is not YAML, not a mapping, or a key has the wrong type.
    #[error("map YAML is invalid: {0}")]
    Syntax(String),
    /// A required key is absent.
    #[error("map YAML is missing the key `{0}`")]
    MissingKey(&'static str),
    /// A key has a value out of its range.
    #[error("map YAML key `{key}` is invalid: {problem}")]
    BadValue {
        /// The key.
        key: &'static str,
        /// What is wrong with its value.
        problem: String,
    },
    /// `free_thresh` is not below `occupied_thresh`.
    #[error(
        "map YAML thresholds out of order: free_thresh {free} must be below occupied_thresh {occupied}"
    )]
    ThresholdsOutOfOrder {
        /// `free_thresh`.
        free: f64,
        /// `occupied_thresh`.
        occupied: f64,
    },
}

/// What is wrong with a PGM image.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PgmError {
    /// The file does not start with `P2` or `P5` (e.g. a PNG, a colour `P6`, a bitmap).
    #[error("not a grayscale PGM: expected magic number P2 or P5, found `{found}`")]
    WrongMagic {
        /// The first bytes, escaped.
        found: String,
    },
    /// The file ends inside the header.
    #[error("PGM header truncated: expected {expected}")]
    HeaderTruncated {
        /// The header field that is missing.
        expected: &'static str,
    },
    /// A header field is not a positive decimal integer.
    #[error("PGM header: {field} is not a valid number: `{text}`")]
    BadHeaderValue {
        /// `width`, `height` or `maxval`.
        field: &'static str,
        /// The offending token (shortened).
        text: String,
    },
    /// `maxval` above 255: 16-bit samples.
    #[error(
        "PGM maxval {maxval} means 16-bit samples, which are not supported (maxval must be 1..=255)"
    )]
    SixteenBit {
        /// The maxval found.
        maxval: u32,
    },
    /// Width or height is zero.
    #[error("PGM has no pixels: {width}×{height}")]
    Empty {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// The dimensions exceed [`MAX_SIDE`] or [`MAX_CELLS`].
    #[error(
        "PGM is too large: {width}×{height} (at most {MAX_SIDE} pixels per side and {MAX_CELLS} pixels)"
    )]
    TooLarge {
        /// Width.
        width: u64,
        /// Height.
        height: u64,
    },
    /// Fewer pixels than `width × height`.
    #[error("PGM pixel data truncated: expected {expected} pixels, found {found}")]
    PixelDataTruncated {
        /// `width × height`.
        expected: usize,
        /// Pixels present.
        found: usize,
    },
    /// More pixel data than `width × height`.
    #[error("PGM has more pixel data than its size says: {extra} more after {expected} pixels")]
    TrailingData {
        /// `width × height`.
        expected: usize,
        /// Extra bytes (P5) or values (P2); at least this many.
        extra: usize,
    },
    /// An ASCII (P2) sample is not a number.
    #[error("PGM pixel {index} is not a number: `{text}`")]
    BadPixel {
        /// Index of the pixel in file order.
        index: usize,
        /// The offending token (shortened).
        text: String,
    },
    /// A sample exceeds `maxval`.
    #[error("PGM pixel {index} has value {value}, above maxval {maxval}")]
    PixelAboveMaxval {
        /// Index of the pixel in file order.
        index: usize,
        /// Its value.
        value: u32,
        /// The image's maxval.
        maxval: u8,
    },
}

/// An 8-bit grayscale image as stored in a PGM file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Pgm {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// The largest sample value the file declares, `1..=255`.
    pub maxval: u8,
    /// `width × height` samples in file order: the first row is the **top** of the image.
    pub pixels: Vec<u8>,
}

impl Pgm {
    /// A sample scaled to `0..=255` (`v * 255 / maxval`, as SDL_image does).
    fn sample_255(&self, v: u8) -> u8 {
        if self.maxval == 255 {
            v
        } else {
            // v <= maxval is checked by the parser, so this is <= 255.
            u8::try_from(u32::from(v) * 255 / u32::from(self.maxval.max(1))).unwrap_or(255)
        }
    }
}

/// How pixel values become occupancy values (the YAML `mode` key).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapMode {
    /// Occupied (100), free (0) or unknown (−1).
    #[default]
    Trinary,
    /// Occupied, free, or `1..=99` in between.
    Scale,
    /// The pixel value is the occupancy.
    Raw,
}

impl MapMode {
    fn as_str(self) -> &'static str {
        match self {
            MapMode::Trinary => "trinary",
            MapMode::Scale => "scale",
            MapMode::Raw => "raw",
        }
    }
}

/// The contents of a `map.yaml`, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct MapYaml {
    /// The image path as written (relative to the YAML's folder unless absolute).
    pub image: String,
    /// Metres per pixel.
    pub resolution: f64,
    /// `[x, y, yaw]` of the lower-left pixel.
    pub origin: [f64; 3],
    /// Whether white means occupied.
    pub negate: bool,
    /// Occupancy probability above which a cell is occupied.
    pub occupied_thresh: f64,
    /// Occupancy probability below which a cell is free.
    pub free_thresh: f64,
    /// How pixels become occupancy values.
    pub mode: MapMode,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum IntOrBool {
    Int(i64),
    Bool(bool),
}

#[derive(Deserialize)]
struct RawYaml {
    image: Option<String>,
    resolution: Option<f64>,
    origin: Option<Vec<f64>>,
    negate: Option<IntOrBool>,
    occupied_thresh: Option<f64>,
    free_thresh: Option<f64>,
    mode: Option<MapMode>,
}

/// Parses and checks the text of a `map.yaml`.
pub fn parse_map_yaml(text: &str) -> Result<MapYaml, YamlProblem> {
    let raw: RawYaml =
        serde_norway::from_str(text).map_err(|e| YamlProblem::Syntax(shorten(&e.to_string())))?;
    let image = raw.image.ok_or(YamlProblem::MissingKey("image"))?;
    if image.trim().is_empty() {
        return Err(YamlProblem::BadValue {
            key: "image",
            problem: "it is empty".into(),
        });
    }
    let resolution = raw
        .resolution
        .ok_or(YamlProblem::MissingKey("resolution"))?;
    if !(resolution.is_finite() && resolution > 0.0) {
        return Err(YamlProblem::BadValue {
            key: "resolution",
            problem: format!("must be a positive number of metres, found {resolution}"),
        });
    }
    let origin_v = raw.origin.ok_or(YamlProblem::MissingKey("origin"))?;
    let origin: [f64; 3] = match origin_v.as_slice() {
        &[x, y, yaw] if x.is_finite() && y.is_finite() && yaw.is_finite() => [x, y, yaw],
        _ => {
            return Err(YamlProblem::BadValue {
                key: "origin",
                problem: format!("must be three finite numbers [x, y, yaw], found {origin_v:?}"),
            });
        }
    };
    let negate = match raw.negate.ok_or(YamlProblem::MissingKey("negate"))? {
        IntOrBool::Int(i) => i != 0,
        IntOrBool::Bool(b) => b,
    };
    let occupied_thresh = raw
        .occupied_thresh
        .ok_or(YamlProblem::MissingKey("occupied_thresh"))?;
    let free_thresh = raw
        .free_thresh
        .ok_or(YamlProblem::MissingKey("free_thresh"))?;
    for (key, v) in [
        ("occupied_thresh", occupied_thresh),
        ("free_thresh", free_thresh),
    ] {
        if !(0.0..=1.0).contains(&v) {
            return Err(YamlProblem::BadValue {
                key,
                problem: format!("must be within [0, 1], found {v}"),
            });
        }
    }
    if free_thresh >= occupied_thresh {
        return Err(YamlProblem::ThresholdsOutOfOrder {
            free: free_thresh,
            occupied: occupied_thresh,
        });
    }
    Ok(MapYaml {
        image,
        resolution,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode: raw.mode.unwrap_or_default(),
    })
}

/// Loads a ROS `map_server` map from its YAML file (see the module docs).
pub fn load_map(yaml_path: &Path) -> Result<OccupancyGrid, MapIoError> {
    let bytes = fs::read(yaml_path).map_err(|source| MapIoError::Io {
        action: "read the map YAML",
        path: yaml_path.to_path_buf(),
        source,
    })?;
    let yaml_err = |problem| MapIoError::Yaml {
        problem,
        path: yaml_path.to_path_buf(),
    };
    let text = std::str::from_utf8(&bytes).map_err(|e| {
        yaml_err(YamlProblem::NotUtf8 {
            valid_up_to: e.valid_up_to(),
        })
    })?;
    let meta = parse_map_yaml(text).map_err(yaml_err)?;
    let folder = yaml_path.parent().unwrap_or_else(|| Path::new(""));
    let image_path = folder.join(&meta.image);
    let pgm = load_pgm(&image_path)?;
    Ok(grid_from_pgm(&pgm, &meta))
}

/// Reads and parses a PGM file.
pub fn load_pgm(path: &Path) -> Result<Pgm, MapIoError> {
    let bytes = fs::read(path).map_err(|source| MapIoError::Io {
        action: "read the map image",
        path: path.to_path_buf(),
        source,
    })?;
    parse_pgm(&bytes).map_err(|problem| MapIoError::Pgm {
        problem,
        path: path.to_path_buf(),
    })
}

/// Turns an image into a grid with the YAML's settings (see the module docs).
pub fn grid_from_pgm(pgm: &Pgm, meta: &MapYaml) -> OccupancyGrid {
    let mut lut = [UNKNOWN; 256];
    for (v, cell) in (0u8..=255).zip(lut.iter_mut()) {
        *cell = pixel_to_cell(pgm.sample_255(v), meta);
    }
    let (w, h) = (pgm.width, pgm.height);
    let mut data = vec![UNKNOWN; w * h];
    if w > 0 {
        for (r, row) in pgm.pixels.chunks_exact(w).take(h).enumerate() {
            let start = (h - 1 - r) * w;
            for (dst, &v) in data[start..start + w].iter_mut().zip(row) {
                *dst = lut[usize::from(v)];
            }
        }
    }
    OccupancyGrid {
        width: w,
        height: h,
        resolution: meta.resolution,
        origin: meta.origin,
        data,
    }
}

/// The cell value of one 0..=255 pixel, exactly as ROS 1 `map_server` computes it.
fn pixel_to_cell(v: u8, meta: &MapYaml) -> i8 {
    let c = if meta.negate { 255 - v } else { v };
    if meta.mode == MapMode::Raw {
        return if c <= 100 { c as i8 } else { UNKNOWN };
    }
    let p = (255.0 - f64::from(c)) / 255.0;
    if p > meta.occupied_thresh {
        100
    } else if p < meta.free_thresh {
        0
    } else if meta.mode == MapMode::Trinary {
        UNKNOWN
    } else {
        let ratio = (p - meta.free_thresh) / (meta.occupied_thresh - meta.free_thresh);
        // `as` truncates towards zero like the C++ assignment to `unsigned char`.
        (1.0 + 98.0 * ratio).clamp(1.0, 99.0) as i8
    }
}

// ---------------------------------------------------------------------------------------
// PGM parsing

fn is_ws(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c)
}

fn shorten(s: &str) -> String {
    const MAX: usize = 200;
    if s.len() <= MAX {
        return s.to_string();
    }
    let mut end = MAX;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &s[..end])
}

fn escaped(bytes: &[u8]) -> String {
    shorten(
        &bytes
            .iter()
            .flat_map(|b| b.escape_ascii())
            .map(char::from)
            .collect::<String>(),
    )
}

/// Reads whitespace-separated tokens, skipping `#` comments.
struct Tokens<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Tokens<'a> {
    fn skip_space_and_comments(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if is_ws(b) {
                self.pos += 1;
            } else if b == b'#' {
                self.skip_comment();
            } else {
                break;
            }
        }
    }

    /// Skips from `#` to the end of the line, the line end included.
    fn skip_comment(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            self.pos += 1;
            if b == b'\n' || b == b'\r' {
                break;
            }
        }
    }

    fn next_token(&mut self) -> Option<&'a [u8]> {
        self.skip_space_and_comments();
        let start = self.pos;
        while let Some(&b) = self.bytes.get(self.pos) {
            if is_ws(b) || b == b'#' {
                break;
            }
            self.pos += 1;
        }
        (self.pos > start).then(|| &self.bytes[start..self.pos])
    }
}

/// A decimal integer, or `None` if the token is not one (or exceeds `u64`).
fn parse_uint(tok: &[u8]) -> Option<u64> {
    let mut n: u64 = 0;
    for &b in tok {
        if !b.is_ascii_digit() {
            return None;
        }
        n = n.checked_mul(10)?.checked_add(u64::from(b - b'0'))?;
    }
    Some(n)
}

fn header_value(t: &mut Tokens<'_>, field: &'static str) -> Result<u64, PgmError> {
    let tok = t
        .next_token()
        .ok_or(PgmError::HeaderTruncated { expected: field })?;
    parse_uint(tok).ok_or_else(|| PgmError::BadHeaderValue {
        field,
        text: escaped(tok),
    })
}

/// Parses a binary (`P5`) or ASCII (`P2`) 8-bit PGM image. Never panics.
pub fn parse_pgm(bytes: &[u8]) -> Result<Pgm, PgmError> {
    if bytes.len() < 2 {
        if bytes.is_empty() || bytes == b"P" {
            return Err(PgmError::HeaderTruncated {
                expected: "magic number P2 or P5",
            });
        }
        return Err(PgmError::WrongMagic {
            found: escaped(bytes),
        });
    }
    let ascii = match &bytes[..2] {
        b"P5" => false,
        b"P2" => true,
        _ => {
            return Err(PgmError::WrongMagic {
                found: escaped(&bytes[..bytes.len().min(8)]),
            });
        }
    };
    if let Some(&b) = bytes.get(2)
        && !(is_ws(b) || b == b'#')
    {
        return Err(PgmError::WrongMagic {
            found: escaped(&bytes[..bytes.len().min(8)]),
        });
    }
    let mut t = Tokens { bytes, pos: 2 };
    let width = header_value(&mut t, "width")?;
    let height = header_value(&mut t, "height")?;
    let maxval = header_value(&mut t, "maxval")?;
    if width > MAX_SIDE as u64
        || height > MAX_SIDE as u64
        || width.saturating_mul(height) > MAX_CELLS as u64
    {
        return Err(PgmError::TooLarge { width, height });
    }
    let (width, height) = (width as usize, height as usize);
    if width == 0 || height == 0 {
        return Err(PgmError::Empty { width, height });
    }
    let maxval = match maxval {
        0 => {
            return Err(PgmError::BadHeaderValue {
                field: "maxval",
                text: "0".into(),
            });
        }
        1..=255 => maxval as u8,
        256..=65535 => {
            return Err(PgmError::SixteenBit {
                maxval: maxval as u32,
            });
        }
        _ => {
            return Err(PgmError::BadHeaderValue {
                field: "maxval",
                text: maxval.to_string(),
            });
        }
    };
    let expected = width * height;
    let pixels = if ascii {
        ascii_pixels(&mut t, expected, maxval)?
    } else {
        // Exactly one whitespace byte (or a comment line) separates maxval from the data.
        match bytes.get(t.pos) {
            None => {
                return Err(PgmError::PixelDataTruncated { expected, found: 0 });
            }
            Some(b'#') => t.skip_comment(),
            Some(_) => t.pos += 1,
        }
        let data = bytes.get(t.pos..).unwrap_or(&[]);
        if data.len() < expected {
            return Err(PgmError::PixelDataTruncated {
                expected,
                found: data.len(),
            });
        }
        if data.len() > expected {
            return Err(PgmError::TrailingData {
                expected,
                extra: data.len() - expected,
            });
        }
        if maxval < 255
            && let Some((index, &value)) = data.iter().enumerate().find(|&(_, &v)| v > maxval)
        {
            return Err(PgmError::PixelAboveMaxval {
                index,
                value: u32::from(value),
                maxval,
            });
        }
        data.to_vec()
    };
    Ok(Pgm {
        width,
        height,
        maxval,
        pixels,
    })
}

fn ascii_pixels(t: &mut Tokens<'_>, expected: usize, maxval: u8) -> Result<Vec<u8>, PgmError> {
    // Every sample takes at least two bytes ("0 "), so cap the reservation by the input.
    let mut pixels = Vec::with_capacity(expected.min(t.bytes.len() / 2 + 1));
    while pixels.len() < expected {
        let index = pixels.len();
        let Some(tok) = t.next_token() else {
            return Err(PgmError::PixelDataTruncated {
                expected,
                found: index,
            });
        };
        let value = parse_uint(tok).ok_or_else(|| PgmError::BadPixel {
            index,
            text: escaped(tok),
        })?;
        if value > u64::from(maxval) {
            return Err(PgmError::PixelAboveMaxval {
                index,
                value: u32::try_from(value).unwrap_or(u32::MAX),
                maxval,
            });
        }
        pixels.push(value as u8);
    }
    let mut extra = 0;
    while t.next_token().is_some() {
        extra += 1;
    }
    if extra > 0 {
        return Err(PgmError::TrailingData { expected, extra });
    }
    Ok(pixels)
}

// ---------------------------------------------------------------------------------------
// Export

/// How [`save_map_with`] encodes occupancy values as pixels (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum SaveMode {
    /// Like ROS `map_saver`: 0 / 205 / 254. Exact for values in `{-1, 0, 100}`.
    #[default]
    Trinary,
    /// `mode: scale`: exact for every grid with values in `0..=100` (no unknown cells).
    Scale,
    /// `mode: raw`: exact for every valid grid.
    Raw,
}

/// `free_thresh` of a scale export: pixel level 216.
const SCALE_FREE_PIXEL: u8 = 216;
/// `occupied_thresh` of a scale export: pixel level 20.
const SCALE_OCC_PIXEL: u8 = 20;

fn pixel_level(v: u8) -> f64 {
    (255.0 - f64::from(v)) / 255.0
}

/// The pixel a scale export writes for an occupancy value in `0..=100`.
fn scale_pixel(value: i8) -> u8 {
    match value {
        i8::MIN..=0 => 255,
        1..=98 => 217 - 2 * value as u8,
        99 => SCALE_OCC_PIXEL,
        _ => 0,
    }
}

fn trinary_pixel(value: i8) -> u8 {
    if (0..=25).contains(&value) {
        254
    } else if value >= OCCUPIED_MIN {
        0
    } else {
        205
    }
}

fn raw_pixel(value: i8) -> u8 {
    if value < 0 { 255 } else { value as u8 }
}

/// Saves a grid as `dir/stem.pgm` + `dir/stem.yaml` like ROS `map_saver` (trinary) and
/// returns the YAML's path. Same as [`save_map_with`] with [`SaveMode::Trinary`].
pub fn save_map(grid: &OccupancyGrid, dir: &Path, stem: &str) -> Result<PathBuf, MapIoError> {
    save_map_with(grid, dir, stem, SaveMode::Trinary)
}

/// Saves a grid as `dir/stem.pgm` + `dir/stem.yaml` in the given mode and returns the
/// YAML's path. Both files are replaced atomically, the image first.
pub fn save_map_with(
    grid: &OccupancyGrid,
    dir: &Path,
    stem: &str,
    mode: SaveMode,
) -> Result<PathBuf, MapIoError> {
    let yaml_path = dir.join(format!("{stem}.yaml"));
    let bad = |problem: String| MapIoError::Unrepresentable {
        problem,
        path: yaml_path.clone(),
    };
    if stem.is_empty()
        || stem.starts_with('.')
        || stem.contains(['/', '\\', '\0'])
        || stem.chars().any(char::is_control)
    {
        return Err(bad(format!(
            "the stem `{}` is not a plain file name",
            stem.escape_debug()
        )));
    }
    check_grid(grid).map_err(&bad)?;
    if mode == SaveMode::Scale && grid.data.contains(&UNKNOWN) {
        return Err(bad(
            "the grid has unknown cells, which scale mode cannot store; use raw or trinary".into(),
        ));
    }
    let pgm_name = format!("{stem}.pgm");
    let pgm_path = dir.join(&pgm_name);
    let encode: fn(i8) -> u8 = match mode {
        SaveMode::Trinary => trinary_pixel,
        SaveMode::Scale => scale_pixel,
        SaveMode::Raw => raw_pixel,
    };
    let (w, h) = (grid.width, grid.height);
    let header = format!(
        "P5\n# CREATOR: waymark-maps {} m/pix\n{w} {h}\n255\n",
        yaml_float(grid.resolution)
    );
    let mut pgm = Vec::with_capacity(header.len() + w * h);
    pgm.extend_from_slice(header.as_bytes());
    for r in 0..h {
        let start = (h - 1 - r) * w;
        pgm.extend(grid.data[start..start + w].iter().map(|&v| encode(v)));
    }

    let (map_mode, occ, free) = match mode {
        SaveMode::Trinary => (MapMode::Trinary, 0.65, 0.196),
        SaveMode::Scale => (
            MapMode::Scale,
            pixel_level(SCALE_OCC_PIXEL),
            pixel_level(SCALE_FREE_PIXEL),
        ),
        SaveMode::Raw => (MapMode::Raw, 0.65, 0.196),
    };
    let image = serde_norway::to_string(&pgm_name)
        .map_err(|e| bad(format!("cannot quote the image name: {e}")))?;
    let yaml = format!(
        "image: {}\nmode: {}\nresolution: {}\norigin: [{}, {}, {}]\nnegate: 0\noccupied_thresh: {}\nfree_thresh: {}\n",
        image.trim_end(),
        map_mode.as_str(),
        yaml_float(grid.resolution),
        yaml_float(grid.origin[0]),
        yaml_float(grid.origin[1]),
        yaml_float(grid.origin[2]),
        yaml_float(occ),
        yaml_float(free),
    );
    write_atomically(&pgm_path, &pgm)?;
    write_atomically(&yaml_path, yaml.as_bytes())?;
    Ok(yaml_path)
}

pub(crate) fn check_grid(grid: &OccupancyGrid) -> Result<(), String> {
    let cells = grid.width.checked_mul(grid.height);
    if cells != Some(grid.data.len()) {
        return Err(format!(
            "its data has {} values, not width × height = {} × {}",
            grid.data.len(),
            grid.width,
            grid.height
        ));
    }
    if grid.width == 0 || grid.height == 0 {
        return Err(format!("it is empty ({} × {})", grid.width, grid.height));
    }
    if !(grid.resolution.is_finite() && grid.resolution > 0.0) {
        return Err(format!(
            "its resolution {} is not positive",
            grid.resolution
        ));
    }
    if !grid.origin.iter().all(|v| v.is_finite()) {
        return Err(format!("its origin {:?} is not finite", grid.origin));
    }
    if let Some((i, v)) = grid
        .data
        .iter()
        .enumerate()
        .find(|&(_, &v)| !(-1..=100).contains(&v))
    {
        return Err(format!("cell {i} has value {v}, outside -1..=100"));
    }
    Ok(())
}

/// The shortest decimal that reads back as the same `f64`, in a form every YAML reader
/// takes as a float (`1.0e-7`, never `1e-7`).
fn yaml_float(v: f64) -> String {
    let s = format!("{v:?}");
    match s.split_once('e') {
        Some((mantissa, exp)) => {
            let mantissa = if mantissa.contains('.') {
                mantissa.to_string()
            } else {
                format!("{mantissa}.0")
            };
            let exp = if exp.starts_with('-') {
                exp.to_string()
            } else {
                format!("+{exp}")
            };
            format!("{mantissa}e{exp}")
        }
        None => s,
    }
}

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to a temporary file beside `path`, syncs it and renames it over `path`.
/// The temporary file is removed on failure.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), MapIoError> {
    let dir = path.parent().unwrap_or_else(|| Path::new(""));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.tmp-{}-{n}", std::process::id()));
    let io = |action: &'static str, path: &Path| {
        let path = path.to_path_buf();
        move |source| MapIoError::Io {
            action,
            path,
            source,
        }
    };
    let result = (|| {
        let mut f = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(io("create a temporary file", &tmp))?;
        f.write_all(bytes).map_err(io("write", &tmp))?;
        f.sync_all().map_err(io("sync to disk", &tmp))?;
        drop(f);
        fs::rename(&tmp, path).map_err(io("rename the temporary file into place", path))
    })();
    if result.is_err() {
        // Best effort: the temporary file may not exist.
        let _ = fs::remove_file(&tmp);
        return result;
    }
    // Make the rename itself durable. Not every platform can open a folder; ignore that.
    if let Ok(d) = fs::File::open(if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    }) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn meta(mode: MapMode) -> MapYaml {
        MapYaml {
            image: "m.pgm".into(),
            resolution: 0.05,
            origin: [0.0, 0.0, 0.0],
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
            mode,
        }
    }

    fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.join(name);
        fs::write(&p, bytes).unwrap();
        p
    }

    const YAML: &str = "image: m.pgm\nresolution: 0.5\norigin: [1.0, -2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";

    fn load_err(yaml: &str, pgm: &[u8]) -> MapIoError {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "m.pgm", pgm);
        let y = write(dir.path(), "m.yaml", yaml.as_bytes());
        load_map(&y).unwrap_err()
    }

    #[test]
    fn tiny_p2_orientation_and_origin() {
        // Top row: occupied, free, unknown. Bottom row: free, free, occupied.
        let pgm = b"P2\n# a comment\n3 2\n# another\n255\n0 254 205\n254 254 0\n";
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "m.pgm", pgm);
        let y = write(dir.path(), "m.yaml", YAML.as_bytes());
        let g = load_map(&y).unwrap();
        assert_eq!((g.width, g.height), (3, 2));
        assert_eq!(g.resolution, 0.5);
        assert_eq!(g.origin, [1.0, -2.0, 0.0]);
        // Row 0 (bottom) is the last PGM row.
        assert_eq!(g.data, vec![0, 0, 100, 100, 0, -1]);
        assert_eq!(g.get((0, 1)), Some(100));
        // The lower-left pixel's corner is the origin.
        let c = g.cell_center((0, 0));
        assert!((c.x - 1.25).abs() < 1e-12 && (c.y - -1.75).abs() < 1e-12);
    }

    #[test]
    fn p5_and_p2_agree_and_header_variants() {
        let p5 = b"P5 #c\n2#c\n\t2\r\n255\n\x00\xfe\xcd\x00";
        let p2 = b"P2\r\n2 2 255\r\n0\t254\r\n205 0";
        let a = parse_pgm(p5).unwrap();
        let b = parse_pgm(p2).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.pixels, vec![0, 254, 205, 0]);
        // A comment right after maxval ends the header.
        let c = parse_pgm(b"P5\n1 1\n255# hi\n\x07").unwrap();
        assert_eq!(c.pixels, vec![7]);
    }

    #[test]
    fn negate_and_small_maxval() {
        let mut m = meta(MapMode::Trinary);
        m.negate = true;
        let pgm = parse_pgm(b"P2 3 1 255 0 255 128").unwrap();
        assert_eq!(grid_from_pgm(&pgm, &m).data, vec![0, 100, -1]);
        // maxval 1: 0 → 0 (black, occupied), 1 → 255 (white, free).
        let pgm = parse_pgm(b"P2 2 1 1 0 1").unwrap();
        assert_eq!(
            grid_from_pgm(&pgm, &meta(MapMode::Trinary)).data,
            vec![100, 0]
        );
    }

    #[test]
    fn scale_and_raw_modes_follow_map_server() {
        let m = meta(MapMode::Scale);
        assert_eq!(pixel_to_cell(0, &m), 100);
        assert_eq!(pixel_to_cell(255, &m), 0);
        // p = 0.4 → ratio (0.4 - 0.196) / 0.454 = 0.449 → 1 + 44.03 → 45.
        let v = 153u8; // p = 102/255 = 0.4
        assert_eq!(pixel_to_cell(v, &m), 45);
        let m = meta(MapMode::Raw);
        assert_eq!(pixel_to_cell(0, &m), 0);
        assert_eq!(pixel_to_cell(100, &m), 100);
        assert_eq!(pixel_to_cell(101, &m), -1);
        assert_eq!(pixel_to_cell(255, &m), -1);
    }

    #[test]
    fn scale_export_pixels_read_back_exactly() {
        let text =
            YAML.replace(
                "occupied_thresh: 0.65",
                &format!(
                    "occupied_thresh: {}",
                    yaml_float(pixel_level(SCALE_OCC_PIXEL))
                ),
            )
            .replace(
                "free_thresh: 0.196",
                &format!("free_thresh: {}", yaml_float(pixel_level(SCALE_FREE_PIXEL))),
            ) + "mode: scale\n";
        let m = parse_map_yaml(&text).unwrap();
        assert_eq!(m.mode, MapMode::Scale);
        for k in 0..=100i8 {
            assert_eq!(pixel_to_cell(scale_pixel(k), &m), k, "value {k}");
        }
    }

    #[test]
    fn every_save_mode_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let mut g = OccupancyGrid::new(17, 9, 0.0123456789, [-3.25, 1.0e-7], 0);
        g.origin[2] = 0.3;
        for (i, v) in g.data.iter_mut().enumerate() {
            *v = (i % 101) as i8;
        }
        for (mode, stem) in [(SaveMode::Scale, "s"), (SaveMode::Raw, "r")] {
            let y = save_map_with(&g, dir.path(), stem, mode).unwrap();
            assert_eq!(load_map(&y).unwrap(), g, "{mode:?}");
        }
        g.data[5] = -1;
        let y = save_map_with(&g, dir.path(), "r2", SaveMode::Raw).unwrap();
        assert_eq!(load_map(&y).unwrap(), g);
        let e = save_map_with(&g, dir.path(), "s2", SaveMode::Scale).unwrap_err();
        assert!(matches!(e, MapIoError::Unrepresentable { .. }), "{e}");
        assert!(!dir.path().join("s2.pgm").exists());
        for (i, v) in g.data.iter_mut().enumerate() {
            *v = [-1, 0, 100][i % 3];
        }
        let y = save_map(&g, dir.path(), "t").unwrap();
        assert_eq!(load_map(&y).unwrap(), g);
        // Overwriting works and leaves no temporary files behind.
        save_map(&g, dir.path(), "t").unwrap();
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
    }

    #[test]
    fn trinary_save_is_lossy_like_map_saver() {
        let dir = tempfile::tempdir().unwrap();
        let mut g = OccupancyGrid::new(4, 1, 0.05, [0.0, 0.0], 0);
        g.data = vec![25, 26, 64, 65];
        let y = save_map(&g, dir.path(), "m").unwrap();
        assert_eq!(load_map(&y).unwrap().data, vec![0, -1, -1, 100]);
    }

    #[test]
    fn save_rejects_bad_grids_and_stems() {
        let dir = tempfile::tempdir().unwrap();
        let mut g = OccupancyGrid::new(2, 2, 0.05, [0.0, 0.0], 0);
        for stem in ["", "a/b", ".hidden"] {
            assert!(save_map(&g, dir.path(), stem).is_err(), "{stem:?}");
        }
        g.data.pop();
        let e = save_map(&g, dir.path(), "m").unwrap_err().to_string();
        assert!(e.contains("width × height") && e.ends_with("m.yaml"), "{e}");
        g.data.push(101);
        assert!(save_map(&g, dir.path(), "m").is_err());
        g.data[3] = 0;
        g.resolution = f64::NAN;
        assert!(save_map(&g, dir.path(), "m").is_err());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn save_into_missing_folder_fails_cleanly() {
        let dir = tempfile::tempdir().unwrap();
        let g = OccupancyGrid::new(2, 2, 0.05, [0.0, 0.0], 0);
        let e = save_map(&g, &dir.path().join("nope"), "m").unwrap_err();
        assert!(matches!(e, MapIoError::Io { .. }), "{e}");
    }

    #[test]
    fn yaml_floats_read_back() {
        for v in [0.1, 1.0e-7, 1.0e20, -8.0, 0.066667, 1.0 / 3.0, 0.0, -0.0] {
            let s = yaml_float(v);
            let back: f64 = serde_norway::from_str(&s).unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{s}");
        }
        assert_eq!(yaml_float(1e-7), "1.0e-7");
        assert_eq!(yaml_float(1e20), "1.0e+20");
    }

    // ---- errors, one test per case

    #[test]
    fn truncated_header() {
        for (bytes, expected) in [
            (&b""[..], "magic"),
            (b"P5\n", "width"),
            (b"P5\n10", "height"),
            (b"P5 10 # c\n", "height"),
            (b"P2 10 10", "maxval"),
        ] {
            match parse_pgm(bytes) {
                Err(PgmError::HeaderTruncated { expected: e }) => assert!(e.contains(expected)),
                other => panic!("{bytes:?}: {other:?}"),
            }
        }
        let e = load_err(YAML, b"P5\n3").to_string();
        assert!(
            e.starts_with("PGM header truncated: expected height in ") && e.ends_with("m.pgm"),
            "{e}"
        );
    }

    #[test]
    fn truncated_pixel_data() {
        assert_eq!(
            parse_pgm(b"P5\n3 2\n255\n\x00\x00\x00"),
            Err(PgmError::PixelDataTruncated {
                expected: 6,
                found: 3
            })
        );
        assert_eq!(
            parse_pgm(b"P5\n3 2\n255"),
            Err(PgmError::PixelDataTruncated {
                expected: 6,
                found: 0
            })
        );
        assert_eq!(
            parse_pgm(b"P2 3 2 255 0 0 0 0"),
            Err(PgmError::PixelDataTruncated {
                expected: 6,
                found: 4
            })
        );
        let e = load_err(YAML, b"P5 2 2 255 \x00").to_string();
        assert!(
            e.contains("expected 4 pixels, found 1") && e.ends_with("m.pgm"),
            "{e}"
        );
    }

    #[test]
    fn size_mismatch_more_pixels() {
        assert_eq!(
            parse_pgm(b"P5 1 2 255\n\x00\x00\x00"),
            Err(PgmError::TrailingData {
                expected: 2,
                extra: 1
            })
        );
        assert_eq!(
            parse_pgm(b"P2 1 2 255\n0 0 0 0\n"),
            Err(PgmError::TrailingData {
                expected: 2,
                extra: 2
            })
        );
    }

    #[test]
    fn wrong_magic() {
        for bytes in [&b"P6 1 1 255 abc"[..], b"\x89PNG\r\n", b"P55 1 1", b"x"] {
            assert!(
                matches!(parse_pgm(bytes), Err(PgmError::WrongMagic { .. })),
                "{bytes:?}"
            );
        }
        let e = load_err(YAML, b"P6\n1 1\n255\n\0\0\0").to_string();
        assert!(e.contains("found `P6") && e.ends_with("m.pgm"), "{e}");
    }

    #[test]
    fn sixteen_bit_and_bad_values() {
        assert_eq!(
            parse_pgm(b"P5 1 1 65535\n\0\0"),
            Err(PgmError::SixteenBit { maxval: 65535 })
        );
        assert!(matches!(
            parse_pgm(b"P5 1 1 0\n\0"),
            Err(PgmError::BadHeaderValue {
                field: "maxval",
                ..
            })
        ));
        assert!(matches!(
            parse_pgm(b"P5 -1 1 255\n\0"),
            Err(PgmError::BadHeaderValue { field: "width", .. })
        ));
        assert!(matches!(
            parse_pgm(b"P2 2 1 255 0 x"),
            Err(PgmError::BadPixel { index: 1, .. })
        ));
        assert!(matches!(
            parse_pgm(b"P2 2 1 100 0 101"),
            Err(PgmError::PixelAboveMaxval { index: 1, .. })
        ));
        assert!(matches!(
            parse_pgm(b"P5 2 1 100\n\x00\x65"),
            Err(PgmError::PixelAboveMaxval { index: 1, .. })
        ));
        assert!(matches!(
            parse_pgm(b"P5 0 3 255\n"),
            Err(PgmError::Empty { .. })
        ));
    }

    #[test]
    fn huge_dimensions_rejected_before_allocating() {
        for header in [
            &b"P5 50001 1 255\n"[..],
            b"P5 20001 20001 255\n",
            b"P2 99999999999999999999999 1 255\n",
        ] {
            let r = parse_pgm(header);
            assert!(
                matches!(
                    r,
                    Err(PgmError::TooLarge { .. } | PgmError::BadHeaderValue { .. })
                ),
                "{r:?}"
            );
        }
        // 50 000 × 8 000 = 400 M is allowed by the size check and fails on the data.
        assert!(matches!(
            parse_pgm(b"P5 50000 8000 255\n"),
            Err(PgmError::PixelDataTruncated { .. })
        ));
        assert!(matches!(
            parse_pgm(b"P2 50000 8000 255\n1"),
            Err(PgmError::PixelDataTruncated { found: 1, .. })
        ));
    }

    #[test]
    fn missing_yaml_key() {
        for key in [
            "image",
            "resolution",
            "origin",
            "negate",
            "occupied_thresh",
            "free_thresh",
        ] {
            let yaml: String = YAML
                .lines()
                .filter(|l| !l.starts_with(&format!("{key}:")))
                .map(|l| format!("{l}\n"))
                .collect();
            assert_eq!(parse_map_yaml(&yaml), Err(YamlProblem::MissingKey(key)));
        }
        let e = load_err(&YAML.replace("negate: 0\n", ""), b"P2 1 1 255 0").to_string();
        assert!(
            e.starts_with("map YAML is missing the key `negate` in "),
            "{e}"
        );
        assert!(e.ends_with("m.yaml"), "{e}");
    }

    #[test]
    fn bad_resolution() {
        for r in ["0", "-0.05", ".nan", ".inf"] {
            let yaml = YAML.replace("resolution: 0.5", &format!("resolution: {r}"));
            assert!(
                matches!(
                    parse_map_yaml(&yaml),
                    Err(YamlProblem::BadValue {
                        key: "resolution",
                        ..
                    })
                ),
                "{r}"
            );
        }
    }

    #[test]
    fn thresholds_out_of_order() {
        let yaml = YAML.replace("free_thresh: 0.196", "free_thresh: 0.7");
        assert!(matches!(
            parse_map_yaml(&yaml),
            Err(YamlProblem::ThresholdsOutOfOrder { .. })
        ));
        let yaml = YAML.replace("occupied_thresh: 0.65", "occupied_thresh: 1.5");
        assert!(matches!(
            parse_map_yaml(&yaml),
            Err(YamlProblem::BadValue {
                key: "occupied_thresh",
                ..
            })
        ));
    }

    #[test]
    fn other_yaml_values() {
        let yaml = YAML.replace("[1.0, -2.0, 0.0]", "[1.0, 2.0]");
        assert!(matches!(
            parse_map_yaml(&yaml),
            Err(YamlProblem::BadValue { key: "origin", .. })
        ));
        let m = parse_map_yaml(&format!("{YAML}mode: scale\nextra: 3\n")).unwrap();
        assert_eq!(m.mode, MapMode::Scale);
        assert!(matches!(
            parse_map_yaml(&format!("{YAML}mode: fancy\n")),
            Err(YamlProblem::Syntax(_))
        ));
        let m = parse_map_yaml(&YAML.replace("negate: 0", "negate: true")).unwrap();
        assert!(m.negate);
    }

    #[test]
    fn unreadable_image_path() {
        let dir = tempfile::tempdir().unwrap();
        let y = write(
            dir.path(),
            "m.yaml",
            YAML.replace("m.pgm", "missing.pgm").as_bytes(),
        );
        let e = load_map(&y).unwrap_err();
        assert!(matches!(e, MapIoError::Io { .. }));
        let msg = e.to_string();
        assert!(msg.starts_with("cannot read the map image: "), "{msg}");
        assert!(msg.ends_with("missing.pgm"), "{msg}");
        let e = load_map(&dir.path().join("nope.yaml")).unwrap_err();
        assert!(e.to_string().ends_with("nope.yaml"));
    }

    #[test]
    fn garbage_and_non_utf8_yaml() {
        let e = load_err("image: m.pgm\nresolution: \u{0}\n", b"P2 1 1 255 0");
        assert!(matches!(e, MapIoError::Yaml { .. }), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let y = write(dir.path(), "m.yaml", b"image: \xff\xfe\n");
        let e = load_map(&y).unwrap_err();
        assert!(
            matches!(
                e,
                MapIoError::Yaml {
                    problem: YamlProblem::NotUtf8 { valid_up_to: 7 },
                    ..
                }
            ),
            "{e}"
        );
        for text in [
            "",
            "[1, 2",
            "just a string",
            "- a\n- b\n",
            "{{{",
            "resolution: abc",
        ] {
            assert!(parse_map_yaml(text).is_err(), "{text:?}");
        }
    }

    proptest! {
        #[test]
        fn random_pgm_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = parse_pgm(&bytes);
        }

        #[test]
        fn random_pgm_after_valid_header_never_panic(
            ascii in any::<bool>(),
            w in 0usize..6,
            h in 0usize..6,
            maxval in 0u32..300,
            tail in proptest::collection::vec(any::<u8>(), 0..60),
        ) {
            let mut bytes = format!("{} {w} {h} {maxval}\n", if ascii { "P2" } else { "P5" }).into_bytes();
            bytes.extend(tail);
            if let Ok(p) = parse_pgm(&bytes) {
                prop_assert_eq!(p.pixels.len(), p.width * p.height);
                let g = grid_from_pgm(&p, &meta(MapMode::Scale));
                prop_assert_eq!(g.data.len(), p.width * p.height);
            }
        }

        #[test]
        fn random_yaml_never_panics(text in "\\PC{0,200}") {
            let _ = parse_map_yaml(&text);
        }

        #[test]
        fn yaml_like_strings_never_panic(
            keys in proptest::collection::vec(
                prop_oneof![
                    Just("image"), Just("resolution"), Just("origin"), Just("negate"),
                    Just("occupied_thresh"), Just("free_thresh"), Just("mode"),
                ],
                0..8,
            ),
            values in proptest::collection::vec("[-0-9.a-z\\[\\], ]{0,12}", 8),
        ) {
            let text: String = keys
                .iter()
                .zip(&values)
                .map(|(k, v)| format!("{k}: {v}\n"))
                .collect();
            let _ = parse_map_yaml(&text);
        }
    }

    // ---- the public maps in ../shared/data/maps

    fn shared_maps() -> Option<PathBuf> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/maps");
        if dir.is_dir() {
            Some(dir)
        } else {
            eprintln!(
                "skipping: the public test maps are absent (expected at {})",
                dir.display()
            );
            None
        }
    }

    #[test]
    fn shared_maps_load_with_expected_sizes_and_round_trip() {
        let Some(root) = shared_maps() else {
            return;
        };
        let expected = [
            ("lse-arena", 80, 60, 0.05),
            ("willow", 584, 526, 0.1),
            ("tuw-cave", 500, 500, 0.032),
            ("tuw-warehouse008", 300, 300, 0.066667),
            ("tuw-warehouse032", 600, 600, 0.066667),
            ("tuw-single", 600, 600, 0.05),
            ("tuw-test04", 500, 500, 0.032),
        ];
        let out = tempfile::tempdir().unwrap();
        for (name, w, h, res) in expected {
            let yaml = root.join(name).join("map.yaml");
            let g = load_map(&yaml).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!((g.width, g.height, g.resolution), (w, h, res), "{name}");
            let (free, occ, _) = g.census();
            assert!(free > 0 && occ > 0, "{name}: {free} free, {occ} occupied");
            assert!(g.data.iter().all(|v| [-1, 0, 100].contains(v)), "{name}");
            let saved = save_map(&g, out.path(), name).unwrap();
            assert_eq!(load_map(&saved).unwrap(), g, "{name} round trip");
        }
    }

    #[test]
    fn shared_test04_is_ascii_with_comments() {
        let Some(root) = shared_maps() else {
            return;
        };
        let dir = root.join("tuw-test04");
        let bytes = fs::read(dir.join("map.pgm")).unwrap();
        assert!(bytes.starts_with(b"P2\n#"));
        let text = fs::read_to_string(dir.join("map.yaml")).unwrap();
        let meta = parse_map_yaml(&text).unwrap();
        assert_eq!(meta.occupied_thresh, 0.4);
        assert_eq!(meta.origin, [-8.0, -8.0, 0.0]);
        let pgm = parse_pgm(&bytes).unwrap();
        assert_eq!((pgm.width, pgm.height, pgm.maxval), (500, 500, 255));
    }
}
