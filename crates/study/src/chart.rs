//! The bar chart of the paper's Figure 6: per condition, the share of participants who
//! noticed a difference in quality, beside the share of correct forced choices.
//!
//! Drawn with a built-in 5×7 pixel font so no font file or system library is needed.

use image::{Rgb, RgbImage};

use crate::analysis::Report;

/// Colour of the "noticed a difference" bars.
const NOTICED: Rgb<u8> = Rgb([46, 89, 150]);
/// Colour of the "forced choice correct" bars.
const FORCED: Rgb<u8> = Rgb([230, 140, 40]);
const INK: Rgb<u8> = Rgb([30, 30, 30]);
const GRID: Rgb<u8> = Rgb([215, 215, 215]);
const PAPER: Rgb<u8> = Rgb([255, 255, 255]);
/// Text scale: each font pixel is this many image pixels.
const SCALE: u32 = 2;

/// 5×7 glyphs, one byte per row, bit 4 = leftmost column.
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_uppercase() {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x11, 0x1F, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        ' ' => [0; 7],
        _ => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04],
    }
}

/// Width in pixels of `text` drawn at [`SCALE`].
fn text_width(text: &str) -> u32 {
    text.chars().count() as u32 * 6 * SCALE
}

fn draw_text(img: &mut RgbImage, x: i64, y: i64, text: &str, colour: Rgb<u8>) {
    for (k, c) in text.chars().enumerate() {
        let g = glyph(c);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5 {
                if bits >> (4 - col) & 1 == 1 {
                    for dy in 0..SCALE {
                        for dx in 0..SCALE {
                            let px = x + ((k as u32 * 6 + col) * SCALE + dx) as i64;
                            let py = y + (row as u32 * SCALE + dy) as i64;
                            if px >= 0
                                && py >= 0
                                && (px as u32) < img.width()
                                && (py as u32) < img.height()
                            {
                                img.put_pixel(px as u32, py as u32, colour);
                            }
                        }
                    }
                }
            }
        }
    }
}

fn fill(img: &mut RgbImage, x0: u32, y0: u32, x1: u32, y1: u32, colour: Rgb<u8>) {
    for y in y0.min(img.height())..y1.min(img.height()) {
        for x in x0.min(img.width())..x1.min(img.width()) {
            img.put_pixel(x, y, colour);
        }
    }
}

/// The chart as PNG bytes.
pub fn bar_chart_png(report: &Report) -> Vec<u8> {
    let rows: Vec<_> = report.conditions.iter().collect();
    let group_w = 130u32;
    let (left, right, top, bottom) = (70u32, 30u32, 90u32, 70u32);
    let plot_h = 300u32;
    let width = left + right + group_w * rows.len().max(1) as u32;
    let height = top + plot_h + bottom;
    let mut img = RgbImage::from_pixel(width, height, PAPER);
    draw_text(&mut img, 20, 16, &report.title, INK);
    // Legend.
    fill(&mut img, 20, 50, 36, 66, NOTICED);
    draw_text(&mut img, 42, 52, "noticed a difference", INK);
    let lx = 42 + text_width("noticed a difference") as i64 + 30;
    fill(&mut img, lx as u32, 50, lx as u32 + 16, 66, FORCED);
    draw_text(&mut img, lx + 22, 52, "forced choice correct", INK);
    // Axis and grid, 0 to 100 %.
    let y_of = |share: f64| top + plot_h - (share.clamp(0.0, 1.0) * plot_h as f64).round() as u32;
    for k in 0..=4 {
        let y = y_of(k as f64 / 4.0);
        fill(&mut img, left, y, width - right, y + 1, GRID);
        let label = format!("{}%", k * 25);
        draw_text(
            &mut img,
            left as i64 - 8 - text_width(&label) as i64,
            y as i64 - 7,
            &label,
            INK,
        );
    }
    fill(&mut img, left, top, left + 2, top + plot_h + 1, INK);
    fill(
        &mut img,
        left,
        top + plot_h,
        width - right,
        top + plot_h + 2,
        INK,
    );
    let bar_w = 40u32;
    for (i, r) in rows.iter().enumerate() {
        let gx = left + 10 + i as u32 * group_w;
        let bars = [
            (Some(r.noticed_share), NOTICED),
            (r.forced_choice_accuracy, FORCED),
        ];
        for (j, (share, colour)) in bars.into_iter().enumerate() {
            let Some(share) = share else { continue };
            let x0 = gx + 10 + j as u32 * (bar_w + 6);
            let y0 = y_of(share);
            fill(&mut img, x0, y0, x0 + bar_w, top + plot_h, colour);
            let label = format!("{:.0}", share * 100.0);
            let tx = x0 as i64 + (bar_w as i64 - text_width(&label) as i64) / 2;
            draw_text(&mut img, tx, y0 as i64 - 18, &label, INK);
        }
        let centre = (gx + 10 + bar_w + 3) as i64;
        let name = &r.condition;
        draw_text(
            &mut img,
            centre - text_width(name) as i64 / 2,
            (top + plot_h + 12) as i64,
            name,
            INK,
        );
        let n = format!("N={}", r.n);
        draw_text(
            &mut img,
            centre - text_width(&n) as i64 / 2,
            (top + plot_h + 36) as i64,
            &n,
            INK,
        );
    }
    let mut out = Vec::new();
    image::DynamicImage::ImageRgb8(img)
        .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .expect("encoding a PNG in memory cannot fail");
    out
}
