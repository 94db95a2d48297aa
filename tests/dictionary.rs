//! The marker dictionaries: sizes, the published first codewords, the
//! families' error-correcting distances, and the printed layout.

use tidemark::fiducial::Dictionary;
use tidemark::scene::Family;

/// Rotates a row-major n×n bit grid (MSB first) by 90° clockwise.
fn rotate(code: u64, n: usize) -> u64 {
    let bit = |c: u64, r: usize, k: usize| (c >> (n * n - 1 - (r * n + k))) & 1;
    let mut out = 0;
    for r in 0..n {
        for k in 0..n {
            // The new (r, k) is the old (n−1−k, r).
            out = (out << 1) | bit(code, n - 1 - k, r);
        }
    }
    out
}

fn min_distance(d: &Dictionary) -> u32 {
    let n = d.bits;
    let codes: Vec<u64> = (0..d.len() as u32).map(|i| d.code(i).unwrap()).collect();
    let mut best = u32::MAX;
    for (i, &a) in codes.iter().enumerate() {
        // Against its own rotations and every other code's four.
        let mut r = a;
        for _ in 0..3 {
            r = rotate(r, n);
            best = best.min((a ^ r).count_ones());
        }
        for &b in &codes[i + 1..] {
            let mut r = b;
            for _ in 0..4 {
                best = best.min((a ^ r).count_ones());
                r = rotate(r, n);
            }
        }
    }
    best
}

#[test]
fn aruco_original_is_the_published_table() {
    let d = Dictionary::of(Family::ArucoOriginal);
    assert_eq!((d.len(), d.bits), (1024, 5));
    // js-aruco's table opens 0x1084210, 0x1084217, 0x1084209, 0x108420e.
    let first: Vec<u64> = (0..4).map(|i| d.code(i).unwrap()).collect();
    assert_eq!(first, vec![0x1084210, 0x1084217, 0x1084209, 0x108420e]);
    assert_eq!(d.code(1024), None);
    // Every id is its own codeword: two bits a row, ten in all.
    let words = [0b10000u64, 0b10111, 0b01001, 0b01110];
    for id in 0..1024u32 {
        let c = d.code(id).unwrap();
        for row in 0..5 {
            let w = (c >> (5 * (4 - row))) & 0x1f;
            assert_eq!(w, words[((id >> (2 * (4 - row))) & 3) as usize]);
        }
    }
}

#[test]
fn apriltag_36h11_keeps_eleven_bits_apart_under_rotation() {
    let d = Dictionary::of(Family::AprilTag36h11);
    assert_eq!((d.len(), d.bits), (587, 6));
    assert_eq!(min_distance(&d), 11);
}

#[test]
fn a_printed_marker_is_quiet_zone_border_and_data() {
    for family in [Family::ArucoOriginal, Family::AprilTag36h11] {
        let d = Dictionary::of(family);
        let n = d.printed_cells();
        assert_eq!(n, d.bits + 4);
        let id = 17;
        let cells = d.cells(id).unwrap();
        let code = d.code(id).unwrap();
        for r in 0..n {
            for c in 0..n {
                let ring = r.min(c).min(n - 1 - r).min(n - 1 - c);
                let white = cells[r * n + c];
                match ring {
                    0 => assert!(white, "quiet zone"),
                    1 => assert!(!white, "black border"),
                    _ => {
                        let i = (r - 2) * d.bits + (c - 2);
                        let bit = (code >> (d.bits * d.bits - 1 - i)) & 1 == 1;
                        assert_eq!(white, bit);
                    }
                }
            }
        }
        assert!(d.cells(u32::MAX).is_none());
    }
}
