//! `nn::exp8` against `f32::exp` on every f32 input from −104 to 89, bit for bit (the lib
//! tests check a sample and the special cases; this one is kept out of them because it is the
//! suite's longest test by far, about 20 s on 2 cores).

use metaprl::nn::exp8;

/// Compare with `f32::exp` on `xs`, 8 at a time (a last partial block padded with its first
/// entry); the number of mismatches and the first.
fn mismatches(xs: impl Iterator<Item = f32>) -> (usize, Option<(f32, f32, f32)>) {
    let (mut bad, mut first, mut buf, mut n) = (0, None, [0.0f32; 8], 0);
    let mut check = |buf: [f32; 8], bad: &mut usize| {
        for (&x, y) in buf.iter().zip(exp8(buf)) {
            if y.to_bits() != x.exp().to_bits() {
                *bad += 1;
                first.get_or_insert((x, y, x.exp()));
            }
        }
    };
    for x in xs {
        buf[n] = x;
        n += 1;
        if n == 8 {
            n = 0;
            check(buf, &mut bad);
        }
    }
    if n > 0 {
        let pad = buf[0];
        buf[n..].fill(pad);
        check(buf, &mut bad);
    }
    (bad, first)
}

/// [`mismatches`] over the f32s whose bit patterns lie in `bits`, split over the machine's cores.
fn mismatches_in(bits: std::ops::RangeInclusive<u32>) -> (usize, Option<(f32, f32, f32)>) {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    let (lo, hi) = (*bits.start() as u64, *bits.end() as u64);
    let per = (hi - lo + 1).div_ceil(threads);
    std::thread::scope(|scope| {
        let parts: Vec<_> = (0..threads)
            .map(|t| lo + t * per)
            .filter(|&a| a <= hi)
            .map(|a| {
                let b = (a + per - 1).min(hi);
                scope.spawn(move || mismatches((a as u32..=b as u32).map(f32::from_bits)))
            })
            .collect();
        parts
            .into_iter()
            .map(|p| p.join().expect("no panic"))
            .fold((0, None), |(n, f), (m, g)| (n + m, f.or(g)))
    })
}

#[test]
fn equals_libm_bit_for_bit() {
    // Every f32 from −104 to 89 (the whole range where exp is neither 0 nor ∞ in f32,
    // subnormal results included): 2.2·10⁹ inputs, about half a minute on 2 cores. A sample
    // would not do: a wrong fusing moves about one f32 rounding in 10⁸ (computing r without
    // the fused multiply-subtract first differs at x = −63.09946; 35 million samples missed
    // it).
    let (lo, hi) = ((-104.0f32).to_bits(), 89.0f32.to_bits());
    for bits in [0x8000_0000..=lo, 0..=hi] {
        let (bad, first) = mismatches_in(bits);
        assert_eq!(bad, 0, "first mismatch (x, ours, libm): {first:?}");
    }
}
