//! Assignment of participants to conditions: random, and balanced across participants.
//!
//! Each new participant goes to the condition that is furthest behind its share (its
//! weight's share of all participants so far, one more included, minus the participants
//! it has); among equally far-behind conditions one is drawn at random. After any number of participants, every condition's count is
//! within one of its share, and which participant gets which condition is unpredictable
//! — the paper randomised the condition to run and kept the numbers per condition fixed
//! (32 HQ/HQ, 16 in each other).

use crate::config::Condition;

/// The index of the condition the next participant is assigned to, given how many each
/// condition has (`counts`, in the order of `conditions`) and a random number.
pub fn assign(conditions: &[Condition], counts: &[u64], random: u64) -> usize {
    assert_eq!(conditions.len(), counts.len());
    assert!(!conditions.is_empty());
    // The deficit of condition i after one more participant, times the total weight W:
    // (n + 1)·w_i − c_i·W, in integers so ties are exact.
    let total_w: i128 = conditions.iter().map(|c| c.weight.max(1) as i128).sum();
    let n: i128 = counts.iter().map(|&c| c as i128).sum();
    let deficit =
        |i: usize| (n + 1) * conditions[i].weight.max(1) as i128 - counts[i] as i128 * total_w;
    let best = (0..conditions.len()).map(deficit).max().expect("not empty");
    let ties: Vec<usize> = (0..conditions.len())
        .filter(|&i| deficit(i) == best)
        .collect();
    ties[(random % ties.len() as u64) as usize]
}

/// A fresh random number from the operating system.
pub fn random_u64() -> u64 {
    let mut b = [0u8; 8];
    // Without an entropy source, fall back on the clock: assignment stays balanced.
    if getrandom::fill(&mut b).is_err() {
        return std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
    }
    u64::from_le_bytes(b)
}

/// A new anonymous participant id: 128 random bits as 32 lowercase hex digits.
pub fn new_participant_id() -> String {
    format!("{:016x}{:016x}", random_u64(), random_u64())
}

/// Whether `s` has the form of a participant id.
pub fn is_participant_id(s: &str) -> bool {
    s.len() == 32
        && s.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::paper_conditions;
    use proptest::prelude::*;

    proptest! {
        /// After every participant, each condition is within one participant of its
        /// weighted share, whatever the random draws.
        #[test]
        fn assignment_stays_balanced(draws in proptest::collection::vec(any::<u64>(), 1..200)) {
            let conditions = paper_conditions();
            let total_w: u64 = conditions.iter().map(|c| c.weight as u64).sum();
            let mut counts = vec![0u64; conditions.len()];
            for (n, r) in draws.iter().enumerate() {
                let i = assign(&conditions, &counts, *r);
                counts[i] += 1;
                let n = (n + 1) as f64;
                for (c, &k) in conditions.iter().zip(&counts) {
                    let share = n * c.weight as f64 / total_w as f64;
                    prop_assert!((k as f64 - share).abs() <= 1.0 + 1e-9,
                        "{} has {k}, share {share}", c.label());
                }
            }
        }
    }

    #[test]
    fn ties_are_broken_by_the_draw() {
        let conditions = paper_conditions();
        let counts = vec![0; 5];
        let picks: std::collections::BTreeSet<usize> =
            (0..5).map(|r| assign(&conditions, &counts, r)).collect();
        // Only HQ/HQ (weight 2) is furthest behind at the start.
        assert_eq!(picks.len(), 1);
        let counts = vec![2, 0, 0, 0, 0];
        let picks: std::collections::BTreeSet<usize> =
            (0..4).map(|r| assign(&conditions, &counts, r)).collect();
        assert_eq!(picks, [1, 2, 3, 4].into());
    }

    #[test]
    fn ids_are_well_formed_and_distinct() {
        let a = new_participant_id();
        assert!(is_participant_id(&a));
        assert_ne!(a, new_participant_id());
        assert!(!is_participant_id("../../etc/passwd"));
    }
}
