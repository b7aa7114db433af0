//! The bookkeeping every stage shares, written once: a cached stage's
//! lookup, compute, store and report line ([`CachedStage`], [`Books::run`]),
//! and a finished stage's record ([`Books::finished`]).
//!
//! A stage's inputs are the fields of the value that implements
//! [`CachedStage`]; its content key is [`crate::stagekeys`]'s, which hashes
//! what the stage reads. The pipeline ([`crate::pipeline::bake_with`])
//! decides only the order and what each stage receives.

use std::borrow::Cow;

use serde::{de::DeserializeOwned, Serialize};

use crate::cache::{Cache, CacheEvent, Key, Lookup, Outcome};
use crate::error::Result;
use crate::pipeline::{peak_memory, Observer, Report, Stage, Update};
use crate::progress::Progress;

/// A stage whose result the cache may hold.
pub trait CachedStage: Sized {
    /// Its folder in the cache and its name in `report.json`.
    const NAME: &'static str;
    /// What the cache holds.
    type Stored: Serialize + DeserializeOwned + Clone;
    /// What the stage hands on.
    type Output;
    /// The stage's result: rebuilt from `cached` when the cache held it,
    /// computed otherwise.
    fn compute(self, cached: Option<Self::Stored>) -> Result<Self::Output>;
    /// What of `out` to store when it was computed (`None`: nothing, e.g.
    /// an interrupted solve, which is the best so far and not the answer).
    fn to_store(out: &Self::Output) -> Option<Cow<'_, Self::Stored>>;
}

/// What a lookup found, for [`Books::run`]: the key (none when caching
/// is off), the entry and the problems met on the way.
pub struct Looked<T> {
    key: Option<Key>,
    hit: Option<T>,
    problems: Vec<String>,
}

impl<T> Looked<T> {
    /// Whether the cache held the entry.
    pub fn is_hit(&self) -> bool {
        self.hit.is_some()
    }
}

/// A running bake's report, cache, progress sink and observer.
pub struct Books<'a> {
    /// The report being written.
    pub report: Report,
    /// The stage cache (possibly off).
    pub cache: &'a Cache,
    /// Where progress and warnings go.
    pub progress: &'a dyn Progress,
    observer: Option<&'a Observer>,
}

impl<'a> Books<'a> {
    /// Books over `report`.
    pub fn new(report: Report, cache: &'a Cache, progress: &'a dyn Progress, observer: Option<&'a Observer>) -> Self {
        Books {
            report,
            cache,
            progress,
            observer,
        }
    }

    /// Whether results are cached.
    pub fn caching(&self) -> bool {
        self.cache.dir().is_some()
    }

    /// Tells the observer, if any.
    pub fn tell(&self, u: Update) {
        if let Some(o) = self.observer {
            o(u)
        }
    }

    /// Records that `stage` finished: the report's list, the observer and
    /// the peak memory so far.
    pub fn finished(&mut self, stage: Stage) {
        self.report.stages.push(stage);
        self.tell(Update::Stage(stage));
        self.report.stage_peak_bytes.push((stage, peak_memory().unwrap_or(0)));
    }

    /// Records how a stage got its result, with the cache problems met on
    /// the way (`earlier` and those since); a computed stage with problems
    /// was recomputed.
    pub fn event(&mut self, stage: &str, outcome: Outcome, items: usize, reused: usize, earlier: Vec<String>) {
        let mut problems = earlier;
        problems.extend(self.cache.take_problems());
        let outcome = match outcome {
            Outcome::Computed if !problems.is_empty() => Outcome::Recomputed,
            o => o,
        };
        for p in &problems {
            self.progress.warning(&format!("cache: {p}"));
        }
        self.report.cache.push(CacheEvent {
            stage: stage.to_string(),
            outcome,
            items,
            reused,
            problems,
        });
    }

    /// Records a stage that a reused later result made unnecessary.
    pub fn skipped(&mut self, stage: &str) {
        self.event(stage, Outcome::Skipped, 0, 0, Vec::new());
    }

    /// Looks `S`'s entry up under `key` (`None`: caching off, or the stage
    /// has nothing to cache this time).
    pub fn lookup<S: CachedStage>(&self, key: Option<&Key>) -> Looked<S::Stored> {
        let hit = key.and_then(|k| match self.cache.load::<S::Stored>(S::NAME, k) {
            Lookup::Hit(v) => Some(v),
            Lookup::Miss | Lookup::Invalid(_) => None,
        });
        Looked {
            key: key.copied(),
            hit,
            problems: self.cache.take_problems(),
        }
    }

    /// Runs `stage` on what `looked` found: computes or rebuilds its
    /// result, stores it when computed, and records the outcome when it
    /// had a key.
    pub fn run<S: CachedStage>(&mut self, stage: S, looked: Looked<S::Stored>) -> Result<S::Output> {
        let Looked { key, hit, problems } = looked;
        let reused = hit.is_some();
        let out = stage.compute(hit)?;
        if let (Some(k), false) = (&key, reused) {
            if let Some(v) = S::to_store(&out) {
                if let Some(w) = self.cache.store(S::NAME, k, v.as_ref()) {
                    self.progress.warning(&w);
                }
            }
        }
        if key.is_some() {
            let outcome = if reused { Outcome::Reused } else { Outcome::Computed };
            self.event(S::NAME, outcome, 1, usize::from(reused), problems);
        }
        Ok(out)
    }

    /// [`Books::lookup`], then [`Books::run`].
    pub fn run_cached<S: CachedStage>(&mut self, stage: S, key: Option<&Key>) -> Result<S::Output> {
        let looked = self.lookup::<S>(key);
        self.run(stage, looked)
    }
}

/// Stage 2b, second half: the volume hierarchy (cached) and the light
/// hierarchy (rebuilt: it is cheap), over a scene's clustered surfaces.
pub struct Volumes<'s> {
    /// The scene.
    pub scene: &'s scene::Scene,
    /// Its face clusters, per mesh.
    pub clusters: &'s [facecluster::FaceClusters],
    /// Where progress goes.
    pub progress: &'s dyn Progress,
}

impl CachedStage for Volumes<'_> {
    const NAME: &'static str = "volumes";
    type Stored = (volbvh::VolumeHierarchy, Vec<crate::pipeline::SurfaceRef>);
    type Output = (Self::Stored, volbvh::VolumeHierarchy, crate::pipeline::BvhStats);

    fn compute(self, cached: Option<Self::Stored>) -> Result<Self::Output> {
        Ok(crate::pipeline::bvh_with(
            self.scene,
            self.clusters,
            self.progress,
            cached,
        ))
    }

    fn to_store(out: &Self::Output) -> Option<Cow<'_, Self::Stored>> {
        Some(Cow::Borrowed(&out.0))
    }
}

/// Stages 3–4: the solve, from the rays, clusters and hierarchies (needed
/// only when the cache does not hold the solution).
pub struct Solve<'s> {
    /// The scene.
    pub scene: &'s scene::Scene,
    /// Its face clusters, per mesh.
    pub clusters: &'s [facecluster::FaceClusters],
    /// The ray-casting scene (`None` only when the solution is cached).
    pub rays: Option<&'s volbvh::RayScene>,
    /// The volume hierarchy.
    pub volumes: Option<&'s volbvh::VolumeHierarchy>,
    /// The light hierarchy.
    pub lights: Option<&'s volbvh::VolumeHierarchy>,
    /// Where progress goes.
    pub progress: &'s dyn Progress,
    /// Where preview images go as the solution improves.
    pub previews: Option<&'s std::path::Path>,
    /// Who sees each iteration's solution.
    pub observer: Option<&'s Observer>,
}

impl CachedStage for Solve<'_> {
    const NAME: &'static str = "solve";
    type Stored = crate::solve::CachedSolve;
    type Output = (crate::solve::Solution, crate::solve::SolveStats);

    fn compute(self, cached: Option<Self::Stored>) -> Result<Self::Output> {
        if let Some(c) = cached {
            return Ok(c.into_parts());
        }
        let rays = self.rays.ok_or_else(|| {
            crate::error::BakeError::Check("the solve needs the ray stage's scene, and it did not run".into())
        })?;
        crate::solve::solve(
            self.scene,
            self.clusters,
            rays,
            self.volumes,
            self.lights,
            self.progress,
            self.previews,
            self.observer,
        )
    }

    fn to_store(out: &Self::Output) -> Option<Cow<'_, Self::Stored>> {
        let (solution, stats) = out;
        (!stats.interrupted).then(|| Cow::Owned(crate::solve::CachedSolve::new(solution, stats)))
    }
}

/// Stage 5: the light maps (cached) and `baked.glb` with its pictures.
pub struct Output<'s, 'p> {
    /// The scene.
    pub scene: &'s scene::Scene,
    /// Its face clusters, per mesh.
    pub clusters: &'s [facecluster::FaceClusters],
    /// The solution.
    pub solution: &'s crate::solve::Solution,
    /// Where `baked.glb` goes.
    pub glb: std::path::PathBuf,
    /// The light-map plan, when any surface is light-mapped.
    pub plan: Option<&'p mut crate::lightmaps::LightMapPlan>,
}

impl CachedStage for Output<'_, '_> {
    const NAME: &'static str = "lightmaps";
    type Stored = crate::solve::CachedMaps;
    type Output = (crate::output::OutputStats, Option<crate::solve::CachedMaps>);

    fn compute(self, cached: Option<Self::Stored>) -> Result<Self::Output> {
        crate::output::write_output(self.scene, self.clusters, self.solution, &self.glb, self.plan, cached)
    }

    fn to_store(out: &Self::Output) -> Option<Cow<'_, Self::Stored>> {
        out.1.as_ref().map(Cow::Borrowed)
    }
}
