//! Netpbm greyscale images: PGM (P5 binary, P2 ASCII) with 8- or 16-bit samples, read and
//! written. 16-bit samples are scaled to 8 bits.

use std::io::Write;

/// Parse a PGM file's bytes into `(width, height, pixels)`; the error says what is wrong.
pub fn decode_pgm(bytes: &[u8], out: &mut Vec<u8>) -> Result<(u32, u32), String> {
    let mut pos = 0usize;
    let mut token = || -> Result<&[u8], String> {
        loop {
            while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if pos < bytes.len() && bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
                continue;
            }
            break;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err("truncated header".into());
        }
        Ok(&bytes[start..pos])
    };
    let magic = token()?.to_vec();
    let num = |t: &[u8], what: &str| -> Result<u32, String> {
        std::str::from_utf8(t)
            .ok()
            .and_then(|s| s.parse::<u32>().ok())
            .ok_or_else(|| format!("bad {what} in the header"))
    };
    let w = num(token()?, "width")?;
    let h = num(token()?, "height")?;
    let maxval = num(token()?, "maxval")?;
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("unsupported size {w}x{h}"));
    }
    if maxval == 0 || maxval > 65535 {
        return Err(format!("bad maxval {maxval}"));
    }
    let n = w as usize * h as usize;
    out.clear();
    out.reserve(n);
    let scale = |v: u32| ((v * 255 + maxval / 2) / maxval).min(255) as u8;
    match magic.as_slice() {
        b"P5" => {
            let data = &bytes[(pos + 1).min(bytes.len())..];
            let bps = if maxval < 256 { 1 } else { 2 };
            if data.len() < n * bps {
                return Err(format!(
                    "truncated pixel data: {} of {} bytes",
                    data.len(),
                    n * bps
                ));
            }
            if bps == 1 {
                out.extend(data[..n].iter().map(|&v| scale(v as u32)));
            } else {
                out.extend(
                    data[..2 * n]
                        .chunks_exact(2)
                        .map(|c| scale(u16::from_be_bytes([c[0], c[1]]) as u32)),
                );
            }
        }
        b"P2" => {
            for i in 0..n {
                let t = token().map_err(|_| format!("truncated pixel data at sample {i}"))?;
                let v = num(t, "sample")?;
                if v > maxval {
                    return Err(format!("sample {i} above maxval"));
                }
                out.push(scale(v));
            }
        }
        m => {
            return Err(format!(
                "not a greyscale PGM (magic {:?})",
                String::from_utf8_lossy(m)
            ));
        }
    }
    Ok((w, h))
}

/// Write an 8-bit binary PGM.
pub fn write_pgm(
    w: &mut impl Write,
    width: u32,
    height: u32,
    pixels: &[u8],
) -> std::io::Result<()> {
    write!(w, "P5\n{width} {height}\n255\n")?;
    w.write_all(pixels)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_ascii() {
        let px: Vec<u8> = (0..12).map(|i| i * 20).collect();
        let mut buf = Vec::new();
        write_pgm(&mut buf, 4, 3, &px).unwrap();
        let mut out = Vec::new();
        assert_eq!(decode_pgm(&buf, &mut out).unwrap(), (4, 3));
        assert_eq!(out, px);
        let ascii = b"P2\n# a comment\n2 2\n15\n0 15\n 5 10\n";
        assert_eq!(decode_pgm(ascii, &mut out).unwrap(), (2, 2));
        assert_eq!(out, vec![0, 255, 85, 170]);
        let wide = [b"P5 1 2 65535\n".as_slice(), &[0xff, 0xff, 0x80, 0x00]].concat();
        decode_pgm(&wide, &mut out).unwrap();
        assert_eq!(out, vec![255, 128]);
    }

    #[test]
    fn bad_files_say_why() {
        let mut out = Vec::new();
        let e = |b: &[u8]| decode_pgm(b, &mut Vec::new()).unwrap_err();
        assert!(e(b"P6\n2 2\n255\n").contains("not a greyscale PGM"));
        assert!(e(b"P5\n2 2\n255\n\x00").contains("truncated pixel data"));
        assert!(e(b"P5\n2").contains("truncated header"));
        assert!(e(b"P5\nx 2\n255\n").contains("bad width"));
        assert!(e(b"P5\n0 2\n255\n").contains("unsupported size"));
        assert!(e(b"P2\n1 1\n10\n11\n").contains("above maxval"));
        assert!(decode_pgm(b"", &mut out).is_err());
    }
}
