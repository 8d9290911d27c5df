//! Contact diagnostics accumulated over a run: the largest overlap, the distribution of the
//! peak overlap of impacts, impacts on the glued layer, floor contacts and top-wall hits.

use serde::Serialize;

/// A contact episode counts as an impact when the normal approach speed at first touch is at
/// least this (√(g̃d)): a grain dropped from ~0.5 d. Slower episodes (a bed creeping and
/// rearranging) are left out of the impact distribution but not of the run maximum.
pub const IMPACT_SPEED: f64 = 1.0;

/// Histogram bins of peak overlaps per decade.
pub const BINS_PER_DECADE: usize = 20;
/// Smallest overlap binned (d); smaller peaks fall into the first bin.
pub const HIST_MIN: f64 = 1e-8;
/// Number of bins: 1e-8 d … 1 d.
pub const HIST_BINS: usize = 8 * BINS_PER_DECADE;

/// Contact diagnostics of a run (all counts exact integers: the same for any thread count).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ContactStats {
    /// Largest overlap over every contact (grain–grain and grain–floor) and every step (d).
    pub run_max_overlap: f64,
    /// Step at which it occurred.
    pub run_max_step: u64,
    /// Impacts (contact episodes with approach speed ≥ [`IMPACT_SPEED`]) that have ended.
    pub impacts: u64,
    /// Impacts in which one of the grains was glued: the bed was not deep enough to keep
    /// impacts away from the bottom layer.
    pub glued_impacts: u64,
    /// Grain-steps in which a mobile grain touched the flat bottom wall.
    pub floor_contacts: u64,
    /// Reflections at the top of the domain.
    pub top_hits: u64,
    /// Largest approach speed of an impact (√(g̃d)).
    pub max_impact_speed: f64,
    /// Counts of impact peak overlaps in log bins ([`HIST_BINS`] from [`HIST_MIN`] d, with
    /// [`BINS_PER_DECADE`] per decade; larger peaks in the last bin).
    pub peak_histogram: Vec<u64>,
}

impl Default for ContactStats {
    fn default() -> Self {
        Self {
            run_max_overlap: 0.0,
            run_max_step: 0,
            impacts: 0,
            glued_impacts: 0,
            floor_contacts: 0,
            top_hits: 0,
            max_impact_speed: 0.0,
            peak_histogram: vec![0; HIST_BINS],
        }
    }
}

/// One ended contact episode (collected per chunk, folded in after the pass).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Episode {
    pub peak: f64,
    pub approach: f64,
    pub glued: bool,
}

impl ContactStats {
    /// Bin of a peak overlap.
    fn bin(peak: f64) -> usize {
        if !(peak > HIST_MIN) {
            return 0;
        }
        let b = ((peak / HIST_MIN).log10() * BINS_PER_DECADE as f64).floor() as usize;
        b.min(HIST_BINS - 1)
    }

    /// Upper edge of bin `b` (d).
    pub fn bin_upper_edge(b: usize) -> f64 {
        HIST_MIN * 10f64.powf((b + 1) as f64 / BINS_PER_DECADE as f64)
    }

    pub(crate) fn record(&mut self, e: &Episode) {
        if e.approach < IMPACT_SPEED {
            return;
        }
        self.impacts += 1;
        if e.glued {
            self.glued_impacts += 1;
        }
        if e.approach > self.max_impact_speed {
            self.max_impact_speed = e.approach;
        }
        self.peak_histogram[Self::bin(e.peak)] += 1;
    }

    /// The `p`-quantile (0 < p ≤ 1) of the impact peak overlaps, as the upper edge of its
    /// histogram bin (so at most 12 % above the true quantile); `None` without impacts.
    pub fn impact_peak_quantile(&self, p: f64) -> Option<f64> {
        if self.impacts == 0 {
            return None;
        }
        let target = (p.clamp(0.0, 1.0) * self.impacts as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (b, &c) in self.peak_histogram.iter().enumerate() {
            seen += c;
            if seen >= target {
                return Some(Self::bin_upper_edge(b));
            }
        }
        Some(Self::bin_upper_edge(HIST_BINS - 1))
    }

    /// The counts as a flat list of integers (for checkpoints): impacts, glued impacts,
    /// floor contacts, top hits, run-max step, then the histogram.
    pub fn counts(&self) -> Vec<u64> {
        let mut v = vec![
            self.impacts,
            self.glued_impacts,
            self.floor_contacts,
            self.top_hits,
            self.run_max_step,
        ];
        v.extend_from_slice(&self.peak_histogram);
        v
    }

    /// Rebuilds the statistics from [`ContactStats::counts`] and the two maxima.
    pub fn from_counts(
        counts: &[u64],
        run_max_overlap: f64,
        max_impact_speed: f64,
    ) -> Option<Self> {
        if counts.len() != 5 + HIST_BINS {
            return None;
        }
        Some(Self {
            run_max_overlap,
            run_max_step: counts[4],
            impacts: counts[0],
            glued_impacts: counts[1],
            floor_contacts: counts[2],
            top_hits: counts[3],
            max_impact_speed,
            peak_histogram: counts[5..].to_vec(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_bracket_the_recorded_peaks() {
        let mut s = ContactStats::default();
        for k in 1..=1000 {
            s.record(&Episode {
                peak: 1e-4 * k as f64,
                approach: 2.0,
                glued: k % 10 == 0,
            });
        }
        // slow episodes are not impacts
        s.record(&Episode {
            peak: 0.5,
            approach: 0.5,
            glued: false,
        });
        assert_eq!(s.impacts, 1000);
        assert_eq!(s.glued_impacts, 100);
        let p99 = s.impact_peak_quantile(0.99).unwrap();
        let p50 = s.impact_peak_quantile(0.5).unwrap();
        // true quantiles 0.099 and 0.05; bins are 12 % wide
        assert!((0.099..0.099 * 1.13).contains(&p99), "{p99}");
        assert!((0.05..0.05 * 1.13).contains(&p50), "{p50}");
        let back = ContactStats::from_counts(&s.counts(), 0.1, 2.0).unwrap();
        assert_eq!(back.peak_histogram, s.peak_histogram);
    }
}
