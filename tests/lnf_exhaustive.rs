//! `nn::ln8` against `f32::ln` on every positive normal f32, bit for bit (the lib tests check a
//! sample and the special cases, which go to libm whole).

use metaprl::nn::ln8;

/// The number of mismatches among the f32s whose bit patterns lie in `bits`, 8 at a time (a
/// last partial block padded with its first entry), and the first (x, ours, libm).
fn mismatches(bits: std::ops::Range<u32>) -> (usize, Option<(f32, f32, f32)>) {
    let (mut bad, mut first) = (0, None);
    let mut x = [0.0f32; 8];
    let mut b = bits.start;
    while b < bits.end {
        let n = (bits.end - b).min(8) as usize;
        for (l, x) in x.iter_mut().enumerate() {
            *x = f32::from_bits(b + (l.min(n - 1)) as u32);
        }
        for (&x, y) in x.iter().zip(ln8(x)) {
            if y.to_bits() != x.ln().to_bits() {
                bad += 1;
                first.get_or_insert((x, y, x.ln()));
            }
        }
        b += n as u32;
    }
    (bad, first)
}

#[test]
fn equals_libm_bit_for_bit() {
    // Every positive normal finite f32 (254 exponents × 2²³ mantissas: 2.1·10⁹
    // inputs), split over the machine's cores. A sample would not do: a wrong fusing moves about
    // one f32 rounding in 10⁸.
    let (lo, hi) = (0x0080_0000u32, 0x7f80_0000u32);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u32;
    let per = (hi - lo).div_ceil(threads);
    let (bad, first) = std::thread::scope(|scope| {
        let parts: Vec<_> = (0..threads)
            .map(|t| lo + t * per)
            .filter(|&a| a < hi)
            .map(|a| scope.spawn(move || mismatches(a..(a + per).min(hi))))
            .collect();
        parts
            .into_iter()
            .map(|p| p.join().expect("no panic"))
            .fold((0, None), |(n, f), (m, g)| (n + m, f.or(g)))
    });
    assert_eq!(bad, 0, "first mismatch (x, ours, libm): {first:?}");
}
