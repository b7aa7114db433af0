//! Which surfaces are light-mapped and which vertex-lit: the `auto` rule.
//!
//! Vertex colours can show only what the input triangles' corners hold. A
//! surface the solver refined below its input triangles (or whose shadow
//! detail found light varying inside them) has more to show, and a light
//! map holds it. `auto` light-maps:
//! - every surface whose shadow detail has a lattice (light varying inside
//!   its triangles), unless it emits;
//! - then the surfaces with the most added triangles first, until the added
//!   triangles left in vertex-lit surfaces are under a threshold.
//!
//! Emitters stay vertex-lit under `auto`: their exitance is their emission
//! and barely varies, and a light-mapped lamp, far brighter than anything
//! beside it on the page, bleeds into its neighbours' texels at coarse mip
//! levels.
//!
//! ```
//! use lightbake::representation::{choose, Candidate};
//! let refined = |added| Candidate { forced: None, added, emits: false, lattice: false };
//! let c = choose(&[refined(500), refined(10), refined(0)], 100);
//! assert_eq!(c.chosen, [true, false, false]);
//! assert_eq!(c.remaining, 10);
//! ```

/// One surface's part in the choice.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Candidate {
    /// `Some(true)`: light-mapped whatever the rule says; `Some(false)`:
    /// vertex-lit whatever it says; `None`: the rule decides.
    pub forced: Option<bool>,
    /// Triangles refinement added below its input triangles.
    pub added: usize,
    /// Whether it emits light.
    pub emits: bool,
    /// Whether its shadow detail found light varying inside its triangles.
    pub lattice: bool,
}

/// The choice.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Choice {
    /// Per surface: light-mapped.
    pub chosen: Vec<bool>,
    /// Added triangles left in vertex-lit surfaces.
    pub remaining: usize,
    /// Of the light-mapped surfaces, those chosen for their lattice.
    pub for_detail: usize,
}

/// Chooses the light-mapped surfaces among `surfaces`: the forced ones,
/// then by the `auto` rule until fewer than `threshold` added triangles
/// are left vertex-lit (at least one: a threshold of 0 maps every refined
/// surface).
pub fn choose(surfaces: &[Candidate], threshold: usize) -> Choice {
    let mut chosen: Vec<bool> = surfaces.iter().map(|s| s.forced == Some(true)).collect();
    let mut remaining: usize = surfaces
        .iter()
        .zip(&chosen)
        .filter(|(_, c)| !**c)
        .map(|(s, _)| s.added)
        .sum();
    let free = |s: &Candidate| s.forced.is_none() && !s.emits;
    let mut for_detail = 0;
    for (s, c) in surfaces.iter().zip(chosen.iter_mut()) {
        if free(s) && s.lattice && !*c {
            *c = true;
            remaining -= s.added;
            for_detail += 1;
        }
    }
    let mut order: Vec<usize> = (0..surfaces.len())
        .filter(|&i| free(&surfaces[i]) && !chosen[i] && surfaces[i].added > 0)
        .collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(surfaces[i].added), i));
    for i in order {
        if remaining < threshold.max(1) {
            break;
        }
        chosen[i] = true;
        remaining -= surfaces[i].added;
    }
    Choice {
        chosen,
        remaining,
        for_detail,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn auto(added: usize) -> Candidate {
        Candidate {
            added,
            ..Default::default()
        }
    }

    #[test]
    fn forced_surfaces_keep_their_representation() {
        let c = choose(
            &[
                Candidate {
                    forced: Some(false),
                    lattice: true,
                    ..auto(1000)
                },
                Candidate {
                    forced: Some(true),
                    ..auto(0)
                },
            ],
            1,
        );
        assert_eq!(c.chosen, [false, true]);
        assert_eq!((c.remaining, c.for_detail), (1000, 0));
    }

    #[test]
    fn the_lattice_maps_a_surface_unless_it_emits() {
        let c = choose(
            &[
                Candidate {
                    lattice: true,
                    ..auto(0)
                },
                Candidate {
                    lattice: true,
                    emits: true,
                    ..auto(0)
                },
            ],
            1000,
        );
        assert_eq!(c.chosen, [true, false]);
        assert_eq!(c.for_detail, 1);
    }

    #[test]
    fn the_most_refined_go_first_until_the_rest_is_under_the_threshold() {
        // 300 + 200 + 100 + 50 added; threshold 160: mapping 300 leaves 350,
        // then 200 leaves 150 < 160.
        let c = choose(&[auto(100), auto(300), auto(50), auto(200)], 160);
        assert_eq!(c.chosen, [false, true, false, true]);
        assert_eq!(c.remaining, 150);
        // Ties go to the lower index; emitters are never chosen by count.
        let c = choose(
            &[
                auto(10),
                auto(10),
                Candidate {
                    emits: true,
                    ..auto(99)
                },
            ],
            110,
        );
        assert_eq!(c.chosen, [true, false, false]);
        assert_eq!(c.remaining, 109);
        // Threshold 0 behaves as 1: every refined surface is mapped.
        assert_eq!(choose(&[auto(1), auto(0)], 0).chosen, [true, false]);
    }
}
