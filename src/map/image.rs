//! Raster images for ROS maps: PGM (P5 and P2) and PNG decoding to channel samples, and
//! map_saver-style encoding of a grid (free 254, unknown 205, occupied 0, top row first).

use std::io::Cursor;

use super::error::MapError;
use super::grid::{Cell, CellState, OccupancyGrid};

/// The largest image accepted, in pixels (8192 x 8192), so a forged header cannot make
/// the loader allocate without bound.
pub(super) const MAX_PIXELS: usize = 1 << 26;

/// A decoded image: `channels` samples per pixel (1 gray, 2 gray+alpha, 3 RGB, 4 RGBA),
/// each in `0..=maxval`, rows top first.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct RasterImage {
    pub width: usize,
    pub height: usize,
    pub channels: usize,
    pub maxval: u16,
    pub samples: Vec<u16>,
}

impl RasterImage {
    /// Whether the image carries an alpha channel.
    pub fn has_alpha(&self) -> bool {
        self.channels == 2 || self.channels == 4
    }

    /// The samples of pixel (x, y), y counted from the top row.
    pub fn pixel(&self, x: usize, y: usize) -> &[u16] {
        let start = (y * self.width + x) * self.channels;
        &self.samples[start..start + self.channels]
    }
}

/// Decodes a PGM or PNG, chosen by magic bytes. `file` names the image in errors.
pub(super) fn decode_image(bytes: &[u8], file: &str) -> Result<RasterImage, MapError> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        decode_png(bytes, file)
    } else if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        decode_pgm(bytes, file)
    } else {
        let shown: String = bytes.iter().take(4).map(|b| format!("{b:02x}")).collect::<Vec<_>>().join(" ");
        Err(MapError::UnsupportedFormat {
            file: file.to_string(),
            message: if bytes.is_empty() {
                "empty image file".to_string()
            } else {
                format!("image starts with bytes [{shown}]; expected a PGM (P5, P2) or a PNG")
            },
        })
    }
}

/// The width and height an image's header declares (PGM or PNG), read without decoding
/// any pixel, so a caller can refuse an image by its size first. `None` when the header
/// is not a readable PGM or PNG header (decoding then says why).
///
/// ```
/// use fusion_nav::map::image_size;
/// assert_eq!(image_size(b"P5 8192 4096 255\n"), Some((8192, 4096)));
/// assert_eq!(image_size(b"GIF89a"), None);
/// ```
pub fn image_size(bytes: &[u8]) -> Option<(usize, usize)> {
    if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        let reader = png::Decoder::new(Cursor::new(bytes)).read_info().ok()?;
        Some((reader.info().width as usize, reader.info().height as usize))
    } else if bytes.starts_with(b"P5") || bytes.starts_with(b"P2") {
        let mut reader = PgmReader { bytes, pos: 2 };
        Some((reader.number("width").ok()? as usize, reader.number("height").ok()? as usize))
    } else {
        None
    }
}

fn image_err(file: &str, message: impl Into<String>) -> MapError {
    MapError::Image { file: file.to_string(), message: message.into() }
}

fn check_size(width: usize, height: usize, file: &str) -> Result<(), MapError> {
    if width == 0 || height == 0 {
        return Err(image_err(file, format!("image is empty ({width} x {height})")));
    }
    match width.checked_mul(height) {
        Some(n) if n <= MAX_PIXELS => Ok(()),
        _ => Err(image_err(
            file,
            format!("image is {width} x {height}, more than the {MAX_PIXELS} pixels allowed"),
        )),
    }
}

/// A cursor over a PGM header: whitespace-separated tokens, `#` comments to end of line.
struct PgmReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl PgmReader<'_> {
    fn line(&self) -> usize {
        self.bytes[..self.pos.min(self.bytes.len())].iter().filter(|&&b| b == b'\n').count() + 1
    }

    fn skip_space_and_comments(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'#' {
                while self.bytes.get(self.pos).is_some_and(|&c| c != b'\n') {
                    self.pos += 1;
                }
            } else if b.is_ascii_whitespace() {
                self.pos += 1;
            } else {
                break;
            }
        }
    }

    /// The next unsigned decimal number, or a message saying what was found instead.
    fn number(&mut self, what: &str) -> Result<u32, String> {
        self.skip_space_and_comments();
        let start = self.pos;
        while self.bytes.get(self.pos).is_some_and(u8::is_ascii_digit) {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(match self.bytes.get(self.pos) {
                None => format!("line {}: file ends where the {what} was expected", self.line()),
                Some(&b) => format!("line {}: expected the {what}, found {:?}", self.line(), b as char),
            });
        }
        std::str::from_utf8(&self.bytes[start..self.pos])
            .ok()
            .and_then(|s| s.parse::<u32>().ok())
            .ok_or_else(|| format!("line {}: the {what} is too large", self.line()))
    }
}

fn decode_pgm(bytes: &[u8], file: &str) -> Result<RasterImage, MapError> {
    let ascii = bytes.starts_with(b"P2");
    let mut reader = PgmReader { bytes, pos: 2 };
    let header =
        |reader: &mut PgmReader, what| reader.number(what).map_err(|m| image_err(file, format!("PGM {m}")));
    let width = header(&mut reader, "width")? as usize;
    let height = header(&mut reader, "height")? as usize;
    let maxval = header(&mut reader, "maxval")?;
    if !(1..=65535).contains(&maxval) {
        return Err(image_err(file, format!("PGM maxval must be between 1 and 65535, found {maxval}")));
    }
    check_size(width, height, file)?;
    let n = width * height;
    // Each ASCII sample takes at least two bytes, each binary one at least one, so the
    // bytes present bound what is worth reserving.
    let mut samples = Vec::with_capacity(n.min(bytes.len() - reader.pos.min(bytes.len())));
    if ascii {
        for i in 0..n {
            let v = reader.number("pixel value").map_err(|m| {
                image_err(
                    file,
                    format!("PGM (P2) {m} (pixel {i} of {n}: row {}, column {})", i / width, i % width),
                )
            })?;
            if v > maxval {
                return Err(image_err(
                    file,
                    format!("PGM line {}: pixel value {v} exceeds maxval {maxval}", reader.line()),
                ));
            }
            samples.push(v as u16);
        }
    } else {
        // Exactly one whitespace byte separates maxval from the raster.
        match bytes.get(reader.pos) {
            Some(b) if b.is_ascii_whitespace() => reader.pos += 1,
            _ => return Err(image_err(file, "PGM header must end with one whitespace byte after maxval")),
        }
        let sample_bytes = if maxval > 255 { 2 } else { 1 };
        let raster = &bytes[reader.pos.min(bytes.len())..];
        let need = n * sample_bytes;
        if raster.len() < need {
            return Err(image_err(
                file,
                format!(
                    "PGM (P5) is truncated: {width} x {height} at maxval {maxval} needs {need} bytes of pixels, \
                     found {} (about {} full rows)",
                    raster.len(),
                    raster.len() / (width * sample_bytes)
                ),
            ));
        }
        if sample_bytes == 1 {
            samples.extend(raster[..n].iter().map(|&b| u16::from(b)));
        } else {
            samples.extend(raster[..need].chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])));
        }
        if let Some(i) = samples.iter().position(|&v| u32::from(v) > maxval) {
            return Err(image_err(
                file,
                format!(
                    "PGM pixel value {} at row {}, column {} exceeds maxval {maxval}",
                    samples[i],
                    i / width,
                    i % width
                ),
            ));
        }
    }
    Ok(RasterImage { width, height, channels: 1, maxval: maxval as u16, samples })
}

fn decode_png(bytes: &[u8], file: &str) -> Result<RasterImage, MapError> {
    let png_err = |e: png::DecodingError| image_err(file, format!("PNG: {e}"));
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    // Palette images become RGB(A), gray below 8 bits becomes 8-bit, tRNS becomes alpha.
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder.read_info().map_err(png_err)?;
    // png 0.18 accepts a PLTE chunk whose length is not a multiple of 3 and then panics
    // while expanding it (found by fuzzing), so such a palette is refused here.
    if let Some(palette) = reader.info().palette.as_deref().filter(|p| p.len() % 3 != 0) {
        return Err(image_err(
            file,
            format!("PNG: the palette (PLTE) has {} bytes, not a whole number of RGB entries", palette.len()),
        ));
    }
    let (width, height) = (reader.info().width as usize, reader.info().height as usize);
    check_size(width, height, file)?;
    let buffer_size = reader.output_buffer_size().ok_or_else(|| image_err(file, "PNG: image too large"))?;
    // Deflate expands at most 1032:1, so a header claiming more pixels than the compressed
    // bytes can hold is refused before the buffer is allocated.
    if buffer_size > bytes.len().saturating_mul(1032) {
        return Err(image_err(
            file,
            format!("PNG is truncated: {width} x {height} cannot be encoded in {} bytes", bytes.len()),
        ));
    }
    let mut buffer = vec![0; buffer_size];
    let frame = reader.next_frame(&mut buffer).map_err(png_err)?;
    let channels = match frame.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => return Err(image_err(file, "PNG: palette was not expanded")),
    };
    let data = &buffer[..frame.buffer_size()];
    let (maxval, samples): (u16, Vec<u16>) = match frame.bit_depth {
        png::BitDepth::Eight => (255, data.iter().map(|&b| u16::from(b)).collect()),
        png::BitDepth::Sixteen => {
            (65535, data.chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect())
        }
        other => return Err(image_err(file, format!("PNG: unexpected bit depth {other:?} after expansion"))),
    };
    if samples.len() != width * height * channels {
        return Err(image_err(file, "PNG: decoded size does not match the header"));
    }
    Ok(RasterImage { width, height, channels, maxval, samples })
}

/// The map_saver grey level of a cell: free 254, unknown 205, occupied 0.
fn saver_level(state: CellState) -> u8 {
    match state {
        CellState::Free => 254,
        CellState::Unknown => 205,
        CellState::Occupied => 0,
    }
}

/// Grey levels of the grid, top row (highest y) first, as map_saver writes them.
fn saver_levels(grid: &OccupancyGrid) -> Vec<u8> {
    let mut levels = Vec::with_capacity(grid.len());
    for y in (0..grid.height() as i32).rev() {
        for x in 0..grid.width() as i32 {
            levels.push(saver_level(grid.state(Cell::new(x, y)).unwrap_or(CellState::Unknown)));
        }
    }
    levels
}

/// Encodes the grid as an 8-bit grayscale PNG in map_saver's levels (free 254, unknown 205,
/// occupied 0), top row = highest y, one pixel per cell.
///
/// ```
/// use fusion_nav::map::{encode_png, OccupancyGrid};
/// let png = encode_png(&OccupancyGrid::from_ascii(&["#.?"], 1.0));
/// assert!(png.starts_with(b"\x89PNG"));
/// ```
pub fn encode_png(grid: &OccupancyGrid) -> Vec<u8> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, grid.width() as u32, grid.height() as u32);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(png::BitDepth::Eight);
    // Writing to a Vec cannot fail and the dimensions come from a valid grid.
    let mut writer = encoder.write_header().expect("PNG header for a valid grid");
    writer.write_image_data(&saver_levels(grid)).expect("PNG data of the declared size");
    writer.finish().expect("PNG trailer");
    out
}

/// Encodes the grid as a binary PGM (P5, maxval 255) exactly as ROS map_saver does in
/// trinary mode: free 254, unknown 205, occupied 0, top row = highest y.
///
/// ```
/// use fusion_nav::map::{encode_pgm, OccupancyGrid};
/// let pgm = encode_pgm(&OccupancyGrid::from_ascii(&["#.?"], 1.0));
/// assert!(pgm.ends_with(&[0, 254, 205]));
/// ```
pub fn encode_pgm(grid: &OccupancyGrid) -> Vec<u8> {
    let mut out = format!(
        "P5\n# CREATOR: fusion-nav {:.3} m/pix\n{} {}\n255\n",
        grid.resolution_m(),
        grid.width(),
        grid.height()
    )
    .into_bytes();
    out.extend(saver_levels(grid));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p2_and_p5_decode_the_same() {
        let p2 = b"P2\n# comment\n3 2\n255\n0 1 2\n3 4 255\n";
        let mut p5 = b"P5 3 2 255\n".to_vec();
        p5.extend([0, 1, 2, 3, 4, 255]);
        let a = decode_image(p2, "a").unwrap();
        let b = decode_image(&p5, "b").unwrap();
        assert_eq!(a, b);
        assert_eq!(a.pixel(2, 1), &[255]);
    }

    #[test]
    fn sixteen_bit_p5_is_read_big_endian() {
        let mut p5 = b"P5 2 1 1000\n".to_vec();
        p5.extend([0x03, 0xe8, 0x00, 0x01]);
        let img = decode_image(&p5, "w").unwrap();
        assert_eq!((img.maxval, img.samples.clone()), (1000, vec![1000, 1]));
    }

    #[test]
    fn broken_pgms_are_errors() {
        for (bytes, want) in [
            (&b"P5 3 2 255\n\x00\x01"[..], "truncated"),
            (&b"P5 3"[..], "height"),
            (&b"P2 2 1 255\n1"[..], "pixel 1 of 2"),
            (&b"P2 2 1 10\n1 11"[..], "exceeds maxval"),
            (&b"P5 0 2 255\n"[..], "empty"),
            (&b"P5 100000 100000 255\n"[..], "allowed"),
            (&b"P5 1 1 70000\n"[..], "maxval"),
        ] {
            let err = decode_image(bytes, "bad.pgm").unwrap_err().to_string();
            assert!(err.starts_with("bad.pgm: ") && err.contains(want), "{err} should contain {want}");
        }
    }

    #[test]
    fn png_round_trip_keeps_levels_and_row_order() {
        let grid = OccupancyGrid::from_ascii(&["#..", "?.#"], 1.0);
        let img = decode_image(&encode_png(&grid), "p").unwrap();
        assert_eq!((img.width, img.height, img.channels), (3, 2, 1));
        assert_eq!(img.samples, vec![0, 254, 254, 205, 254, 0]);
        assert_eq!(decode_image(&encode_pgm(&grid), "q").unwrap().samples, img.samples);
    }
}
